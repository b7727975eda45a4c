// Test harness for the console's browser tests: a real oliviad on a free port with a
// temporary --data dir and real tokens, Debian's Chromium through playwright-core,
// pages that fail on any console error or page error, screenshots as artefacts,
// and small PNG frames made here (no fixtures to ship).
import { spawn, spawnSync } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync, createWriteStream, existsSync } from 'node:fs';
import { createServer } from 'node:net';
import { tmpdir } from 'node:os';
import { dirname, join, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import { deflateSync } from 'node:zlib';
import { chromium } from 'playwright-core';

const here = dirname(fileURLToPath(import.meta.url));
export const repoRoot = resolve(here, '..', '..');
export const artifacts = resolve(process.env.OLIVIA_WEB_ARTIFACTS || join(here, 'artifacts'));
mkdirSync(artifacts, { recursive: true });

export const oliviadPath = resolve(process.env.OLIVIA_OLIVIAD || join(repoRoot, 'build', 'release', 'server', 'oliviad'));
export const chromiumPath = process.env.OLIVIA_CHROMIUM || '/usr/bin/chromium';

function freePort() {
  return new Promise((res, rej) => {
    const s = createServer();
    s.unref();
    s.on('error', rej);
    s.listen(0, '127.0.0.1', () => {
      const { port } = s.address();
      s.close(() => res(port));
    });
  });
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

// `oliviad token create` prints the token once; the last non-empty line that looks like one.
function createToken(dataDir, role, name) {
  const r = spawnSync(oliviadPath, ['token', 'create', '--role', role, '--name', name, '--data', dataDir], { encoding: 'utf8' });
  if (r.status !== 0) throw new Error(`oliviad token create failed (${r.status}): ${r.stderr}`);
  const words = r.stdout.split(/\s+/).filter((w) => /^[A-Za-z0-9._~+/=-]{20,}$/.test(w));
  if (!words.length) throw new Error(`no token in the output of oliviad token create: ${r.stdout}`);
  return words[words.length - 1];
}

export class Daemon {
  constructor(name) {
    this.name = name;
  }

  async start({ tokens = true, extraArgs = [] } = {}) {
    if (!existsSync(oliviadPath)) throw new Error(`no oliviad at ${oliviadPath} (set OLIVIA_OLIVIAD or build the release preset)`);
    this.dir = mkdtempSync(join(tmpdir(), `olivia-web-${this.name}-`));
    this.data = join(this.dir, 'data');
    mkdirSync(this.data);
    this.tokens = {};
    if (tokens) {
      this.tokens.operator = createToken(this.data, 'operator', 'alice');
      this.tokens.robot = createToken(this.data, 'robot', 'jackal-3');
      this.tokens.admin = createToken(this.data, 'admin', 'root');
    }
    this.port = await freePort();
    this.base = `http://127.0.0.1:${this.port}`;
    this.logPath = join(artifacts, `oliviad-${this.name}.log`);
    const log = createWriteStream(this.logPath);
    this.proc = spawn(oliviadPath, ['--listen', `127.0.0.1:${this.port}`, '--data', this.data,
      '--web-dir', join(repoRoot, 'web'), '--threads', '8', ...extraArgs], { stdio: ['ignore', 'pipe', 'pipe'] });
    this.proc.stdout.pipe(log);
    this.proc.stderr.pipe(log);
    this.exited = new Promise((r) => this.proc.on('exit', (code, sig) => r({ code, sig })));
    const deadline = Date.now() + 20000;
    for (;;) {
      if (this.proc.exitCode !== null) throw new Error(`oliviad exited with ${this.proc.exitCode}; see ${this.logPath}`);
      try {
        const r = await fetch(`${this.base}/healthz`);
        if (r.ok) break;
      } catch { /* not listening yet */ }
      if (Date.now() > deadline) throw new Error(`oliviad did not answer /healthz in 20 s; see ${this.logPath}`);
      await sleep(100);
    }
    const spec = await (await fetch(`${this.base}/v1/openapi.json`)).json();
    this.spec = spec;
    return this;
  }

  hasRoute(method, path) {
    return !!(this.spec.paths[path] && this.spec.paths[path][method.toLowerCase()]);
  }

  // Fails the calling test with a clear reason when the daemon lacks a route.
  requireRoutes(...routes) {
    const missing = routes.filter((r) => { const [m, p] = r.split(' '); return !this.hasRoute(m, p); });
    if (missing.length) throw new Error(`the daemon does not serve ${missing.join(', ')} yet (not in /v1/openapi.json): this step waits on those routes`);
  }

  // fetch against the daemon as a role; returns {status, json, text, headers}.
  async api(method, path, { role = 'operator', json, body, contentType } = {}) {
    const headers = {};
    if (role && this.tokens[role]) headers.Authorization = `Bearer ${this.tokens[role]}`;
    let payload = body;
    if (json !== undefined) { headers['Content-Type'] = 'application/json'; payload = JSON.stringify(json); }
    else if (contentType) headers['Content-Type'] = contentType;
    const r = await fetch(`${this.base}${path}`, { method, headers, body: payload });
    const text = await r.text();
    let parsed = null;
    try { parsed = JSON.parse(text); } catch { /* not JSON */ }
    return { status: r.status, json: parsed, text, headers: r.headers };
  }

  async apiOk(method, path, opts) {
    const r = await this.api(method, path, opts);
    if (r.status < 200 || r.status >= 300) throw new Error(`${method} ${path} -> ${r.status}: ${r.text.slice(0, 300)}`);
    return r.json;
  }

  // Uploads PNG frames as multipart (part name "image"); returns the image records.
  async uploadImages(pngs) {
    const form = new FormData();
    pngs.forEach((png, i) => form.append('image', new Blob([png], { type: 'image/png' }), `frame-${i}.png`));
    const r = await fetch(`${this.base}/v1/images`, { method: 'POST', headers: { Authorization: `Bearer ${this.tokens.operator}` }, body: form });
    const text = await r.text();
    if (!r.ok) throw new Error(`POST /v1/images -> ${r.status}: ${text.slice(0, 300)}`);
    const j = JSON.parse(text);
    const list = j.images || (Array.isArray(j) ? j : [j.image || j]);
    return list.map((x) => x.image || x);
  }

  async stop() {
    if (this.proc && this.proc.exitCode === null) {
      this.proc.kill('SIGTERM');
      const t = setTimeout(() => this.proc.kill('SIGKILL'), 10000);
      await this.exited;
      clearTimeout(t);
    }
    if (this.dir && !process.env.OLIVIA_WEB_KEEP) rmSync(this.dir, { recursive: true, force: true });
  }
}

// ---- the browser -----------------------------------------------------------------------

export async function launchBrowser(name) {
  const profile = mkdtempSync(join(tmpdir(), `olivia-chromium-${name}-`));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: chromiumPath,
    headless: true,
    viewport: { width: 1440, height: 900 },
    deviceScaleFactor: 1,
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--disable-dev-shm-usage'],
  });
  return {
    context,
    async close() {
      await context.close();
      rmSync(profile, { recursive: true, force: true });
    },
  };
}

