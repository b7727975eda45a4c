// The console shell: token and role, the readiness pill, and hash routing between
// the views (#/buffer, #/buffer/12, #/captions, #/jobs, #/jobs/7, #/models, #/plan).
import { ApiError, getJson, getOperatorName, getToken, hasRoute, loadSpec, roleRank, setOperatorName, setToken } from './api.js';
import { errorText, notify, regateAll, setCurrentRole, showError } from './ui.js';
import * as buffer from './view-buffer.js';
import * as captions from './view-captions.js';
import * as jobs from './view-jobs.js';
import * as models from './view-models.js';
import * as plan from './view-plan.js';

const views = { buffer, captions, jobs, models, plan };
let cleanup = null;
let role = 'operator';

// What the token may do: the daemon says (GET /v1/whoami: the role and the token's
// name, or the implicit role of a daemon without tokens; 401: no valid token).
async function detectRole() {
  const status = document.getElementById('token-status');
  const button = document.getElementById('token-button');
  let label;
  if (!hasRoute('GET', '/v1/whoami')) {
    role = 'operator';
    label = getToken() ? 'set (role not checked)' : 'none';
    status.textContent = 'This daemon does not serve /v1/whoami, so the token\'s role cannot be checked.';
  } else {
    try {
      const me = await getJson('/v1/whoami');
      role = me.role || 'none';
      if (me.auth === 'none') {
        label = 'none needed (local)';
        status.textContent = 'No token: this daemon runs without tokens (loopback development), every action is allowed.';
      } else {
        label = `${role} (${me.token})`;
        status.textContent = roleRank(role) >= roleRank('operator')
          ? `The ${role} token "${me.token}" may curate, run jobs and activate models.`
          : `A ${role} token ("${me.token}"): curation, jobs and activation are hidden or disabled.`;
      }
    } catch (e) {
      if (e instanceof ApiError && e.status === 401) {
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
    if (res.ok && j.store === 'full') {
      // Plans go on; uploads and captions answer 507 until space is freed.
      pill.textContent = `ready · model ${j.model_version || '?'} · disk full`;
      pill.className = 'pill pill-warn';
      pill.title = j.store_message || 'the data directory is full: writes fail until space is freed';
    } else if (res.ok) {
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
