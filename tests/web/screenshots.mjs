// The README's console screenshots, from a real daemon with real data: oliviad (release
// build) with the committed model/default, frames made by the simulator (`olivia sim
// generate`: camera PNG, LiDAR PCD, goal), uploaded to the LLU buffer with the teacher's
// captions, a real llu_update job started from the console and followed to its end, and a
// plan of a real frame with its LiDAR sweep and goal. Every picture waits for the console
// to say "ready" and for its data, and is checked before it is kept: the right size, not a
// near-uniform image, and the DOM shows the real thing (the camera frame, 5 trajectories,
// the LiDAR points, the loss curve, two model versions).
// Run through scripts/screenshots:
//   scripts/screenshots                     writes docs/images/console-{editor,jobs,models,plan}.png
//   scripts/screenshots --check --out DIR   the same with fewer llu_update steps, into DIR (ctest web.screenshots)
//   options: --steps N (llu_update steps; 30, or 4 with --check), --keep (keep the daemon's data dir)
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { createHash } from 'node:crypto';
import { mkdirSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve } from 'node:path';
import { pathToFileURL } from 'node:url';
import { inflateSync } from 'node:zlib';
import { Daemon, gotoView, launchBrowser, openPage, repoRoot } from './harness.mjs';

const VIEWPORT = { width: 1280, height: 800 };
const NAMES = ['console-editor', 'console-jobs', 'console-models', 'console-plan'];

function parseArgs(argv) {
  const o = { out: join(repoRoot, 'docs', 'images'), check: false, steps: null, keep: false };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === '--out') o.out = resolve(argv[++i]);
    else if (a === '--check') o.check = true;
    else if (a === '--steps') o.steps = Number(argv[++i]);
    else if (a === '--keep') o.keep = true;
    else if (a === '-h' || a === '--help') {
      console.log('usage: scripts/screenshots [--out DIR] [--check] [--steps N] [--keep]');
      process.exit(0);
    } else throw new Error(`unknown argument ${a} (see --help)`);
  }
  if (o.steps === null) o.steps = o.check ? 4 : 30;
  if (!Number.isInteger(o.steps) || o.steps < 1) throw new Error('--steps: a positive integer');
  return o;
}

const t0 = Date.now();
const say = (msg) => console.log(`[screenshots ${((Date.now() - t0) / 1000).toFixed(1).padStart(5)} s] ${msg}`);

// ---- PNG reading (Chromium's screenshots: 8-bit RGB or RGBA, not interlaced) ----------

export function readPng(buf) {
  assert.equal(buf.subarray(0, 8).toString('hex'), '89504e470d0a1a0a', 'not a PNG');
  let off = 8;
  let ihdr = null;
  const idat = [];
  while (off < buf.length) {
    const len = buf.readUInt32BE(off);
    const type = buf.toString('ascii', off + 4, off + 8);
    const data = buf.subarray(off + 8, off + 8 + len);
    if (type === 'IHDR') ihdr = { width: data.readUInt32BE(0), height: data.readUInt32BE(4), depth: data[8], colour: data[9], interlace: data[12] };
    else if (type === 'IDAT') idat.push(data);
    else if (type === 'IEND') break;
    off += 12 + len;
  }
  assert.ok(ihdr, 'PNG without IHDR');
  assert.ok(ihdr.depth === 8 && (ihdr.colour === 2 || ihdr.colour === 6) && ihdr.interlace === 0,
    `PNG: expected 8-bit RGB(A), not interlaced (depth ${ihdr.depth}, colour ${ihdr.colour}, interlace ${ihdr.interlace})`);
  const bpp = ihdr.colour === 6 ? 4 : 3;
  const stride = ihdr.width * bpp;
  const raw = inflateSync(Buffer.concat(idat));
  const px = Buffer.alloc(stride * ihdr.height);
  for (let y = 0; y < ihdr.height; y++) {
    const f = raw[y * (stride + 1)];
    const src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const cur = px.subarray(y * stride, (y + 1) * stride);
    const prev = y ? px.subarray((y - 1) * stride, y * stride) : Buffer.alloc(stride);
    for (let x = 0; x < stride; x++) {
      const a = x >= bpp ? cur[x - bpp] : 0;
      const b = prev[x];
      const c = x >= bpp ? prev[x - bpp] : 0;
      let v = src[x];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) {
        const p = a + b - c;
        const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      } else if (f !== 0) throw new Error(`PNG: unknown filter ${f} in row ${y}`);
      cur[x] = v & 0xff;
    }
  }
  return { width: ihdr.width, height: ihdr.height, bpp, px };
}

