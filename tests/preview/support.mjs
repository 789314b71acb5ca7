// Helpers for the browser tests: a real uvicorn (the service as `make serve` runs it) on a free loopback
// port with a throw-away data dir, and Debian's Chromium driven by playwright-core (web/preview dev deps).

import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

export const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
export const FIXTURES = path.resolve(REPO, 'fixtures');
export const CHROMIUM = '/usr/bin/chromium';
export const CHROMIUM_ARGS = [
  '--headless',
  '--no-sandbox',
  '--disable-gpu',
  '--enable-unsafe-swiftshader', // software WebGL (SwiftShader), asked for explicitly
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--disable-quic',
  '--no-first-run',
];

const require = createRequire(path.join(REPO, 'web/preview/package.json'));
export const { chromium } = require('playwright-core');

export function freePort() {
  return new Promise((resolve, reject) => {
    const srv = net.createServer();
    srv.unref();
    srv.on('error', reject);
    srv.listen(0, '127.0.0.1', () => {
      const { port } = srv.address();
      srv.close(() => resolve(port));
    });
  });
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** The shipped model when it is there, else a tiny model with the same I/O contract (tests/api/api_support). */
function modelFor(tmp) {
  const shipped = path.join(REPO, 'models/asrn.onnx');
  if (fs.existsSync(shipped) && fs.existsSync(path.join(REPO, 'models/manifest.json'))) return shipped;
  const dir = path.join(tmp, 'model');
  const code =
    'import sys; from pathlib import Path; sys.path.insert(0, "tests/api"); ' +
    'from api_support import build_tiny_model; print(build_tiny_model(Path(sys.argv[1])))';
  const out = spawnSync(path.join(REPO, '.venv/bin/python'), ['-c', code, dir], { cwd: REPO, encoding: 'utf8' });
  if (out.status !== 0) throw new Error(`could not build the tiny model: ${out.stderr}`);
  return out.stdout.trim();
}

/** Start `python -m service serve` on a free port; resolves once the worker pool is warm. */
export async function startService(extraEnv = {}) {
  const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 's2h-preview-'));
  const port = await freePort();
  const model = modelFor(tmp);
  const env = { ...process.env, S2H_DATA_DIR: path.join(tmp, 'data'), S2H_WORKERS: '1', S2H_MODEL: model };
  for (const k of Object.keys(env)) if (k === 'S2H_API_KEYS' || k === 'S2H_HOST') delete env[k];
  Object.assign(env, extraEnv);
  const log = [];
  const proc = spawn(path.join(REPO, '.venv/bin/python'), ['-m', 'service', 'serve', '--port', String(port)], {
    cwd: REPO,
    env,
    stdio: ['ignore', 'pipe', 'pipe'],
  });
  proc.stdout.on('data', (d) => log.push(String(d)));
  proc.stderr.on('data', (d) => log.push(String(d)));
  const url = `http://127.0.0.1:${port}`;
  const deadline = Date.now() + 120_000;
  for (;;) {
    if (proc.exitCode !== null) throw new Error(`the service exited (${proc.exitCode}):\n${log.join('')}`);
    try {
      const res = await fetch(`${url}/readyz`);
      const body = await res.json();
      if (body.checks?.pool && body.checks?.store) break;
    } catch {
      /* not up yet */
    }
    if (Date.now() > deadline) throw new Error(`the service did not become ready:\n${log.join('')}`);
    await sleep(300);
  }
  return {
    url,
    model,
    log,
    async stop() {
      if (proc.exitCode === null) {
        proc.kill('SIGTERM');
        await Promise.race([new Promise((r) => proc.once('exit', r)), sleep(15_000)]);
        if (proc.exitCode === null) proc.kill('SIGKILL');
      }
      fs.rmSync(tmp, { recursive: true, force: true });
    },
  };
}

export async function launchBrowser() {
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 's2h-chromium-'));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    args: CHROMIUM_ARGS,
    viewport: { width: 1400, height: 900 },
  });
  return {
    context,
    async close() {
      await context.close();
      fs.rmSync(profile, { recursive: true, force: true });
    },
  };
}

/** Standard deviation of luminance and the share of non-background pixels in the central box of a PNG. */
export async function pixelStats(page, png, box = 0.6) {
  return page.evaluate(
    async ({ b64, box }) => {
      const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
      const bitmap = await createImageBitmap(new Blob([bytes], { type: 'image/png' }));
      const canvas = new OffscreenCanvas(bitmap.width, bitmap.height);
      const ctx = canvas.getContext('2d');
      ctx.drawImage(bitmap, 0, 0);
      const x0 = Math.floor((bitmap.width * (1 - box)) / 2);
      const y0 = Math.floor((bitmap.height * (1 - box)) / 2);
      const w = Math.floor(bitmap.width * box);
      const h = Math.floor(bitmap.height * box);
      const { data } = ctx.getImageData(x0, y0, w, h);
      const bg = [0x2a, 0x2f, 0x3a]; // the views' background (web/preview/src/view.js)
      let sum = 0;
      let sq = 0;
      let off = 0;
      const n = data.length / 4;
      for (let i = 0; i < data.length; i += 4) {
        const y = 0.2126 * data[i] + 0.7152 * data[i + 1] + 0.0722 * data[i + 2];
        sum += y;
        sq += y * y;
        if (Math.abs(data[i] - bg[0]) + Math.abs(data[i + 1] - bg[1]) + Math.abs(data[i + 2] - bg[2]) > 30) off += 1;
      }
      const mean = sum / n;
      return { std: Math.sqrt(Math.max(0, sq / n - mean * mean)), foreground: off / n, width: bitmap.width };
    },
    { b64: png.toString('base64'), box },
  );
}
