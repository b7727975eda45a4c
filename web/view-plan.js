// The plan viewer: the camera image beside a top-down grid with the LiDAR points,
// the five candidate trajectories, the selected one and the goal — for a frame
// uploaded here (POST /v1/plan) or a recent plan (kept in this browser).
import { sendJson } from './api.js';
import { badge, clear, fill, fmtNum, gate, h, notify, showError } from './ui.js';

const RECENT_KEY = 'olivia.recentPlans';
const COLORS = ['#4e79a7', '#f28e2b', '#59a14f', '#b07aa1', '#76b7b2', '#edc948', '#ff9da7'];

// ---- LiDAR files -> [[x, y, z], ...] (for drawing) and the request's lidar field ----

function parsePcd(buf) {
  const bytes = new Uint8Array(buf);
  let end = -1;
  let header = '';
  for (let i = 0, lineStart = 0; i < Math.min(bytes.length, 4096); i++) {
    if (bytes[i] === 10) {
      const line = new TextDecoder().decode(bytes.subarray(lineStart, i)).trim();
      header += line + '\n';
      lineStart = i + 1;
      if (line.startsWith('DATA')) { end = i + 1; break; }
    }
  }
  if (end < 0) throw new Error('lidar: not a PCD file (no DATA line in the header)');
  const get = (k) => (header.match(new RegExp(`^${k} (.*)$`, 'm')) || [, ''])[1].trim().split(/\s+/);
  const fields = get('FIELDS');
  const sizes = get('SIZE').map(Number);
  const types = get('TYPE');
  const counts = get('COUNT').length === fields.length ? get('COUNT').map(Number) : fields.map(() => 1);
  const n = Number(get('POINTS')[0] || get('WIDTH')[0]);
  const data = get('DATA')[0];
  const idx = ['x', 'y', 'z'].map((f) => fields.indexOf(f));
  if (idx.some((i) => i < 0)) throw new Error('lidar: the PCD file has no x y z fields');
  const pts = [];
  if (data === 'ascii') {
    const text = new TextDecoder().decode(bytes.subarray(end));
    for (const line of text.split('\n')) {
      const v = line.trim().split(/\s+/).map(Number);
      if (v.length >= fields.length) pts.push(idx.map((i) => v[i]));
    }
  } else if (data === 'binary') {
    const offs = [];
    let stride = 0;
    fields.forEach((f, i) => { offs.push(stride); stride += sizes[i] * counts[i]; });
    const view = new DataView(buf, end);
    for (let p = 0; p < n && (p + 1) * stride <= view.byteLength; p++) {
      pts.push(idx.map((i) => (types[i] === 'F' && sizes[i] === 8 ? view.getFloat64(p * stride + offs[i], true) : view.getFloat32(p * stride + offs[i], true))));
    }
  } else {
    return { points: [], note: `PCD ${data}: sent to the daemon as is, not drawn here` };
  }
  return { points: pts };
}

async function readLidar(file, format) {
  const buf = await file.arrayBuffer();
  const fmt = format !== 'auto' ? format : /\.pcd$/i.test(file.name) ? 'pcd' : /\.json$/i.test(file.name) ? 'points' : 'xyz_f32';
  if (fmt === 'points') {
    const j = JSON.parse(new TextDecoder().decode(buf));
    const points = Array.isArray(j) ? j : j.points;
    if (!Array.isArray(points)) throw new Error('lidar: a JSON file must hold [[x,y,z], ...] or {"points": [...]}');
    return { field: { points }, points };
  }
  const data = await toBase64(file);
  if (fmt === 'pcd') {
    const parsed = parsePcd(buf);
    return { field: { format: 'pcd', data }, points: parsed.points, note: parsed.note };
  }
  if (buf.byteLength % 12 !== 0) throw new Error(`lidar: expected float32 xyz triples, got ${buf.byteLength} bytes`);
  const f = new Float32Array(buf.slice(0));
  const points = [];
  for (let i = 0; i + 2 < f.length; i += 3) points.push([f[i], f[i + 1], f[i + 2]]);
  return { field: { format: 'xyz_f32', data }, points };
}

