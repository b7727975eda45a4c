// The operator's work through the console, against a real daemon, in order on one
// daemon: roles, caption images, import and export, trigger an update and watch the
// job finish, activate a model version, plan a frame. Each step needs the daemon's
// routes (API.md); a step whose routes are missing fails saying which.
import assert from 'node:assert/strict';
import { after, before, test } from 'node:test';
import { Daemon, gotoView, launchBrowser, makeLidar, makePng, openPage, screenshot } from './harness.mjs';

let daemon;
let browser;

before(async () => {
  daemon = await new Daemon('flows').start();
  browser = await launchBrowser('flows');
});
after(async () => {
  if (browser) await browser.close();
  if (daemon) await daemon.stop();
});

async function withPage(opts, fn) {
  const page = await openPage(browser, daemon, opts);
  try {
    await fn(page);
    page.olivia.check();
  } finally {
    await page.close();
  }
}

async function captionsOf(imageId) {
  const j = await daemon.apiOk('GET', `/v1/captions?image_id=${imageId}&limit=50`);
  return (j.captions || []).filter((c) => Number(c.image_id) === Number(imageId));
}

test('a robot token sees operator actions disabled, and a 403 is explained', async () => {
  daemon.requireRoutes('GET /v1/jobs', 'POST /v1/jobs', 'GET /v1/models');
  await withPage({ role: 'robot' }, async (page) => {
    await page.olivia.allowing(/status of 403/, async () => {
      await gotoView(page, daemon, '#/jobs');
      await page.waitForSelector('#trigger-update');
      // The role and the token's name come from GET /v1/whoami, not from a 403's wording.
      assert.match(await page.textContent('#token-button'), /robot \(jackal-3\)/);
      assert.equal(await page.isDisabled('#trigger-update'), true);
      assert.match(await page.getAttribute('#trigger-update', 'title'), /needs the operator role/);
      assert.match(await page.textContent('main'), /needs the operator role/);
      // Force the call anyway: the daemon's 403 reaches the operator as a message.
      await page.evaluate(() => { const b = document.getElementById('trigger-update'); b.disabled = false; b.click(); });
      await page.waitForSelector('.msg-error');
      const msg = await page.textContent('.msg-error');
      assert.match(msg, /403 forbidden/);
      assert.match(msg, /operator/);
      await screenshot(page, 'flow-robot-403');
    });
  });
  await withPage({ token: 'not-a-real-token' }, async (page) => {
    await page.olivia.allowing(/status of 401/, async () => {
      await gotoView(page, daemon, '#/models');
      await page.waitForFunction(() => /rejected/.test(document.querySelector('#token-button').textContent));
    });
  });
});

