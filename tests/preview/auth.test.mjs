// With S2H_API_KEYS set the page asks for a key: without one the rig list is refused (401, shown in the
// status line); with the key typed into the page, uploads and retargets carry it as a bearer token.

import assert from 'node:assert/strict';
import path from 'node:path';
import { after, before, test } from 'node:test';
import { FIXTURES, launchBrowser, startService } from './support.mjs';

const KEY = 'preview-e2e-key-0123456789';
const TIMEOUT = 240_000;
let service;
let browser;

before(async () => {
  service = await startService({ S2H_API_KEYS: `web:${KEY}` });
  browser = await launchBrowser();
});

after(async () => {
  await browser?.close();
  await service?.stop();
});

test('the page sends the API key it is given', { timeout: TIMEOUT }, async () => {
  const page = await browser.context.newPage();
  page.setDefaultTimeout(TIMEOUT);
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  const unauthorised = [];
  page.on('response', (r) => r.status() === 401 && unauthorised.push(r.url()));
  await page.goto(`${service.url}/preview`);
  await page.waitForFunction(() => window.__s2h?.state === 'error');
  assert.match(await page.textContent('#status'), /Unauthorized/);
  assert.ok(unauthorised.some((u) => u.endsWith('/v1/rigs')));

  await page.fill('#api-key', KEY);
  await page.dispatchEvent('#api-key', 'change');
  await page.waitForFunction(() => window.__s2h.state === 'idle');
  assert.match(await page.textContent('#source-rig'), /no rigs yet/);
  await page.setInputFiles('#source-file', path.join(FIXTURES, 'rigs/godot-xr-hand/hand_l.gltf'));
  await page.waitForFunction(() => /registered hand_l/.test(document.querySelector('#status').textContent));
  await page.setInputFiles('#target-file', path.join(FIXTURES, 'rigs/godot-xr-hand/hand_r.gltf'));
  await page.waitForFunction(() => /registered hand_r/.test(document.querySelector('#status').textContent));
  await page.check('input[name="mode"][value="copy"]');
  await page.click('#run');
  await page.waitForFunction(() => ['ready', 'error'].includes(window.__s2h.state) && window.__s2h.runs + !!window.__s2h.error > 0);
  const hook = await page.evaluate(() => ({ state: window.__s2h.state, error: window.__s2h.error, result: window.__s2h.result }));
  assert.equal(hook.state, 'ready', hook.error);
  assert.deepEqual(hook.result.pairs, [['left', 'right']]); // a one-hand rig onto the other's single hand
  assert.ok(hook.result.warnings.some((w) => /mirrored/.test(w)));
  assert.deepEqual(errors, []);
  await page.close();
});