function toBase64(blob) {
  return new Promise((resolve, reject) => {
    const r = new FileReader();
    r.onload = () => resolve(String(r.result).replace(/^data:[^,]*,/, ''));
    r.onerror = () => reject(r.error);
    r.readAsDataURL(blob);
  });
}

// A small JPEG of the camera image, to keep with a recent plan.
async function thumbnail(url, maxW = 320) {
  const img = new Image();
  img.src = url;
  await img.decode();
  const scale = Math.min(1, maxW / img.naturalWidth);
  const c = document.createElement('canvas');
  c.width = Math.max(1, Math.round(img.naturalWidth * scale));
  c.height = Math.max(1, Math.round(img.naturalHeight * scale));
  c.getContext('2d').drawImage(img, 0, 0, c.width, c.height);
  return c.toDataURL('image/jpeg', 0.8);
}

// ---- drawing ---------------------------------------------------------------------------

// Top-down in the robot frame: +x (forward) up the canvas, +y (left) to the left.
export function drawPlan(canvas, plan, points, goal) {
  const dpr = window.devicePixelRatio || 1;
  const W = canvas.clientWidth || 480;
  const H = canvas.clientHeight || 480;
  canvas.width = Math.round(W * dpr);
  canvas.height = Math.round(H * dpr);
  const ctx = canvas.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.fillStyle = '#fbfcfe';
  ctx.fillRect(0, 0, W, H);

  const trajs = (plan && plan.trajectories) || [];
  const xs = [0, 1], ys = [-1, 1];
  for (const t of trajs) for (const p of t.poses || []) { xs.push(p[0]); ys.push(p[1]); }
  if (goal) { xs.push(goal.x); ys.push(goal.y); }
  const near = (points || []).filter((p) => Math.hypot(p[0], p[1]) < 8);
  for (const p of near) { xs.push(p[0]); ys.push(p[1]); }
  const extent = Math.max(2, Math.max(...xs.map(Math.abs), ...ys.map(Math.abs)) * 1.1);
  const scale = (Math.min(W, H) / 2) / extent;
  const cx = W / 2, cy = H * 0.62;
  const P = (x, y) => [cx - y * scale, cy - x * scale];

  // 1 m grid
  ctx.lineWidth = 1;
  const reach = Math.ceil(extent * 2);
  for (let m = -reach; m <= reach; m++) {
    ctx.strokeStyle = m === 0 ? '#b9c3d0' : '#e4e9f0';
    let [a, b] = [P(m, -reach), P(m, reach)];
    ctx.beginPath(); ctx.moveTo(...a); ctx.lineTo(...b); ctx.stroke();
    [a, b] = [P(-reach, m), P(reach, m)];
    ctx.beginPath(); ctx.moveTo(...a); ctx.lineTo(...b); ctx.stroke();
  }
  ctx.fillStyle = '#6b7785';
  ctx.font = '11px system-ui, sans-serif';
  for (let m = 1; m <= reach; m++) {
    const [x, y] = P(m, 0);
    if (y > 10) ctx.fillText(`${m} m`, x + 3, y - 2);
  }

  // LiDAR points, darker when higher
  for (const p of points || []) {
    const [x, y] = P(p[0], p[1]);
    if (x < 0 || y < 0 || x > W || y > H) continue;
    const z = Math.max(-0.5, Math.min(2, p[2] || 0));
    ctx.fillStyle = `rgba(40, 50, 70, ${0.25 + 0.3 * (z + 0.5) / 2.5})`;
    ctx.fillRect(x - 1, y - 1, 2, 2);
  }

  // candidates, then the selected one on top
  const order = trajs.map((_, i) => i).sort((a, b) => (a === plan.selected) - (b === plan.selected));
  for (const i of order) {
    const t = trajs[i];
    const sel = i === plan.selected;
    ctx.beginPath();
    (t.poses || []).forEach((p, j) => { const [x, y] = P(p[0], p[1]); if (j) ctx.lineTo(x, y); else ctx.moveTo(x, y); });
    if (sel) { ctx.lineWidth = 7; ctx.strokeStyle = 'rgba(255,255,255,0.9)'; ctx.stroke(); }
    ctx.lineWidth = sel ? 4 : 2;
    ctx.strokeStyle = COLORS[i % COLORS.length];
    ctx.setLineDash(sel ? [] : [6, 4]);
    ctx.stroke();
    ctx.setLineDash([]);
    const last = (t.poses || [])[(t.poses || []).length - 1];
    if (last) {
      const [x, y] = P(last[0], last[1]);
      ctx.fillStyle = COLORS[i % COLORS.length];
      ctx.beginPath(); ctx.arc(x, y, sel ? 5 : 3, 0, Math.PI * 2); ctx.fill();
      ctx.fillStyle = '#1d2733';
      ctx.font = sel ? 'bold 12px system-ui, sans-serif' : '11px system-ui, sans-serif';
      ctx.fillText(sel ? `τ${i} selected` : `τ${i}`, x + 6, y + 4);
    }
  }

  // goal
  if (goal) {
    const [gx, gy] = P(goal.x, goal.y);
    ctx.strokeStyle = '#c0392b';
    ctx.lineWidth = 2.5;
    ctx.beginPath(); ctx.moveTo(gx - 7, gy - 7); ctx.lineTo(gx + 7, gy + 7); ctx.moveTo(gx + 7, gy - 7); ctx.lineTo(gx - 7, gy + 7); ctx.stroke();
    const phi = goal.phi || 0;
    const [hx, hy] = P(goal.x + 0.6 * Math.cos(phi), goal.y + 0.6 * Math.sin(phi));
    ctx.beginPath(); ctx.moveTo(gx, gy); ctx.lineTo(hx, hy); ctx.stroke();
    ctx.fillStyle = '#c0392b';
    ctx.font = 'bold 12px system-ui, sans-serif';
    ctx.fillText('goal', gx + 9, gy - 6);
  }

  // the robot at the origin, facing +x
  const [rx, ry] = P(0, 0);
  ctx.fillStyle = '#1f4e79';
  ctx.beginPath(); ctx.moveTo(rx, ry - 12); ctx.lineTo(rx - 8, ry + 8); ctx.lineTo(rx + 8, ry + 8); ctx.closePath(); ctx.fill();
}

