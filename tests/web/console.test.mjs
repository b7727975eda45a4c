// The console shell against a real daemon: every view loads with no console error,
// no page error and no request outside the daemon; the static routes answer with the
// right types and refuse traversal; the token panel stores the token.
import assert from 'node:assert/strict';
import { after, before, test } from 'node:test';
import { connect } from 'node:net';
import { Daemon, gotoView, launchBrowser, makePng, openPage, screenshot } from './harness.mjs';

function rawGet(port, target) {
  return new Promise((resolve, reject) => {
    const sock = connect(port, '127.0.0.1', () => sock.write(`GET ${target} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n`));
    let out = '';
    sock.on('data', (d) => { out += d; });
    sock.on('end', () => resolve(out));
    sock.on('error', reject);
  });
}

const VIEWS = [
  ['buffer', 'Buffer'],
  ['captions', 'Captions'],
  ['jobs', 'Jobs'],
  ['models', 'Models'],
  ['plan', 'Plan viewer'],
];

let daemon;
let browser;

before(async () => {
  daemon = await new Daemon('console').start();
  browser = await launchBrowser('console');
});
after(async () => {
  if (browser) await browser.close();
  if (daemon) await daemon.stop();
});

test('the console is served with its types and nothing from outside', async () => {
  const index = await fetch(`${daemon.base}/`);
  assert.equal(index.status, 200);
  assert.equal(index.headers.get('content-type'), 'text/html; charset=utf-8');
  assert.match(index.headers.get('content-security-policy') || '', /default-src 'self'/);
  const html = await index.text();
  assert.doesNotMatch(html, /https?:\/\//, 'index.html must not reference another origin');
  for (const [file, type] of [['app.js', 'text/javascript'], ['style.css', 'text/css'], ['icon.svg', 'image/svg+xml']]) {
    const r = await fetch(`${daemon.base}/web/${file}`);
    assert.equal(r.status, 200, file);
    assert.ok(r.headers.get('content-type').startsWith(type), `${file}: ${r.headers.get('content-type')}`);
  }
  // Raw requests: fetch() would normalise ../ and %2e%2e away before sending.
  for (const bad of ['/web/..%2f..%2fCMakeLists.txt', '/web/%2e%2e', '/web/%2e%2e/%2e%2e/CMakeLists.txt', '/web/.hidden',
    '/web/nope.js', '/web/../../CMakeLists.txt', '/web/..%5c..%5cCMakeLists.txt']) {
    const raw = await rawGet(daemon.port, bad);
    const status = Number(raw.split(' ')[1]);
    assert.ok(status === 400 || status === 404, `${bad} -> ${raw.split('\r\n')[0]}`);
    assert.match(raw, /"error":\{/, `${bad}: error JSON`);
    assert.doesNotMatch(raw, /cmake_minimum_required/, `${bad} leaked a file outside web/`);
  }
});

for (const [view, heading] of VIEWS) {
  test(`the ${view} view loads without errors`, async () => {
    const page = await openPage(browser, daemon);
    try {
      await gotoView(page, daemon, `#/${view}`);
      await page.waitForSelector(`main[data-view="${view}"] h1`);
      assert.equal((await page.textContent('main h1')).trim(), heading);
      assert.equal(await page.getAttribute(`#nav a[data-view="${view}"]`, 'aria-current'), 'page');
      // let the view's first requests settle before judging the console
      await page.waitForLoadState('networkidle');
      await screenshot(page, `console-${view}`);
      page.olivia.check();
    } finally {
      await page.close();
    }
  });
}

test('the token panel keeps the token in local storage', async () => {
  const page = await openPage(browser, daemon, { token: '' });
  try {
    // Without a token, a daemon with tokens answers the console's calls 401 (a message,
    // and Chromium's console line for the failed fetch, which this test allows).
    await page.olivia.allowing(/status of 401/, async () => {
      await gotoView(page, daemon, '#/jobs');
      await page.click('#token-button');
      assert.equal(await page.getAttribute('#token-button', 'aria-expanded'), 'true');
      await page.fill('#token-input', daemon.tokens.operator);
      await page.fill('#operator-input', 'alice');
      const bearer = page.waitForRequest((r) => r.url().includes('/v1/') && r.headers().authorization === `Bearer ${daemon.tokens.operator}`, { timeout: 10000 });
      bearer.catch(() => {});
      await page.click('#token-form button[type="submit"]');
      await page.waitForSelector('.msg >> text=Token saved');
      if (daemon.hasRoute('GET', '/v1/jobs')) await bearer;  // the API calls carry it
      assert.equal(await page.evaluate(() => localStorage.getItem('olivia.token')), daemon.tokens.operator);
      assert.equal(await page.evaluate(() => localStorage.getItem('olivia.operator')), 'alice');
      await screenshot(page, 'console-token');
      await page.click('#token-clear');
      await page.waitForFunction(() => /missing|none/.test(document.querySelector('#token-button').textContent));
      assert.equal(await page.evaluate(() => localStorage.getItem('olivia.token')), null);
      await page.waitForTimeout(300);
    });
    page.olivia.check();
  } finally {
    await page.close();
  }
});

test('the readiness pill says why the daemon is not ready', async () => {
  const page = await openPage(browser, daemon);
  try {
    await gotoView(page, daemon, '#/models');
    await page.waitForFunction(() => !document.querySelector('#ready').textContent.includes('…'));
    const r = await fetch(`${daemon.base}/readyz`);
    const text = await page.textContent('#ready');
    if (r.status === 200) assert.match(text, /ready · model/);
    else {
      assert.equal(text, 'not ready');
      const j = await r.json();
      assert.equal(await page.getAttribute('#ready', 'title'), j.error.message);
    }
    page.olivia.check();
  } finally {
    await page.close();
  }
});

test('a bad LiDAR file is refused with a message naming the field', async () => {
  const page = await openPage(browser, daemon);
  try {
    await gotoView(page, daemon, '#/plan');
    await page.setInputFiles('#plan-image', { name: 'f.png', mimeType: 'image/png', buffer: makePng(1) });
    await page.setInputFiles('#plan-lidar', { name: 'scan.bin', mimeType: 'application/octet-stream', buffer: Buffer.alloc(13) });
    // The submit button is gated on POST /v1/plan; the check runs before any request.
    await page.evaluate(() => document.getElementById('plan-form').requestSubmit());
    await page.waitForSelector('.plan-form .inline-error');
    assert.match(await page.textContent('.plan-form .inline-error'), /lidar: expected float32 xyz triples, got 13 bytes/);
    page.olivia.check();
  } finally {
    await page.close();
  }
});

// A plan response as API.md gives it: five fanned trajectories of 11 poses, one selected.
function samplePlan() {
  const trajectories = [-0.5, -0.25, 0, 0.25, 0.5].map((curv, k) => ({
    poses: Array.from({ length: 11 }, (_, i) => {
      const s = i * 0.4;
      return [s * Math.cos(curv * s / 2), s * Math.sin(curv * s / 2), curv * s];
    }),
    score: [0.12, 0.31, 0.71, 0.22, 0.09][k],
  }));
  return {
    model_version: 'v0007', trajectories, selected: 2, control: { v: 0.42, omega: -0.1 },
    context: { caption_id: 913, caption: 'A person walks towards the robot on the left; keep right.', similarity: 0.83 },
    image_id: 5521, timing_ms: { decode: 0.8, image_encoder: 2.1, retrieve: 0.2, tpn: 1.4, tsm: 0.3, total: 5.0 },
  };
}

test('a saved plan response opens in the plan viewer with its five trajectories', async () => {
  const page = await openPage(browser, daemon);
  try {
    await gotoView(page, daemon, '#/plan');
    await page.setInputFiles('#plan-json', { name: 'plan.json', mimeType: 'application/json', buffer: Buffer.from(JSON.stringify(samplePlan())) });
    await page.waitForSelector('#plan-canvas');
    assert.match(await page.getAttribute('#plan-canvas', 'aria-label'), /5 trajectories, selected 2/);
    assert.equal(await page.$$eval('.traj-legend li', (li) => li.length), 5);
    assert.match(await page.textContent('.traj-legend li.selected'), /τ2 score 0\.710/);
    assert.match(await page.textContent('.plan-facts'), /v 0\.420 m\/s/);
    assert.match(await page.textContent('.plan-facts'), /keep right/);
    // the selected trajectory is drawn in its colour along the robot's heading
    const drawn = await page.$eval('#plan-canvas', (cv) => {
      const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
      let hits = 0;
      for (let i = 0; i < d.length; i += 4) if (Math.abs(d[i] - 0x59) < 12 && Math.abs(d[i + 1] - 0xa1) < 12 && Math.abs(d[i + 2] - 0x4f) < 12) hits++;
      return hits;
    });
    assert.ok(drawn > 200, `the selected trajectory covers ${drawn} pixels`);
    await screenshot(page, 'console-plan-saved');
    page.olivia.check();
  } finally {
    await page.close();
  }
});
