// The committed bundle (service/static/preview) is what web/preview builds to: `make preview` after edits.
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import path from 'node:path';
import { test } from 'node:test';
import { REPO } from './support.mjs';

test('service/static/preview is up to date with web/preview', () => {
  const out = spawnSync(process.execPath, [path.join(REPO, 'web/preview/build.mjs'), '--check'], { encoding: 'utf8' });
  assert.equal(out.status, 0, out.stderr || out.stdout);
});