// ---- the view ----------------------------------------------------------------------------

function loadRecent() {
  try { return JSON.parse(localStorage.getItem(RECENT_KEY) || '[]'); } catch { return []; }
}
function saveRecent(list) {
  for (let n = list.length; n > 0; n--) {
    try { localStorage.setItem(RECENT_KEY, JSON.stringify(list.slice(0, n))); return; } catch { /* quota: keep fewer */ }
  }
}

export async function render(main) {
  const imageInput = h('input', { type: 'file', id: 'plan-image', accept: 'image/png,image/jpeg', required: true });
  const lidarInput = h('input', { type: 'file', id: 'plan-lidar', accept: '.pcd,.bin,.f32,.xyz,.json' });
  const fmt = h('select', { id: 'plan-lidar-format' }, ['auto', 'xyz_f32', 'pcd', 'points'].map((f) => h('option', { value: f }, f === 'points' ? 'JSON points' : f)));
  const num = (id, v, step = '0.1') => h('input', { type: 'number', id, value: v, step, required: true, class: 'num' });
  const gx = num('goal-x', '4.0'), gy = num('goal-y', '0.5'), gphi = num('goal-phi', '0.0', '0.05');
  const vel = num('vel-v', '0.0', '0.05'), omega = num('vel-omega', '0.0', '0.05');
  const shield = h('input', { type: 'checkbox', id: 'plan-shield', checked: true });
  const robot = h('input', { type: 'text', id: 'plan-robot', placeholder: 'console', class: 'short-input' });
  const store = h('input', { type: 'checkbox', id: 'plan-store', checked: false });
  const submit = gate(h('button', { type: 'submit', class: 'primary', id: 'plan-submit' }, 'Plan'), 'POST', '/v1/plan');
  const formError = h('div', { 'aria-live': 'polite' });
  const form = h('form', { class: 'plan-form', id: 'plan-form' },
    h('div', { class: 'field' }, h('label', { for: 'plan-image' }, 'Camera image (PNG/JPEG)'), imageInput),
    h('div', { class: 'field' }, h('label', { for: 'plan-lidar' }, 'LiDAR file (.pcd, raw float32 xyz, JSON points)'), lidarInput),
    h('div', { class: 'field' }, h('label', { for: 'plan-lidar-format' }, 'LiDAR format'), fmt),
    h('fieldset', { class: 'goal' }, h('legend', {}, 'Goal in the robot frame (m, m, rad)'),
      h('label', { for: 'goal-x' }, 'x'), gx, h('label', { for: 'goal-y' }, 'y'), gy, h('label', { for: 'goal-phi' }, 'φ'), gphi),
    h('fieldset', { class: 'goal' }, h('legend', {}, 'Robot velocity now (odometry: m/s, rad/s)'),
      h('label', { for: 'vel-v' }, 'v'), vel, h('label', { for: 'vel-omega' }, 'ω'), omega),
    h('div', { class: 'field' }, h('label', { for: 'plan-robot' }, 'Robot id'), robot),
    h('div', { class: 'field check' }, shield, h('label', { for: 'plan-shield' }, 'Safety shield (veto trajectories through LiDAR points)')),
    h('div', { class: 'field check' }, store, h('label', { for: 'plan-store' }, 'Keep the frame in the LLU buffer')),
    h('div', { class: 'actions' }, submit), formError);

  const recentList = h('ul', { class: 'recent', 'aria-label': 'Recent plans' });
  const openJson = h('input', { type: 'file', id: 'plan-json', accept: '.json,application/json' });
  const result = h('div', { class: 'plan-result', id: 'plan-result' });

  main.append(h('section', { class: 'view view-plan' },
    h('div', { class: 'toolbar' }, h('h1', {}, 'Plan viewer')),
    h('div', { class: 'plan-layout' },
      h('div', { class: 'panel' }, h('h2', {}, 'Plan a frame'), form,
        h('h2', {}, 'Recent plans'), recentList,
        h('div', { class: 'field' }, h('label', { for: 'plan-json' }, 'Open a saved plan (the JSON of POST /v1/plan, e.g. olivia plan --json)'), openJson)),
      result)));

  function showRecent() {
    clear(recentList);
    const list = loadRecent();
    if (!list.length) recentList.append(h('li', { class: 'muted' }, 'None yet in this browser.'));
    list.forEach((r, i) => recentList.append(h('li', {}, h('button', { class: 'link', onclick: () => display(r) },
      `${r.at.slice(11, 19)} · ${r.plan.model_version || '?'} · τ${r.plan.selected} · v ${fmtNum(r.plan.control && r.plan.control.v, 2)}`),
    i === 0 ? ' (latest)' : '')));
  }

  function display({ plan, points, goal, image, note }) {
    const canvas = h('canvas', { class: 'plan-canvas', id: 'plan-canvas', role: 'img',
      'aria-label': `Top-down view: ${(plan.trajectories || []).length} trajectories, selected ${plan.selected}, ${(points || []).length} LiDAR points` });
    const legend = h('ol', { class: 'traj-legend', start: '0' }, (plan.trajectories || []).map((t, i) => {
      const sw = h('span', { class: 'swatch' });
      sw.style.background = COLORS[i % COLORS.length];
      return h('li', { class: i === plan.selected ? 'selected' : '' }, sw, `τ${i} score ${fmtNum(t.score, 3)}`, i === plan.selected ? badge('selected', 'accepted') : null);
    }));
    const ctx = plan.context || {};
    const timing = Object.entries(plan.timing_ms || {}).map(([k, v]) => `${k} ${fmtNum(v, 1)}`).join(' · ');
    fill(result, 
      h('div', { class: 'plan-views' },
        h('figure', {}, image ? h('img', { src: image, alt: 'Camera image of this plan', class: 'camera' }) : h('div', { class: 'camera missing' }, 'no image kept'),
          h('figcaption', {}, 'Camera')),
        h('figure', {}, canvas, h('figcaption', {}, 'Top-down, robot frame: forward is up, 1 m grid', note ? ` · ${note}` : ''))),
      h('div', { class: 'plan-facts' },
        legend,
        h('dl', { class: 'meta' },
          h('dt', {}, 'control'), h('dd', {}, `v ${fmtNum(plan.control && plan.control.v, 3)} m/s · ω ${fmtNum(plan.control && plan.control.omega, 3)} rad/s`),
          h('dt', {}, 'goal'), h('dd', {}, plan.goal ? `${fmtNum(plan.goal.distance, 2)} m · ${plan.goal.mode}${plan.goal.reached ? ' (reached)' : ''}` : '—'),
          h('dt', {}, 'shield'), h('dd', { id: 'plan-shield-state' }, !plan.shield ? '—' : !plan.shield.enabled ? 'off'
            : plan.shield.action === 'none' ? 'on · the selected trajectory is clear'
              : plan.shield.action === 'stop' ? 'on · no trajectory is clear: stop' : `on · replaced τ${plan.shield.original} (it passes a LiDAR point)`),
          h('dt', {}, 'model'), h('dd', { class: 'mono' }, plan.model_version || '—'),
          h('dt', {}, 'context'), h('dd', {}, ctx.caption ? `“${ctx.caption}” (similarity ${fmtNum(ctx.similarity, 2)})` : '—'),
          h('dt', {}, 'buffered as'), h('dd', {}, plan.image_id ? h('a', { href: `#/buffer/${plan.image_id}` }, `image #${plan.image_id}`) : '—'),
          h('dt', {}, 'timing ms'), h('dd', {}, timing || '—'))));
    requestAnimationFrame(() => drawPlan(canvas, plan, points, goal));
  }

  form.addEventListener('submit', async (e) => {
    e.preventDefault();
    clear(formError);
    const file = imageInput.files[0];
    if (!file) { formError.append(h('p', { class: 'inline-error', role: 'alert' }, 'Choose a camera image.')); return; }
    try {
      const lidar = lidarInput.files[0] ? await readLidar(lidarInput.files[0], fmt.value) : { field: { points: [] }, points: [] };
      const goal = { x: Number(gx.value), y: Number(gy.value), phi: Number(gphi.value) };
      const body = { image: await toBase64(file), lidar: lidar.field, goal, store: store.checked,
        velocity: { v: Number(vel.value), omega: Number(omega.value) }, shield: shield.checked };
      if (robot.value.trim()) body.robot_id = robot.value.trim();
      submit.disabled = true;
      const plan = await sendJson('POST', '/v1/plan', body);
      const url = URL.createObjectURL(file);
      let image = url;
      try { image = await thumbnail(url, 480); } catch { /* show the full image */ }
      const pts = lidar.points.length > 6000 ? lidar.points.filter((_, i) => i % Math.ceil(lidar.points.length / 6000) === 0) : lidar.points;
      const entry = { at: new Date().toISOString(), plan, points: pts, goal, image, note: lidar.note };
      saveRecent([entry, ...loadRecent()].slice(0, 5));
      showRecent();
      display(entry);
      notify('ok', `Planned: trajectory ${plan.selected} selected.`);
    } catch (err) {
      showError(err, formError);
    } finally {
      submit.disabled = false;
      gate(submit, 'POST', '/v1/plan');
    }
  });

  openJson.addEventListener('change', async () => {
    try {
      const plan = JSON.parse(await openJson.files[0].text());
      if (!Array.isArray(plan.trajectories)) throw new Error('not a plan response: no "trajectories"');
      display({ plan, points: [], goal: null, image: null, note: 'no LiDAR in a saved response' });
    } catch (err) {
      showError(err, formError);
    }
  });

  showRecent();
  const recent = loadRecent();
  if (recent.length) display(recent[0]);
  else result.append(h('p', { class: 'muted' }, 'Upload a frame, or open a recent plan, to see the five trajectories.'));
  return null;
}