// How varied a region is: distinct colours (quantised to 5 bits a channel) and the share of
// the most common one. A blank or placeholder area has few colours and one that dominates.
export function variety(img, box = { x: 0, y: 0, w: img.width, h: img.height }) {
  const counts = new Map();
  let n = 0;
  const x0 = Math.max(0, Math.floor(box.x)), y0 = Math.max(0, Math.floor(box.y));
  const x1 = Math.min(img.width, Math.ceil(box.x + box.w)), y1 = Math.min(img.height, Math.ceil(box.y + box.h));
  for (let y = y0; y < y1; y++) {
    for (let x = x0; x < x1; x++) {
      const o = (y * img.width + x) * img.bpp;
      const k = ((img.px[o] >> 3) << 10) | ((img.px[o + 1] >> 3) << 5) | (img.px[o + 2] >> 3);
      counts.set(k, (counts.get(k) || 0) + 1);
      n++;
    }
  }
  const top = Math.max(0, ...counts.values());
  return { colours: counts.size, dominant: n ? top / n : 1 };
}

// The kept picture: right size, not near-uniform; each region of `regions` (boxes in CSS
// pixels, deviceScaleFactor 1) has real content.
function checkPicture(path, regions = {}) {
  const img = readPng(readFileSync(path));
  assert.equal(`${img.width}x${img.height}`, `${VIEWPORT.width}x${VIEWPORT.height}`, `${path}: size`);
  const all = variety(img);
  assert.ok(all.colours >= 200 && all.dominant < 0.9,
    `${path} is near-uniform: ${all.colours} colours, the commonest covers ${(all.dominant * 100).toFixed(0)}%`);
  const parts = [`${all.colours} colours`];
  for (const [name, r] of Object.entries(regions)) {
    const v = variety(img, r.box);
    assert.ok(v.colours >= r.minColours && v.dominant < (r.maxDominant ?? 0.9),
      `${path}: the ${name} (${Math.round(r.box.w)}x${Math.round(r.box.h)} at ${Math.round(r.box.x)},${Math.round(r.box.y)}) looks empty: ` +
      `${v.colours} colours, the commonest covers ${(v.dominant * 100).toFixed(0)}%`);
    parts.push(`${name} ${v.colours} colours`);
  }
  return parts.join(', ');
}

// ---- the run --------------------------------------------------------------------------

function simulate(dir) {
  const cli = resolve(process.env.OLIVIA_CLI || join(repoRoot, 'build', 'release', 'client', 'olivia'));
  // Four episodes of the paper's families (narrow hallway, blind corner, groups, walkers),
  // three frames each, at twice the default camera size so the console shows detail.
  const args = ['sim', 'generate', '--out', dir, '--scenario', 'paper4', '--episodes', '4',
    '--frames-per-episode', '3', '--seed', '7', '--image-size', '320x240', '--threads', '2'];
  const r = spawnSync(cli, args, { encoding: 'utf8' });
  if (r.error || r.status !== 0) throw new Error(`${cli} ${args.join(' ')} failed (${r.error || r.status}): ${r.stderr}`);
  const frames = readFileSync(join(dir, 'manifest.jsonl'), 'utf8').split('\n').filter((l) => l.trim()).map((l) => JSON.parse(l));
  assert.ok(frames.length >= 8, `the simulator wrote ${frames.length} frames`);
  for (const f of frames) {
    f.png = readFileSync(join(dir, f.image));
    f.sha256 = createHash('sha256').update(f.png).digest('hex');
    f.lidarPath = join(dir, f.lidar);
  }
  return frames;
}

// The console's pill says ready, with the version the daemon serves (it polls every 5 s).
async function waitReady(page, daemon) {
  const { model_version: version } = await daemon.apiOk('GET', '/readyz', { role: null });
  await page.waitForFunction((v) => document.getElementById('ready').textContent === `ready · model ${v}`, version, { timeout: 20000 });
}

async function settle(page) {
  // Toasts and focus rings are not part of the picture; fonts and images are.
  await page.evaluate(() => {
    document.querySelectorAll('.msg').forEach((m) => m.remove());
    if (document.activeElement) document.activeElement.blur();
  });
  await page.evaluate(() => document.fonts.ready);
  await page.waitForFunction(() => [...document.images].every((i) => i.complete));
  await page.waitForTimeout(150);
}

