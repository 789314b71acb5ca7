// Starts the real service (`python -m service serve` from the project's .venv) on a free loopback port with a
// temporary data dir and a tiny ONNX model built in code; resolves to { baseUrl, stop() }.
import { spawn, execFileSync } from "node:child_process";
import { mkdtempSync, rmSync, existsSync } from "node:fs";
import { createServer } from "node:net";
import { tmpdir } from "node:os";
import { join, resolve } from "node:path";
import { fileURLToPath } from "node:url";

export const REPO = resolve(fileURLToPath(new URL("../../..", import.meta.url)));
export const FIXTURES = resolve(REPO, "fixtures");
export const KEYS = { alice: "alice-ts-key-0123", bob: "bob-ts-key-4567" };
export const SYNC_MAX_FRAMES = 40;

const PYTHON = process.env.S2H_PYTHON ?? join(REPO, ".venv", "bin", "python");

function freePort() {
  return new Promise((resolvePort, reject) => {
    const server = createServer();
    server.unref();
    server.on("error", reject);
    server.listen(0, "127.0.0.1", () => {
      const { port } = server.address();
      server.close(() => resolvePort(port));
    });
  });
}

export async function startServer() {
  if (!existsSync(PYTHON)) throw new Error(`no Python at ${PYTHON}: run \`make venv\` first`);
  const tmp = mkdtempSync(join(tmpdir(), "s2h-ts-"));
  const model = execFileSync(
    PYTHON,
    ["-c", "import sys, pathlib; from tests.api.api_support import build_tiny_model as b; print(b(pathlib.Path(sys.argv[1])))", join(tmp, "model")],
    { cwd: REPO, encoding: "utf8" },
  ).trim();
  const port = await freePort();
  const env = Object.fromEntries(Object.entries(process.env).filter(([k]) => !k.startsWith("S2H_")));
  Object.assign(env, {
    S2H_DATA_DIR: join(tmp, "data"),
    S2H_MODEL: model,
    S2H_WORKERS: "1",
    S2H_SYNC_MAX_FRAMES: String(SYNC_MAX_FRAMES),
    S2H_API_KEYS: Object.entries(KEYS).map(([tenant, key]) => `${tenant}:${key}`).join(","),
  });
  const child = spawn(PYTHON, ["-m", "service", "serve", "--port", String(port)], { cwd: REPO, env, stdio: ["ignore", "pipe", "pipe"] });
  let log = "";
  child.stdout.on("data", (chunk) => (log += chunk));
  child.stderr.on("data", (chunk) => (log += chunk));
  const baseUrl = `http://127.0.0.1:${port}`;
  const deadline = Date.now() + 120_000;
  for (;;) {
    if (child.exitCode !== null) throw new Error(`the server exited early:\n${log.slice(-3000)}`);
    try {
      if ((await fetch(`${baseUrl}/healthz`)).ok) break;
    } catch {
      // not listening yet
    }
    if (Date.now() > deadline) {
      child.kill("SIGKILL");
      throw new Error(`the server did not come up:\n${log.slice(-3000)}`);
    }
    await new Promise((r) => setTimeout(r, 200));
  }
  const stop = async () => {
    if (child.exitCode === null) {
      const exited = new Promise((r) => child.once("exit", r));
      child.kill("SIGTERM");
      const timer = setTimeout(() => child.kill("SIGKILL"), 30_000);
      await exited;
      clearTimeout(timer);
    }
    rmSync(tmp, { recursive: true, force: true });
  };
  return { baseUrl, stop, log: () => log };
}
