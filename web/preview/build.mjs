// Build the preview into service/static/preview (committed, so that `make serve` needs no Node).
//   node build.mjs          write the bundle
//   node build.mjs --check  exit 1 when the committed bundle differs from what the sources build to
import { build } from 'esbuild';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
const out = path.resolve(here, '../../service/static/preview');
const check = process.argv.includes('--check');

const result = await build({
  entryPoints: [path.join(here, 'src/main.js')],
  bundle: true,
  format: 'esm',
  target: ['es2022'],
  minify: true,
  legalComments: 'eof',
  charset: 'utf8',
  write: false,
  logLevel: 'warning',
});

const files = new Map([
  ['preview.js', Buffer.from(result.outputFiles[0].contents)],
  ['preview.css', fs.readFileSync(path.join(here, 'src/preview.css'))],
  ['index.html', fs.readFileSync(path.join(here, 'index.html'))],
  ['poses.json', fs.readFileSync(path.join(here, 'public/poses.json'))],
  ['License.md', fs.readFileSync(path.join(here, 'public/License.md'))],
]);

if (check) {
  const stale = [...files].filter(([name, data]) => {
    const file = path.join(out, name);
    return !fs.existsSync(file) || !fs.readFileSync(file).equals(data);
  });
  const extra = fs.existsSync(out) ? fs.readdirSync(out).filter((n) => !files.has(n)) : [];
  if (stale.length || extra.length) {
    console.error(
      `service/static/preview is out of date with web/preview (run \`make preview\`): ` +
        [...stale.map(([n]) => `${n} differs`), ...extra.map((n) => `${n} is not built by web/preview`)].join(', '),
    );
    process.exit(1);
  }
  console.log(`service/static/preview is up to date (${files.size} files)`);
} else {
  fs.mkdirSync(out, { recursive: true });
  for (const [name, data] of files) fs.writeFileSync(path.join(out, name), data);
  console.log(`wrote ${files.size} files to ${path.relative(process.cwd(), out) || out}`);
}
