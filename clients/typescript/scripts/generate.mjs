// Generates src/generated/openapi.ts from the committed API snapshot (../openapi.json) with openapi-typescript.
// `--check` regenerates in memory and fails when the committed file differs (the types drifted from the API).
import { readFile, writeFile } from "node:fs/promises";
import openapiTS, { astToString } from "openapi-typescript";

const SPEC = new URL("../../openapi.json", import.meta.url);
const OUT = new URL("../src/generated/openapi.ts", import.meta.url);
const HEADER =
  "// Generated from clients/openapi.json by scripts/generate.mjs (openapi-typescript). Do not edit:\n" +
  "// run `npm run generate` in clients/typescript after `make openapi`.\n\n";

const spec = JSON.parse(await readFile(SPEC, "utf8"));
const ast = await openapiTS(spec, { alphabetize: true, exportType: true });
const text = HEADER + astToString(ast);

if (process.argv.includes("--check")) {
  let committed = "";
  try {
    committed = await readFile(OUT, "utf8");
  } catch {
    // missing counts as drift
  }
  if (committed !== text) {
    console.error("src/generated/openapi.ts is stale against clients/openapi.json: run `npm run generate`");
    process.exit(1);
  }
  console.log("src/generated/openapi.ts matches clients/openapi.json");
} else {
  await writeFile(OUT, text);
  console.log(`wrote ${OUT.pathname}`);
}