// A page whose console errors, page errors and requests outside the daemon are
// recorded; check() throws when any arrived that the test did not allow.
export async function openPage(browser, daemon, { role = 'operator', token } = {}) {
  const page = await browser.context.newPage();
  const problems = [];
  const allowed = [];
  const isAllowed = (text) => allowed.some((re) => re.test(text));
  page.on('console', (msg) => {
    if (msg.type() !== 'error') return;
    const loc = msg.location();
    const text = `console error: ${msg.text()}${loc && loc.url ? ` (${loc.url}:${loc.lineNumber})` : ''}`;
    // The one standing exception: Chromium logs every non-2xx fetch, and /readyz answers
    // 503 by design while no model is loaded; the console shows that state in its pill.
    if (/status of 503/.test(text) && loc && /\/readyz$/.test(loc.url || '')) return;
    if (!isAllowed(text)) problems.push(text);
  });
  page.on('pageerror', (err) => problems.push(`page error: ${err.message}\n${err.stack || ''}`));
  page.on('request', (req) => {
    const url = req.url();
    if (!url.startsWith(daemon.base) && !/^(data|blob):/.test(url)) problems.push(`request outside the daemon: ${url}`);
  });
  page.on('dialog', (d) => d.accept());
  const tok = token !== undefined ? token : daemon.tokens[role] || '';
  await page.addInitScript(([t]) => {
    if (!sessionStorage.getItem('olivia.test.init')) {
      sessionStorage.setItem('olivia.test.init', '1');
      if (t) localStorage.setItem('olivia.token', t); else localStorage.removeItem('olivia.token');
      localStorage.setItem('olivia.operator', 'alice');
    }
  }, [tok]);
  page.olivia = {
    problems,
    // Allows console errors matching re while fn runs (an expected 403, say).
    async allowing(re, fn) {
      allowed.push(re);
      try { return await fn(); } finally { allowed.splice(allowed.indexOf(re), 1); }
    },
    check() {
      if (problems.length) throw new Error(`the page reported:\n  ${problems.join('\n  ')}`);
    },
  };
  return page;
}

