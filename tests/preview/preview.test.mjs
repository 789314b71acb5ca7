// End-to-end: the preview page served by a real uvicorn, in Debian's headless Chromium.
// Uploads two fixture rigs through the page, retargets the godot "OK" pose in every mode, checks that both
// models render (pixel variance in the hand region with the joint markers hidden), that the scores arrive,
// and that the page logs no console errors, throws nothing, and loads nothing from outside the service.
// UPDATE_SCREENSHOT=1 (make preview-screenshot) writes docs/preview.png.

import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, test } from 'node:test';
import { FIXTURES, REPO, launchBrowser, pixelStats, startService } from './support.mjs';

const SOURCE = path.join(FIXTURES, 'rigs/godot-xr-hand/hand_l.gltf');
const TARGET = path.join(FIXTURES, 'rigs/quaternius-superhero-male/Superhero_Male_FullBody.glb');
const TIMEOUT = 240_000;

let service;
let browser;
let page;
const problems = [];

before(async () => {
  service = await startService();
  browser = await launchBrowser();
  page = await browser.context.newPage();
  page.setDefaultTimeout(TIMEOUT);
  const origin = new URL(service.url).origin;
  page.on('console', (m) => {
    if (m.type() === 'error') problems.push(`console error: ${m.text()}`);
  });
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('request', (r) => {
    const u = new URL(r.url());
    if (!['data:', 'blob:'].includes(u.protocol) && u.origin !== origin) problems.push(`external request: ${r.url()}`);
  });
  page.on('response', (r) => {
    if (r.status() >= 400) problems.push(`HTTP ${r.status()} for ${r.request().method()} ${r.url()}`);
  });
});

after(async () => {
  await browser?.close();
  await service?.stop();
});

async function waitState(state) {
  await page.waitForFunction((s) => window.__s2h?.state === s || window.__s2h?.state === 'error', state);
  const hook = await page.evaluate(() => ({ state: window.__s2h.state, error: window.__s2h.error }));
  const logTail = () => service.log.join('').split('\n').slice(-30).join('\n');
  assert.equal(hook.state, state, `page state: ${hook.error}\n--- service log (tail) ---\n${logTail()}`);
}

async function runMode(mode, runsBefore) {
  if (mode === 'asrn' && runsBefore === 0) {
    await page.click('#run');
  } else {
    await page.check(`input[name="mode"][value="${mode}"]`);
  }
  await page.waitForFunction((n) => window.__s2h.runs > n || window.__s2h.state === 'error', runsBefore);
  await waitState('ready');
  return page.evaluate(() => window.__s2h.result);
}

async function setFast(on) {
  const runs = await page.evaluate(() => window.__s2h.runs);
  await (on ? page.check('#fast') : page.uncheck('#fast'));
  await page.waitForFunction((n) => window.__s2h.runs > n || window.__s2h.state === 'error', runs);
  await waitState('ready');
  return page.evaluate(() => window.__s2h.result);
}

async function assertRendered(label) {
  await page.evaluate(() => window.__s2h.showMarkers(false));
  for (const id of ['#view-source', '#view-result']) {
    const stats = await pixelStats(page, await page.locator(id).screenshot());
    assert.ok(stats.std > 8, `${label} ${id}: the hand region is blank (luminance std ${stats.std.toFixed(2)})`);
    assert.ok(
      stats.foreground > 0.03,
      `${label} ${id}: almost nothing but background in the hand region (${(stats.foreground * 100).toFixed(1)} %)`,
    );
  }
  await page.evaluate(() => window.__s2h.showMarkers(true));
}

async function pause() {
  if ((await page.textContent('#play')) === 'Pause') await page.click('#play');
}

