// Small DOM helpers shared by the views: element building (no innerHTML, so no
// injection from captions), the message area, role gating and formatting.
import { ApiError, hasRoute, routeRole, roleRank } from './api.js';

// h('button', {class: 'x', onclick: f}, 'text', child, ...)
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  setAttrs(el, attrs);
  append(el, children);
  return el;
}

const SVG_NS = 'http://www.w3.org/2000/svg';
export function s(tag, attrs = {}, ...children) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs)) if (v !== undefined && v !== null) el.setAttribute(k, v);
  append(el, children);
  return el;
}

function setAttrs(el, attrs) {
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith('on') && typeof v === 'function') el.addEventListener(k.slice(2), v);
    else if (k === 'class') el.className = v;
    else if (k === 'dataset') Object.assign(el.dataset, v);
    else if (k === 'value') el.value = v;
    else if (k === 'checked') el.checked = !!v;
    else el.setAttribute(k, v === true ? '' : v);
  }
}

function append(el, children) {
  for (const c of children.flat(Infinity)) {
    if (c === undefined || c === null || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
}

export function clear(el) {
  while (el.firstChild) el.firstChild.remove();
  return el;
}
// Replaces el's children (arrays flattened; null, undefined and false skipped).
export function fill(el, ...children) {
  clear(el);
  append(el, children);
  return el;
}

// ---- messages ---------------------------------------------------------------------

export function errorText(err) {
  if (err instanceof ApiError) {
    if (err.status === 401) return `${err.describe()} — set a valid token (Token, top right).`;
    if (err.status === 403) return `${err.describe()} — your token's role cannot do this.`;
    if (err.status === 0) return err.message;
    return err.describe();
  }
  return String((err && err.message) || err);
}

// Shows a message in the page-wide area (role=alert for errors, status otherwise).
export function notify(kind, text) {
  const area = document.getElementById('messages');
  const item = h('div', { class: `msg msg-${kind}`, role: kind === 'error' ? 'alert' : 'status' },
    h('span', {}, text),
    h('button', { class: 'msg-close', 'aria-label': 'Dismiss', onclick: () => item.remove() }, '×'));
  area.append(item);
  while (area.children.length > 3) area.firstChild.remove();  // the newest few only
  if (kind !== 'error') setTimeout(() => item.remove(), 4000);
  return item;
}
export function showError(err, where) {
  if (err && err.name === 'AbortError') return;
  const text = errorText(err);
  if (where) {
    fill(where, h('p', { class: 'inline-error', role: 'alert' }, text));
  } else {
    notify('error', text);
  }
}

// ---- role gating --------------------------------------------------------------------

let currentRole = 'operator';
export function setCurrentRole(r) {
  currentRole = r;
}
export function getCurrentRole() {
  return currentRole;
}

// Disables an action the daemon does not serve or the token's role may not call,
// saying why in its title. Returns the element.
export function gate(el, method, path) {
  el.dataset.route = `${method} ${path}`;
  applyGate(el);
  return el;
}
export function applyGate(el) {
  const [method, path] = el.dataset.route.split(' ');
  let why = '';
  if (!hasRoute(method, path)) why = `this daemon does not serve ${method} ${path} yet`;
  else if (roleRank(currentRole) < roleRank(routeRole(method, path))) {
    why = `needs the ${routeRole(method, path)} role (your token: ${currentRole})`;
  }
  el.disabled = !!why;
  if (why) {
    el.title = why;
    el.classList.add('gated');
  } else {
    el.removeAttribute('title');
    el.classList.remove('gated');
  }
}
export function regateAll() {
  document.querySelectorAll('[data-route]').forEach(applyGate);
}

// A notice that a whole view cannot work on this daemon (route missing) or for this token.
export function routeNotice(method, path) {
  if (!hasRoute(method, path)) {
    return h('p', { class: 'notice', role: 'note' },
      `This daemon does not serve ${method} ${path} yet, so this view has nothing to show.`);
  }
  const need = routeRole(method, path);
  if (roleRank(currentRole) < roleRank(need)) {
    return h('p', { class: 'notice', role: 'note' },
      `This view needs the ${need} role; your token has ${currentRole}. Set another token (top right).`);
  }
  return null;
}

// ---- formatting -----------------------------------------------------------------------

export function fmtNum(x, digits = 3) {
  if (x === null || x === undefined || x === '') return '—';
  if (typeof x !== 'number') return String(x);
  if (Number.isInteger(x)) return String(x);
  if (Math.abs(x) < 10 ** -digits) return x.toExponential(1);  // a learning rate, not 0.0000
  return x.toFixed(digits);
}
export function fmtTime(t) {
  if (!t) return '—';
  const d = new Date(typeof t === 'number' ? t * 1000 : String(t).replace(' ', 'T') + (String(t).endsWith('Z') ? '' : 'Z'));
  return Number.isNaN(d.getTime()) ? String(t) : d.toLocaleString();
}
export function badge(text, kind = text) {
  return h('span', { class: `badge badge-${kind}` }, text);
}
export function progressBar(fraction, label) {
  const pct = Math.round(Math.max(0, Math.min(1, fraction || 0)) * 100);
  const bar = h('div', { class: 'progress', role: 'progressbar', 'aria-valuemin': '0', 'aria-valuemax': '100',
    'aria-valuenow': String(pct), 'aria-label': label || 'progress' }, h('div', { class: 'progress-fill' }));
  bar.firstChild.style.width = `${pct}%`;
  return bar;
}
