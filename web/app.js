// The console shell: token and role, the readiness pill, and hash routing between
// the views (#/buffer, #/buffer/12, #/captions, #/jobs, #/jobs/7, #/models, #/plan).
import { ApiError, getOperatorName, getToken, hasRoute, loadSpec, request, routeRole, setOperatorName, setToken } from './api.js';
import { errorText, notify, regateAll, setCurrentRole, showError } from './ui.js';
import * as buffer from './view-buffer.js';
import * as captions from './view-captions.js';
import * as jobs from './view-jobs.js';
import * as models from './view-models.js';
import * as plan from './view-plan.js';

const views = { buffer, captions, jobs, models, plan };
let cleanup = null;
let role = 'operator';

// What the token may do: one call to an operator route tells it (200: operator or
// higher; 403 names the token's role; 401: no valid token).
async function detectRole() {
  const status = document.getElementById('token-status');
  const button = document.getElementById('token-button');
  const probe = ['/v1/jobs', '/v1/images', '/v1/captions'].find(
    (p) => hasRoute('GET', p) && routeRole('GET', p) === 'operator');
  let label;
  if (!probe) {
    role = 'operator';
    label = getToken() ? 'set (role not checked)' : 'none';
    status.textContent = 'This daemon serves no operator route yet, so the token\'s role cannot be checked.';
  } else {
    try {
      await request('GET', probe, { query: { limit: 1 } });
      role = 'operator';
      label = getToken() ? 'operator' : 'none needed (local)';
      status.textContent = getToken() ? 'The token may curate, run jobs and activate models.'
        : 'No token: this daemon runs without tokens (loopback development), every action is allowed.';
    } catch (e) {
      if (e instanceof ApiError && e.status === 403) {
        const m = /the token has (\w+)/.exec(e.message);
        role = m ? m[1] : 'robot';
        label = role;
        status.textContent = `A ${role} token: curation, jobs and activation are hidden or disabled.`;
      } else if (e instanceof ApiError && e.status === 401) {
        role = 'none';
        label = getToken() ? 'rejected' : 'missing';
        status.textContent = getToken() ? 'The daemon does not know this token (401).'
          : 'This daemon needs a token: paste one above.';
      } else {
        role = 'operator';
        label = 'unchecked';
        status.textContent = `Could not check the token: ${errorText(e)}`;
      }
    }
  }
  setCurrentRole(role);
  document.body.dataset.role = role;
  button.textContent = `Token: ${label}`;
  regateAll();
}

async function pollReady() {
  const pill = document.getElementById('ready');
  try {
    const res = await fetch('/readyz');
    const j = await res.json().catch(() => ({}));
    if (res.ok) {
      pill.textContent = `ready · model ${j.model_version || '?'}`;
      pill.className = 'pill pill-ok';
      pill.title = '';
    } else {
      pill.textContent = 'not ready';
      pill.className = 'pill pill-warn';
      pill.title = (j.error && j.error.message) || res.statusText;
    }
  } catch {
    pill.textContent = 'daemon unreachable';
    pill.className = 'pill pill-bad';
  }
}

function parseHash() {
  const parts = (location.hash || '#/buffer').replace(/^#\/?/, '').split('/');
  const name = views[parts[0]] ? parts[0] : 'buffer';
  return { name, param: parts[1] ? decodeURIComponent(parts[1]) : null };
}

async function show() {
  const { name, param } = parseHash();
  if (cleanup) {
    try { cleanup(); } catch { /* a view's cleanup must not stop navigation */ }
    cleanup = null;
  }
  for (const a of document.querySelectorAll('#nav a')) {
    if (a.dataset.view === name) a.setAttribute('aria-current', 'page');
    else a.removeAttribute('aria-current');
  }
  const main = document.getElementById('main');
  while (main.firstChild) main.firstChild.remove();
  main.dataset.view = name;
  document.title = `${name[0].toUpperCase()}${name.slice(1)} · OLiVia-Nav console`;
  try {
    cleanup = (await views[name].render(main, param)) || null;
  } catch (e) {
    showError(e);
  }
}

function setupToken() {
  const panel = document.getElementById('token-panel');
  const button = document.getElementById('token-button');
  const input = document.getElementById('token-input');
  const name = document.getElementById('operator-input');
  button.addEventListener('click', () => {
    panel.hidden = !panel.hidden;
    button.setAttribute('aria-expanded', String(!panel.hidden));
    if (!panel.hidden) {
      input.value = getToken();
      name.value = getOperatorName() === 'console' ? '' : getOperatorName();
      input.focus();
    }
  });
  document.getElementById('token-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    setToken(input.value.trim());
    setOperatorName(name.value.trim());
    await detectRole();
    notify('info', 'Token saved.');
    show();
  });
  document.getElementById('token-clear').addEventListener('click', async () => {
    setToken('');
    input.value = '';
    await detectRole();
    show();
  });
}

async function main() {
  setupToken();
  try {
    await loadSpec();
  } catch (e) {
    showError(new Error(`Cannot read the daemon's API description: ${errorText(e)}`));
  }
  await detectRole();
  pollReady();
  setInterval(pollReady, 5000);
  window.addEventListener('hashchange', show);
  await show();
  document.body.dataset.ready = 'true';  // for the browser tests
}

main();