test('caption images in the editor: write, accept the teacher, edit, reject, with the keyboard', async () => {
  daemon.requireRoutes('POST /v1/images', 'GET /v1/images', 'GET /v1/images/{id}', 'GET /v1/images/{id}/content',
    'POST /v1/images/{id}/captions', 'GET /v1/captions', 'PATCH /v1/captions/{id}');
  const imgs = await daemon.uploadImages([makePng(11), makePng(12), makePng(13), makePng(14)]);
  assert.equal(imgs.length, 4);
  const [a, b, c, d] = imgs.map((x) => x.id);
  await daemon.apiOk('POST', `/v1/images/${b}/captions`, { json: { long: 'A corridor with a person walking towards the robot on the left.', short: 'keep right', source: 'teacher:gpt-4o' } });
  await daemon.apiOk('POST', `/v1/images/${c}/captions`, { json: { long: 'An empty hallway.', short: 'go straight', source: 'teacher:gpt-4o' } });
  await daemon.apiOk('POST', `/v1/images/${d}/captions`, { json: { long: 'A person stands in a doorway.', short: 'wait', source: 'teacher:gpt-4o' } });

  await withPage({}, async (page) => {
    await gotoView(page, daemon, `#/buffer/${a}`);
    await page.click('.filters [data-status="all"]');
    await page.waitForSelector(`.card[data-id="${a}"] img[src^="blob:"]`);
    const natural = await page.$eval(`.card[data-id="${a}"] img`, (el) => el.naturalWidth);
    assert.equal(natural, 160, 'the thumbnail is the uploaded image');
    await page.click(`.card[data-id="${a}"] button`);
    await page.waitForSelector(`.editor[data-image-id="${a}"] #caption-long`);
    assert.match(await page.textContent('#caption-source'), /No caption yet/);
    await screenshot(page, 'flow-editor-empty');

    // a: write a caption, Ctrl+Enter accepts it (an operator caption, accepted).
    await page.fill('#caption-long', 'Two people talk in the middle of a wide corridor.');
    await page.fill('#caption-short', 'pass on the right');
    await page.press('#caption-short', 'Control+Enter');
    await page.waitForSelector(`.editor[data-image-id="${b}"]`);  // moved on to the next image
    let caps = await captionsOf(a);
    assert.equal(caps.length, 1);
    assert.equal(caps[0].status, 'accepted');
    assert.equal(caps[0].source, 'operator:alice');
    assert.equal(caps[0].long, 'Two people talk in the middle of a wide corridor.');

    // b: the teacher's suggestion is prefilled with its source; 'a' accepts it unchanged.
    assert.equal(await page.inputValue('#caption-long'), 'A corridor with a person walking towards the robot on the left.');
    assert.match(await page.textContent('#caption-source'), /Suggested by teacher:gpt-4o/);
    await screenshot(page, 'flow-editor-teacher');
    await page.keyboard.press('a');
    await page.waitForSelector(`.editor[data-image-id="${c}"]`);
    caps = await captionsOf(b);
    assert.equal(caps[0].status, 'accepted');
    assert.equal(caps[0].source, 'teacher:gpt-4o');

    // c: 'e' edits, Ctrl+Enter saves the edit as a new revision, accepted.
    await page.keyboard.press('e');
    assert.equal(await page.evaluate(() => document.activeElement.id), 'caption-long');
    await page.fill('#caption-long', 'An empty hallway with a door open on the right.');
    await page.press('#caption-long', 'Control+Enter');
    await page.waitForSelector(`.editor[data-image-id="${d}"]`);
    caps = await captionsOf(c);
    assert.equal(caps[0].status, 'accepted');
    assert.equal(caps[0].long, 'An empty hallway with a door open on the right.');
    assert.ok(caps[0].revision >= 2, `an edit keeps the revision (revision ${caps[0].revision})`);

    // d: 'r' rejects; 'k' goes back. The reject's own step to the next image comes after
    // it re-reads the image (held back here by 1.5 s, as a slow daemon would): the
    // operator's 'k' in between wins, the late step does not undo it.
    let releaseRefresh;
    const refreshHeld = new Promise((resolve) => { releaseRefresh = resolve; });
    const refreshed = page.waitForResponse((r) => r.url().endsWith(`/v1/images/${d}`) && r.request().method() === 'GET');
    await page.route(`**/v1/images/${d}`, async (route) => {
      if (route.request().method() === 'GET') await Promise.race([refreshHeld, new Promise((r) => setTimeout(r, 1500))]);
      await route.continue();
    });
    await page.keyboard.press('r');
    await page.waitForSelector('.msg-ok >> text=rejected');
    caps = await captionsOf(d);
    assert.equal(caps[0].status, 'rejected');
    await page.keyboard.press('k');
    await page.waitForSelector(`.editor[data-image-id="${c}"]`);
    releaseRefresh();
    await refreshed;  // the reject's re-read of d has its answer
    await page.unroute(`**/v1/images/${d}`);
    await page.waitForTimeout(300);
    assert.equal(new URL(page.url()).hash, `#/buffer/${c}`, 'a late step after the reject did not undo the k');
    assert.equal(await page.getAttribute('.editor', 'data-image-id'), String(c));

    // The grid's badges follow: a is captioned.
    await page.waitForSelector(`.card[data-id="${a}"] .badge-captioned`);
    await page.evaluate(() => document.querySelectorAll('.msg-ok').forEach((m) => m.remove()));
    await screenshot(page, 'console-editor');
  });
});

test('JSONL import (idempotent, per-line results) and export with provenance', async () => {
  daemon.requireRoutes('POST /v1/captions:import', 'GET /v1/captions:export', 'POST /v1/images');
  const [img] = await daemon.uploadImages([makePng(21)]);
  const sha = img.sha256;
  const lines = [
    JSON.stringify({ image_sha256: sha, long: 'A person walks a dog along the wall.', short: 'slow down', source: 'teacher:gpt-4o' }),
    JSON.stringify({ image_id: img.id, long: 'The dog crosses in front.', short: 'stop', source: 'operator:alice' }),
    JSON.stringify({ image_sha256: '0'.repeat(64), long: 'no such image', short: 'x', source: 'operator:alice' }),
  ].join('\n');
  await withPage({}, async (page) => {
    await page.olivia.allowing(/status of 4\d\d/, async () => {
      await gotoView(page, daemon, '#/captions');
      await page.fill('#import-text', lines);
      await page.click('#import-button');
      await page.waitForSelector('.import-results table');
      const rows = await page.$$eval('.import-results tbody tr', (trs) => trs.map((tr) => tr.className));
      assert.equal(rows.length, 3);
      assert.deepEqual(rows.map((c) => c.includes('row-error')), [false, false, true]);
      await screenshot(page, 'flow-import');
      assert.match(await page.textContent('.import-results p'), /3 lines: 2 imported or already present, 1 refused/);
      assert.match(await page.textContent('.import-results tr.row-error'), /does not exist/);
      // again: nothing new, and the results say so
      await page.click('#import-button');
      await page.waitForSelector('.import-results td >> text=already imported');
    });
    const caps = await captionsOf(img.id);
    assert.equal(caps.length, 2, 'importing twice adds nothing');
    await page.selectOption('#export-status', 'all');
    await page.click('#export-button');
    await page.waitForSelector('#export-link');
    const text = await page.evaluate(async () => (await fetch(document.getElementById('export-link').href)).text());
    const exported = text.split('\n').filter((l) => l.trim()).map((l) => JSON.parse(l));
    const mine = exported.filter((e) => e.image_sha256 === sha);
    assert.equal(mine.length, 2);
    assert.ok(mine.every((e) => e.source && e.long && e.short), 'export keeps the provenance');
  });
});