test('the preview retargets a fixture pose in every mode and renders both rigs', { timeout: TIMEOUT * 3 }, async () => {
  const res = await page.goto(`${service.url}/preview`);
  assert.equal(res.status(), 200);
  assert.match(res.headers()['content-security-policy'] ?? '', /script-src 'self'/);
  await waitState('idle');

  await page.setInputFiles('#source-file', SOURCE);
  await page.waitForFunction(() => /registered hand_l/.test(document.querySelector('#status').textContent));
  await waitState('idle');
  await page.setInputFiles('#target-file', TARGET);
  await page.waitForFunction(() => /registered Superhero/.test(document.querySelector('#status').textContent));
  await waitState('idle');

  assert.match(await page.inputValue('#source-rig'), /^[0-9a-f]{64}$/);
  assert.match(await page.inputValue('#target-rig'), /^[0-9a-f]{64}$/);
  await page.selectOption('#motion', 'pose:left:OK');

  const results = {};
  for (const mode of ['asrn', 'tbs_copy', 'copy', 'direction_copy']) {
    const runs = await page.evaluate(() => window.__s2h.runs);
    const result = await runMode(mode, runs);
    assert.equal(result.mode, mode);
    assert.ok(result.frames > 1, 'the pose plays as a short clip');
    assert.deepEqual(result.pairs, [['left', 'left']]);
    const scores = result.scores.left;
    for (const key of ['s_palm', 's_finger', 's_finger_offdiag', 'contact_precision', 'contact_recall']) {
      assert.ok(Number.isFinite(scores[key]), `${mode}: score ${key}`);
    }
    const joints = result.jointErrors[0];
    assert.equal(joints.length, 21);
    assert.ok(joints.every((e) => e === null || (Number.isFinite(e) && e >= 0)), `${mode}: joint errors`);
    assert.ok(joints.filter((e) => e !== null).length >= 16, `${mode}: most joints are compared`);
    const rows = await page.locator('#scores tbody tr').count();
    assert.equal(rows, 1);
    await pause();
    await assertRendered(mode);
    results[mode] = result;
  }
  // the mode switch changes the result (copy keeps hand-local rotations, tbs_copy re-expresses them)
  assert.notDeepEqual(results.copy.jointErrors, results.tbs_copy.jointErrors);

  // the fast checkbox: asrn again, then without the choice of start and the semantic pass (another result)
  const asrn = await runMode('asrn', await page.evaluate(() => window.__s2h.runs));
  assert.equal(asrn.fast, false);
  const quick = await setFast(true);
  assert.equal(quick.fast, true);
  assert.match(await page.textContent('#cap-result'), /\(fast\)/);
  assert.notEqual(
    asrn.scores.left.s_finger_offdiag,
    quick.scores.left.s_finger_offdiag,
    'the fast setting reaches the service',
  );
  assert.equal((await setFast(false)).fast, false);

  // playback: both views follow one clock
  await page.click('#play');
  await page.waitForTimeout(400);
  const label = await page.textContent('#frame-label');
  assert.match(label, /^frame \d+ \/ \d+/);

  if (process.env.UPDATE_SCREENSHOT) {
    await page.check('input[name="mode"][value="asrn"]');
    await waitState('ready');
    await pause();
    const held = Math.round(results.asrn.frames / 2) - 1;
    await page.$eval('#scrub', (el, v) => {
      el.value = String(v);
      el.dispatchEvent(new Event('input'));
    }, held);
    await page.waitForTimeout(300);
    await page.screenshot({ path: path.join(REPO, 'docs/preview.png') });
  }

  assert.deepEqual(problems, [], problems.join('\n'));
});

test('the live panel streams the source hand as landmarks, and a dropped landmark clip', { timeout: TIMEOUT }, async () => {
  // the first test left the godot "OK" pose retargeted onto the superhero: its source hand plays live
  const liveRun = async (fromFile) => {
    await page.click('#live');
    await page.waitForFunction(
      (f) => (window.__s2h.live?.done && window.__s2h.live.clip.fromFile === f) || window.__s2h.state === 'error',
      fromFile,
    );
    await waitState('ready');
    return page.evaluate(() => {
      const { latencies, clip, ...counts } = window.__s2h.live;
      return { ...counts, clip: { layout: clip.layout, side: clip.side, fps: clip.fps, positions: clip.positions } };
    });
  };
  const live = await liveRun(false);
  assert.ok(live.frames > 10, `a clip of the pose (${live.frames} frames)`);
  assert.equal(live.sent, live.frames);
  assert.equal(live.answered + live.dropped + live.errors, live.frames, 'one answer per frame');
  assert.equal(live.errors, 0);
  assert.ok(live.answered >= 0.9 * live.frames, `answered ${live.answered} of ${live.frames}`);
  assert.ok(live.moved, 'the avatar\'s fingers move with the stream');
  assert.equal(live.clip.layout, 'mediapipe-21');
  assert.equal(live.clip.positions[0].length, 21);
  assert.match(await page.textContent('#status'), /through \/v1\/stream — \d+ answered/);
  await assertRendered('live');

  // the same landmarks as a file: the source view shows them as a skeleton
  const clip = { source_landmarks: live.clip };
  await page.setInputFiles('#landmark-file', { name: 'clip.json', mimeType: 'application/json', buffer: Buffer.from(JSON.stringify(clip)) });
  await page.waitForFunction(() => /landmark clip: \d+ frames/.test(document.querySelector('#status').textContent));
  const fromFile = await liveRun(true);
  assert.equal(fromFile.answered + fromFile.dropped + fromFile.errors, live.frames);
  assert.equal(fromFile.errors, 0);
  assert.ok(fromFile.moved);
  assert.deepEqual(problems, [], problems.join('\n'));
});

test('a rejected upload shows the problem detail and leaves the page usable', { timeout: TIMEOUT }, async () => {
  const junk = path.join(REPO, 'web/preview/public/License.md');
  const before = problems.length;
  await page.setInputFiles('#target-file', junk);
  await waitState('error');
  const status = await page.textContent('#status');
  assert.match(status, /\S+: \S+/, `the status shows the problem: ${status}`);
  assert.doesNotMatch(status, /Traceback|\.py\b/);
  // the only complaints are the failed upload itself (Chromium logs the 4xx response as a console error)
  const fresh = problems.slice(before);
  assert.ok(fresh.length >= 1 && fresh.every((p) => /4\d\d/.test(p) && /v1\/rigs/.test(p) || /Failed to load resource/.test(p)), fresh.join('\n'));
  problems.splice(before);
  await page.click('#run');
  await waitState('ready');
});

