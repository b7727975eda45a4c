// The console's only door to the daemon: fetch with the bearer token, the error JSON
// of API.md turned into ApiError, the OpenAPI spec (which routes exist and the role
// each needs), and server-sent events read through fetch (EventSource cannot send an
// Authorization header).

const TOKEN_KEY = 'olivia.token';
const NAME_KEY = 'olivia.operator';

export const ROLES = ['none', 'robot', 'operator', 'admin'];
export const roleRank = (r) => Math.max(0, ROLES.indexOf(r));

export class ApiError extends Error {
  constructor(status, type, message, path) {
    super(message);
    this.status = status;
    this.type = type;
    this.path = path;
  }
  // One line for a person: "403 forbidden: this route needs the operator role …"
  describe() {
    return `${this.status} ${this.type}: ${this.message}`;
  }
}

export function getToken() {
  return localStorage.getItem(TOKEN_KEY) || '';
}
export function setToken(t) {
  if (t) localStorage.setItem(TOKEN_KEY, t);
  else localStorage.removeItem(TOKEN_KEY);
}
export function getOperatorName() {
  return localStorage.getItem(NAME_KEY) || 'console';
}
export function setOperatorName(n) {
  if (n) localStorage.setItem(NAME_KEY, n);
  else localStorage.removeItem(NAME_KEY);
}

function headers(extra = {}) {
  const h = { ...extra };
  const t = getToken();
  if (t) h.Authorization = `Bearer ${t}`;
  return h;
}

async function errorFrom(res, path) {
  let type = 'http_error';
  let message = res.statusText || 'request failed';
  try {
    const j = await res.json();
    if (j && j.error) {
      type = j.error.type || type;
      message = j.error.message || message;
    }
  } catch {
    // not JSON: keep the status line
  }
  return new ApiError(res.status, type, message, path);
}

// fetch() that throws ApiError on a non-2xx answer and on network failure.
export async function request(method, path, { json, body, contentType, query, signal } = {}) {
  let url = path;
  if (query) {
    const q = new URLSearchParams();
    for (const [k, v] of Object.entries(query)) if (v !== undefined && v !== null && v !== '') q.set(k, v);
    const s = q.toString();
    if (s) url += (url.includes('?') ? '&' : '?') + s;
  }
  const init = { method, headers: headers(), signal };
  if (json !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(json);
  } else if (body !== undefined) {
    if (contentType) init.headers['Content-Type'] = contentType;
    init.body = body;
  }
  let res;
  try {
    res = await fetch(url, init);
  } catch (e) {
    if (e.name === 'AbortError') throw e;
    throw new ApiError(0, 'network', `the daemon did not answer (${e.message})`, path);
  }
  if (!res.ok) throw await errorFrom(res, path);
  return res;
}

export async function getJson(path, query) {
  return (await request('GET', path, { query })).json();
}
export async function sendJson(method, path, json) {
  const res = await request(method, path, { json });
  const text = await res.text();
  return text ? JSON.parse(text) : {};
}
export async function getBlob(path) {
  return (await request('GET', path)).blob();
}

// ---- the spec: which routes this daemon serves, and who may call them -------------

let spec = null;
export async function loadSpec() {
  const res = await fetch('/v1/openapi.json');
  if (!res.ok) throw await errorFrom(res, '/v1/openapi.json');
  spec = await res.json();
  return spec;
}

// The route entry for a method and a templated path ("/v1/jobs/{id}"), or null.
export function route(method, path) {
  const ops = spec && spec.paths && spec.paths[path];
  return (ops && ops[method.toLowerCase()]) || null;
}
export function hasRoute(method, path) {
  return route(method, path) !== null;
}
export function routeRole(method, path) {
  const r = route(method, path);
  return r ? r['x-role'] || 'operator' : null;
}

// ---- server-sent events through fetch ------------------------------------------------

// Calls onEvent({event, data}) for each event until the stream ends or signal aborts.
export async function streamEvents(path, onEvent, signal) {
  const res = await request('GET', path, { signal });
  const reader = res.body.getReader();
  const decoder = new TextDecoder();
  let buf = '';
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buf += decoder.decode(value, { stream: true }).replace(/\r\n?/g, '\n');
    let cut;
    while ((cut = buf.indexOf('\n\n')) >= 0) {
      const block = buf.slice(0, cut);
      buf = buf.slice(cut + 2);
      const ev = { event: 'message', data: '' };
      const data = [];
      for (const line of block.split('\n')) {
        if (!line || line.startsWith(':')) continue;
        const colon = line.indexOf(':');
        const field = colon < 0 ? line : line.slice(0, colon);
        const val = colon < 0 ? '' : line.slice(colon + 1).replace(/^ /, '');
        if (field === 'event') ev.event = val;
        else if (field === 'data') data.push(val);
        else if (field === 'id') ev.id = val;
      }
      ev.data = data.join('\n');
      if (data.length || ev.event !== 'message') onEvent(ev);
    }
  }
}
