// Khronos glTF-Validator over files: `node validate.mjs a.glb [b.glb ...]` prints one JSON object
// {"<path>": report, ...} on stdout. External resources are never loaded (the callback refuses them),
// so a file that needs one reports it as an error instead of reading the disk or the network.
import { readFile } from "node:fs/promises";
import validator from "gltf-validator";

const out = {};
for (const path of process.argv.slice(2)) {
  const bytes = new Uint8Array(await readFile(path));
  out[path] = await validator.validateBytes(bytes, {
    maxIssues: 200,
    externalResourceFunction: (uri) => Promise.reject(new Error(`external resource refused: ${uri}`)),
  });
}
process.stdout.write(JSON.stringify(out));