export async function gotoView(page, daemon, hash) {
  await page.goto(`${daemon.base}/${hash}`);
  await page.waitForSelector('body[data-ready="true"]', { timeout: 15000 });
}

export async function screenshot(page, name, opts = {}) {
  const path = join(artifacts, `${name}.png`);
  await page.screenshot({ path, fullPage: opts.fullPage ?? false, ...opts });
  return path;
}

// ---- PNG frames ------------------------------------------------------------------------

const CRC_TABLE = (() => {
  const t = new Uint32Array(256);
  for (let n = 0; n < 256; n++) {
    let c = n;
    for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
    t[n] = c >>> 0;
  }
  return t;
})();
function crc32(buf) {
  let c = 0xffffffff;
  for (const b of buf) c = CRC_TABLE[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}
function chunk(type, data) {
  const len = Buffer.alloc(4);
  len.writeUInt32BE(data.length);
  const td = Buffer.concat([Buffer.from(type, 'ascii'), data]);
  const crc = Buffer.alloc(4);
  crc.writeUInt32BE(crc32(td));
  return Buffer.concat([len, td, crc]);
}

// A w x h RGB PNG of a corridor-like scene: floor, walls, a "person" whose place and
// colour depend on seed, so every seed gives different bytes (and a different sha256).
export function makePng(seed, w = 160, h = 120) {
  const raw = Buffer.alloc((w * 3 + 1) * h);
  const px = 40 + ((seed * 37) % (w - 80));
  const hue = [(seed * 83) % 256, (seed * 151) % 256, (seed * 29 + 90) % 256];
  for (let y = 0; y < h; y++) {
    raw[y * (w * 3 + 1)] = 0;
    for (let x = 0; x < w; x++) {
      const o = y * (w * 3 + 1) + 1 + x * 3;
      let rgb;
      if (y > h * 0.6) rgb = [120 + (y % 8), 110, 100];  // floor
      else if (x < w * 0.18 || x > w * 0.82) rgb = [200, 205, 215];  // walls
      else rgb = [170 - y / 2, 185 - y / 3, 210];  // far wall
      if (Math.abs(x - px) < 8 && y > h * 0.3 && y < h * 0.8) rgb = hue;  // a person
      raw[o] = rgb[0]; raw[o + 1] = rgb[1]; raw[o + 2] = rgb[2];
    }
  }
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(w, 0);
  ihdr.writeUInt32BE(h, 4);
  ihdr[8] = 8; ihdr[9] = 2; ihdr[10] = 0; ihdr[11] = 0; ihdr[12] = 0;
  return Buffer.concat([Buffer.from([137, 80, 78, 71, 13, 10, 26, 10]), chunk('IHDR', ihdr),
    chunk('IDAT', deflateSync(raw)), chunk('IEND', Buffer.alloc(0))]);
}

// A ring of LiDAR points (a corridor with a person ahead) as raw float32 xyz.
export function makeLidar() {
  const pts = [];
  for (let i = 0; i < 200; i++) { const x = i * 0.05; pts.push([x, 1.5, 0.2], [x, -1.5, 0.2]); }
  for (let a = 0; a < 30; a++) { const t = (a / 30) * Math.PI * 2; pts.push([3 + 0.25 * Math.cos(t), 0.3 + 0.25 * Math.sin(t), 1.0]); }
  const f = new Float32Array(pts.flat());
  return Buffer.from(f.buffer);
}