async function boxOf(page, selector) {
  const b = await page.locator(selector).first().boundingBox();
  assert.ok(b, `${selector} is not on the page`);
  return { x: b.x, y: b.y, w: b.width, h: b.height };
}

async function main() {
  const opt = parseArgs(process.argv.slice(2));
  mkdirSync(opt.out, { recursive: true });
  const work = mkdtempSync(join(tmpdir(), 'olivia-screenshots-'));
  const frames = simulate(join(work, 'sim'));
  say(`simulated ${frames.length} frames (${[...new Set(frames.map((f) => f.scenario))].join(', ')})`);

  const daemon = await new Daemon('screenshots').start({ extraArgs: ['--llu-steps', String(opt.steps)] });
  let browser;
  const kept = [];
  try {
    say(`oliviad on ${daemon.base} (log ${daemon.logPath})`);
    // The model loads in the background: wait for /readyz (the console's pill follows it).
    for (const deadline = Date.now() + 60000; ;) {
      const ready = await daemon.api('GET', '/readyz', { role: null });
      if (ready.status === 200) { say(`ready: ${ready.text.trim()}`); break; }
      if (Date.now() > deadline) throw new Error(`the daemon is not ready after 60 s: ${ready.text}`);
      await new Promise((r) => setTimeout(r, 200));
    }

    // The LLU buffer: every frame, each with the simulator teacher's captions (pending);
    // two thirds accepted, as an operator would in the editor, the rest left for review.
    const records = await daemon.uploadImages(frames.map((f) => f.png));
    const idOf = new Map(records.map((r) => [r.sha256, r.id]));
    frames.forEach((f) => { f.imageId = idOf.get(f.sha256); assert.ok(f.imageId, `no image id for ${f.image}`); });
    for (const [i, f] of frames.entries()) {
      const cap = await daemon.apiOk('POST', `/v1/images/${f.imageId}/captions`,
        { json: { long: f.caption_long, short: f.caption_short, source: 'teacher:sim' } });
      f.captionId = (cap.caption || cap).id;
      if (i % 3 !== 2) await daemon.apiOk('PATCH', `/v1/captions/${f.captionId}`, { json: { status: 'accepted' } });
    }
    const pending = frames.filter((_, i) => i % 3 === 2);
    say(`uploaded ${frames.length} frames with captions, ${frames.length - pending.length} accepted`);

    browser = await launchBrowser('screenshots');
    const shoot = async (page, name, regions) => {
      await settle(page);
      const path = join(opt.out, `${name}.png`);
      await page.screenshot({ path });
      say(`${name}.png: ${checkPicture(path, regions)}`);
      kept.push(path);
    };
    const withPage = async (fn) => {
      const page = await openPage(browser, daemon);
      await page.setViewportSize(VIEWPORT);
      try { await fn(page); page.olivia.check(); } finally { await page.close(); }
    };

    // 1. The buffer and the caption editor on a frame whose teacher caption awaits review.
    const review = pending.find((f) => /\b(people|person|someone)\b/i.test(f.caption_long) && !/nobody/i.test(f.caption_long)) || pending[0];
    await withPage(async (page) => {
      await gotoView(page, daemon, `#/buffer/${review.imageId}`);
      await page.click('.filters [data-status="all"]');
      await page.waitForFunction((n) => document.querySelectorAll('.card img[src^="blob:"]').length >= n, frames.length);
      await page.waitForSelector(`.editor[data-image-id="${review.imageId}"] #caption-long`);
      assert.equal(await page.inputValue('#caption-long'), review.caption_long, 'the editor shows the teacher caption');
      assert.match(await page.textContent('#caption-source'), /Suggested by teacher:sim/);
      await waitReady(page, daemon);
      await shoot(page, 'console-editor', { 'thumbnail grid': { box: await boxOf(page, '.grid'), minColours: 300 } });
    });

    // 2. An llu_update job started from the console, followed live to its end.
    let jobId;
    await withPage(async (page) => {
      await gotoView(page, daemon, '#/jobs');
      await page.click('#trigger-update');
      await page.waitForURL(/#\/jobs\/\d+$/);
      jobId = page.url().split('/').pop();
      await page.waitForSelector('.job-detail[data-state="succeeded"], .job-detail[data-state="failed"], .job-detail[data-state="cancelled"]', { timeout: 300000 });
      const job = await daemon.apiOk('GET', `/v1/jobs/${jobId}`);
      assert.equal(job.state, 'succeeded', `the llu_update job ended ${job.state}: ${job.error || ''}`);
      await page.waitForSelector(`.jobs-table tr[data-job-id="${jobId}"] .badge-succeeded`, { timeout: 10000 });
      const points = await page.$eval('.job-detail svg.chart', (svg) => Number((svg.getAttribute('aria-label').match(/(\d+) points/) || [])[1] || 0));
      assert.ok(points >= 2, `the loss chart has ${points} points`);
      await waitReady(page, daemon);
      say(`job ${jobId}: ${job.state} after ${job.metrics.steps} steps, batch top-1 ${job.metrics.batch.top1_before} -> ${job.metrics.batch.top1_after}, ${points} loss points drawn`);
      await shoot(page, 'console-jobs', { 'loss chart': { box: await boxOf(page, '.job-detail svg.chart'), minColours: 8, maxDominant: 0.97 } });
    });

    // 3. The model versions: the committed default and the version the job activated.
    await withPage(async (page) => {
      await gotoView(page, daemon, '#/models');
      await page.waitForFunction(() => document.querySelectorAll('.models-table tbody tr').length >= 2);
      await page.waitForSelector('.models-table tr.selected');
      await waitReady(page, daemon);
      await shoot(page, 'console-models');
    });

    // 4. A plan of a real frame: its camera image, its LiDAR sweep (PCD) and its goal.
    // People in view (by the teacher's caption), a goal ahead: a crowd or group frame if any.
    const withPeople = (f) => /\b(people|person|someone|cluster)\b/i.test(f.caption_long) && !/nobody|empty of people/i.test(f.caption_long);
    const ahead = (f) => f.goal[0] > 3 && Math.abs(f.goal[1]) < f.goal[0];
    const planned = frames.find((f) => /groups/.test(f.scenario) && withPeople(f) && ahead(f))
      || frames.find((f) => withPeople(f) && ahead(f)) || frames[0];
    await withPage(async (page) => {
      await gotoView(page, daemon, '#/plan');
      await page.setInputFiles('#plan-image', join(work, 'sim', planned.image));
      await page.setInputFiles('#plan-lidar', planned.lidarPath);
      // The form's number fields step by 0.1 m and 0.05 rad: the frame's goal to those steps.
      await page.fill('#goal-x', planned.goal[0].toFixed(1));
      await page.fill('#goal-y', planned.goal[1].toFixed(1));
      await page.fill('#goal-phi', (Math.round(planned.goal[2] / 0.05) * 0.05).toFixed(2));
      await page.fill('#plan-robot', 'jackal-3');
      const invalid = await page.$$eval('#plan-form input', (els) => els.filter((e) => !e.checkValidity()).map((e) => `${e.id}=${e.value}`));
      assert.deepEqual(invalid, [], 'the plan form would not submit');
      await page.click('#plan-submit');
      await page.waitForSelector('#plan-canvas, .plan-form .inline-error', { timeout: 60000 });
      const refused = await page.$('.plan-form .inline-error');
      assert.equal(refused, null, `the daemon refused the plan: ${refused && await refused.textContent()}`);
      const label = await page.getAttribute('#plan-canvas', 'aria-label');
      assert.match(label, /5 trajectories/);
      const lidarPoints = Number((label.match(/(\d+) LiDAR points/) || [])[1] || 0);
      assert.ok(lidarPoints > 100, `the top-down view draws ${lidarPoints} LiDAR points`);
      await page.waitForFunction(() => { const i = document.querySelector('img.camera'); return i && i.complete && i.naturalWidth > 0; });
      assert.equal(await page.$('.camera.missing'), null, 'the camera frame is shown');
      await waitReady(page, daemon);
      say(`plan of ${planned.id} (${planned.image}): ${label}`);
      await shoot(page, 'console-plan', {
        'camera frame': { box: await boxOf(page, 'img.camera'), minColours: 40 },
        'top-down view': { box: await boxOf(page, '#plan-canvas'), minColours: 12, maxDominant: 0.97 },
      });
    });
  } finally {
    if (browser) await browser.close();
    await daemon.stop();
    if (!opt.keep) rmSync(work, { recursive: true, force: true });
  }
  assert.deepEqual(kept.map((p) => p.split('/').pop()).sort(), NAMES.map((n) => `${n}.png`).sort());
  say(`done: ${kept.length} pictures in ${opt.out}`);
}

if (import.meta.url === pathToFileURL(process.argv[1] || '').href) {
  main().catch((e) => {
    console.error(`[screenshots] FAILED: ${e.stack || e}`);
    process.exit(1);
  });
}