test('an animation stored in the source file plays as the motion', { timeout: TIMEOUT }, async () => {
  // make an animated source: the service's own GLB of the godot hand posed through two fixture poses
  const rigs = (await (await fetch(`${service.url}/v1/rigs`)).json()).data;
  const hand = rigs.find((r) => r.name === 'hand_l');
  const poses = JSON.parse(fs.readFileSync(path.join(FIXTURES, 'motions/godot-xr-hand-poses/poses.json'))).poses.left;
  const nodes = Object.keys(poses.OK);
  const rotations = Object.fromEntries(nodes.map((n) => [n, [poses['Default pose'][n] ?? [0, 0, 0, 1], poses.OK[n], poses.Peace[n] ?? [0, 0, 0, 1]]]));
  const res = await fetch(`${service.url}/v1/retarget`, {
    method: 'POST',
    headers: { 'Content-Type': 'application/json', Accept: 'model/gltf-binary' },
    body: JSON.stringify({ source_rig: hand.id, target_rig: hand.id, mode: 'copy', motion: { fps: 4, rotations } }),
  });
  assert.equal(res.status, 200);
  const buffer = Buffer.from(await res.arrayBuffer());

  await page.setInputFiles('#source-file', { name: 'animated.glb', mimeType: 'model/gltf-binary', buffer });
  await page.waitForFunction(() => /registered animated/.test(document.querySelector('#status').textContent));
  const options = await page.$$eval('#motion option', (os) => os.map((o) => o.value));
  const animation = options.find((v) => v.startsWith('anim:'));
  assert.ok(animation, `an animation option among ${options}`);
  await page.selectOption('#motion', animation);
  const mode = await page.$eval('input[name="mode"]:checked', (r) => r.value);
  const runs = await page.evaluate(() => window.__s2h.runs);
  await page.click('#run');
  await page.waitForFunction((n) => window.__s2h.runs > n || window.__s2h.state === 'error', runs);
  await waitState('ready');
  const result = await page.evaluate(() => window.__s2h.result);
  assert.equal(result.mode, mode);
  assert.ok(result.frames >= 3, `the stored clip's frames (${result.frames})`);
  await pause();
  await assertRendered('animation');
  assert.deepEqual(problems, [], problems.join('\n'));
});

test('a target animation keeps its timeline and gets the fingers fixed', { timeout: TIMEOUT }, async () => {
  // the animated hand of the test above as the target: its stored animation (3 keys at 4 fps) is the timeline
  const rigs = (await (await fetch(`${service.url}/v1/rigs`)).json()).data;
  const hand = rigs.find((r) => r.name === 'hand_l');
  const animated = rigs.find((r) => r.name === 'animated');
  assert.ok(animated?.animations.length === 1, 'the animated hand lists its stored animation');
  const stored = animated.animations[0];
  await page.selectOption('#source-rig', hand.id);
  await page.selectOption('#target-rig', animated.id);
  const options = await page.$$eval('#target-animation option', (os) => os.map((o) => o.value));
  assert.deepEqual(options, ['', stored.name]);
  await page.selectOption('#motion', 'pose:left:OK');
  await page.selectOption('#target-animation', stored.name);
  await page.check('input[name="mode"][value="tbs_copy"]');
  const runs = await page.evaluate(() => window.__s2h.runs);
  await page.click('#run');
  await page.waitForFunction((n) => window.__s2h.runs > n || window.__s2h.state === 'error', runs);
  await waitState('ready');
  const result = await page.evaluate(() => window.__s2h.result);
  assert.equal(result.targetAnimation, stored.name);
  assert.equal(result.frames, stored.frames, 'one frame per key of the stored animation');
  assert.deepEqual(result.times, [0, 0.25, 0.5]);
  assert.match(await page.textContent('#status'), /3 keys over 0\.50 s/);
  assert.match(await page.textContent('#cap-result'), new RegExp(`fingers of "${stored.name}"`));
  // the same hand, compared key by key at the same times: the result's fingers follow the source's (tbs_copy
  // on the godot hand: every finger within 0.06 hand sizes)
  const joints = result.jointErrors[0];
  assert.ok(joints.every((e) => e === null || (Number.isFinite(e) && e >= 0)), 'joint errors');
  for (const [finger, e] of Object.entries(result.fingerErrors[0])) assert.ok(e < 0.1, `${finger}: ${e}`);
  await pause();
  await assertRendered('target animation');
  // back to a new animation: the motion's own frames again
  await page.selectOption('#target-animation', '');
  const again = await page.evaluate(() => window.__s2h.runs);
  await page.click('#run');
  await page.waitForFunction((n) => window.__s2h.runs > n || window.__s2h.state === 'error', again);
  await waitState('ready');
  const plain = await page.evaluate(() => window.__s2h.result);
  assert.equal(plain.times, null);
  assert.equal(plain.targetAnimation, null);
  assert.deepEqual(problems, [], problems.join('\n'));
});