test('trigger an update and watch the job finish with its progress and loss curve', async () => {
  daemon.requireRoutes('POST /v1/jobs', 'GET /v1/jobs', 'GET /v1/jobs/{id}', 'GET /v1/jobs/{id}/events');
  await withPage({}, async (page) => {
    await gotoView(page, daemon, '#/jobs');
    await page.click('#trigger-update');
    await page.waitForURL(/#\/jobs\/\d+$/);
    const id = page.url().split('/').pop();
    await page.waitForSelector('.job-detail[data-state]');
    await screenshot(page, 'flow-job-running');
    await page.waitForSelector('.job-detail[data-state="succeeded"], .job-detail[data-state="failed"], .job-detail[data-state="cancelled"]', { timeout: 180000 });
    const job = await daemon.apiOk('GET', `/v1/jobs/${id}`);
    assert.equal(await page.getAttribute('.job-detail', 'data-state'), job.state);
    assert.equal(job.kind, 'llu_update');
    assert.match(await page.textContent('#job-live'), /Finished/);
    assert.ok(await page.$('.job-detail svg.chart'), 'the loss chart is drawn');
    await page.waitForSelector(`.jobs-table tr[data-job-id="${id}"] .badge-${job.state}`);
    await screenshot(page, 'console-job');
    assert.equal(job.state, 'succeeded', `the llu_update job ended ${job.state}: ${job.error || ''}`);
  });
});

test('activate a model version and roll back', async () => {
  daemon.requireRoutes('GET /v1/models', 'POST /v1/models/{version}/activate');
  const before = (await daemon.apiOk('GET', '/v1/models')).models || [];
  assert.ok(before.length >= 2, `activation needs two versions; the store has ${before.length} (the update job makes the second)`);
  const target = before.find((m) => !m.active);
  await withPage({}, async (page) => {
    await gotoView(page, daemon, '#/models');
    await page.waitForSelector('.models-table');
    await screenshot(page, 'console-models');
    await page.click(`.models-table button[data-version="${target.version}"]`);
    await page.waitForSelector(`.models-table tr.selected[data-version="${target.version}"]`);
    const after = (await daemon.apiOk('GET', '/v1/models')).models;
    assert.equal(after.find((m) => m.active).version, target.version);
  });
});

test('plan a frame and see the trajectories, the selected one and the LiDAR; it stays as a recent plan', async () => {
  daemon.requireRoutes('POST /v1/plan');
  await withPage({ role: 'operator' }, async (page) => {
    await gotoView(page, daemon, '#/plan');
    await page.setInputFiles('#plan-image', { name: 'frame.png', mimeType: 'image/png', buffer: makePng(31, 320, 240) });
    await page.setInputFiles('#plan-lidar', { name: 'scan.bin', mimeType: 'application/octet-stream', buffer: makeLidar() });
    await page.olivia.allowing(/status of (4\d\d|503)/, async () => {
      await page.click('#plan-submit');
      await page.waitForSelector('#plan-canvas, .plan-form .inline-error', { timeout: 60000 });
    });
    const refused = await page.$('.plan-form .inline-error');
    if (refused) {
      await screenshot(page, 'flow-plan-refused');
      assert.fail(`the daemon refused the plan, and the console said: ${await refused.textContent()}`);
    }
    const label = await page.getAttribute('#plan-canvas', 'aria-label');
    assert.match(label, /5 trajectories/);
    assert.match(label, /430 LiDAR points/);
    assert.equal(await page.$$eval('.traj-legend li', (li) => li.length), 5);
    assert.equal(await page.$$eval('.traj-legend li.selected', (li) => li.length), 1);
    // something was drawn: the canvas is not one flat colour
    const colours = await page.$eval('#plan-canvas', (cv) => {
      const d = cv.getContext('2d').getImageData(0, 0, cv.width, cv.height).data;
      const set = new Set();
      for (let i = 0; i < d.length; i += 97 * 4) set.add(`${d[i]},${d[i + 1]},${d[i + 2]}`);
      return set.size;
    });
    assert.ok(colours > 5, `the top-down view has ${colours} colours`);
    await screenshot(page, 'console-plan');
    await page.reload();
    await page.waitForSelector('body[data-ready="true"]');
    await page.waitForSelector('#plan-canvas');
    assert.match(await page.textContent('.recent'), /latest/);
  });
});
