// The TypeScript client (built dist/) against a real s2h server started here (uvicorn, loopback, tmp data).
import assert from "node:assert/strict";
import { execFile } from "node:child_process";
import { mkdtemp, readFile, rm, writeFile } from "node:fs/promises";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { fileURLToPath } from "node:url";
import { promisify } from "node:util";
import { after, before, describe, test } from "node:test";

import {
  Conflict,
  JobFailed,
  NotFound,
  Overloaded,
  PayloadTooLarge,
  S2HClient,
  S2HError,
  Unauthorized,
  Unprocessable,
  mediapipeLandmarks,
  motionFromPose,
  motionFromPoses,
  webxrLandmarks,
} from "../dist/index.js";
import { FIXTURES, KEYS, REPO, SYNC_MAX_FRAMES, startServer } from "./server.mjs";

const GODOT = join(FIXTURES, "rigs", "godot-xr-hand");
const POSES = JSON.parse(await readFile(join(FIXTURES, "motions", "godot-xr-hand-poses", "poses.json"), "utf8")).poses;
const FINGERS = ["thumb", "index", "middle", "ring", "pinky"];

const fingerNodes = (rig, side) => new Set(FINGERS.flatMap((f) => rig.hands[side].fingers[f].slice(0, 3)));
const leftPose = (name = "Grip") => motionFromPose(POSES.left[name], 30);

function leftClip(frames) {
  const poses = Object.values(POSES.left);
  const common = Object.keys(poses[0]).filter((n) => poses.every((p) => n in p));
  const cycle = poses.map((p) => Object.fromEntries(common.map((n) => [n, p[n]])));
  return motionFromPoses(Array.from({ length: frames }, (_, t) => cycle[t % cycle.length]), 30);
}

function assertUnitQuats(result) {
  for (const [node, track] of Object.entries(result.rotations)) {
    assert.equal(track.length, result.frames, `${node} has one quaternion per frame`);
    for (const q of track) {
      assert.equal(q.length, 4, `${node}: [x, y, z, w]`);
      assert.ok(Math.abs(Math.hypot(...q) - 1) < 1e-5, `${node}: unit quaternion`);
    }
  }
}

describe("S2HClient against a real server", () => {
  let server;
  let alice;
  let source;
  let target;

  before(async () => {
    server = await startServer();
    alice = new S2HClient({ baseUrl: server.baseUrl, apiKey: KEYS.alice, timeoutMs: 120_000 });
    const left = await readFile(join(GODOT, "hand_l.gltf"));
    source = await alice.registerRig(left, { filename: "hand_l.gltf" });
    target = await alice.registerRig(new Blob([await readFile(join(GODOT, "hand_r.gltf"))]), { name: "godot right" });
  });

  after(async () => {
    await server?.stop();
  });

  test("registers rigs idempotently and reads them back", async () => {
    assert.equal(source.name, "hand_l");
    assert.equal(source.format, "gltf");
    assert.equal(target.name, "godot right");
    assert.equal(target.hands.right.wrist, "Wrist_R");
    assert.equal(target.hands.left, null);
    assert.equal(target.hands.right.tbs_frames.index.length, 4, "4 TBS frames per finger");
    const again = await alice.registerRig(await readFile(join(GODOT, "hand_l.gltf")));
    assert.equal(again.id, source.id, "same bytes, same rig");
    assert.deepEqual(await alice.getRig(source), source);
    const ids = (await alice.listRigs()).map((r) => r.id);
    assert.ok(ids.includes(source.id) && ids.includes(target.id));
    const original = await alice.getRigFile(target.id);
    assert.deepEqual(Buffer.from(original), await readFile(join(GODOT, "hand_r.gltf")));
  });

  for (const mode of ["asrn", "tbs_copy", "copy", "direction_copy"]) {
    test(`retargets a godot pose left → right (${mode}, JSON)`, async () => {
      const result = await alice.retarget(source, target, leftPose(), { mode });
      assert.equal(result.mode, mode);
      assert.equal(result.frames, 1);
      assert.deepEqual(new Set(Object.keys(result.rotations)), fingerNodes(target, "right"));
      assert.deepEqual(Object.keys(result.scores), ["right"]);
      assertUnitQuats(result);
    });
  }

  test("tracked landmarks as the source: JSON, GLB, a job, the 422 that says why", async () => {
    // the iwer WebXR pinch: each joint's position is its 4x4 matrix's translation (column-major)
    const iwer = JSON.parse(await readFile(join(FIXTURES, "motions", "iwer-webxr-hand-poses", "poses.json"), "utf8"));
    const joints = ["wrist", ...["metacarpal", "phalanx-proximal", "phalanx-distal", "tip"].map((j) => `thumb-${j}`)];
    for (const f of ["index", "middle", "ring", "pinky"]) {
      for (const j of ["metacarpal", "phalanx-proximal", "phalanx-intermediate", "phalanx-distal", "tip"]) joints.push(`${f}-finger-${j}`);
    }
    const frame = (pose) => joints.map((j) => iwer.poses[pose][j].matrix.slice(12, 15));
    const webxr = await alice.registerRig(await readFile(join(FIXTURES, "rigs", "webxr-generic-hand", "left.glb")), { filename: "left.glb" });
    const pinch = webxrLandmarks([frame("pinch"), frame("pinch"), null], "left");
    const result = await alice.retarget(pinch, webxr, { mode: "direction_copy" });
    assert.equal(result.frames, 3);
    assert.deepEqual(new Set(Object.keys(result.rotations)), fingerNodes(webxr, "left"));
    assert.equal(result.scores.left.contacts.find((c) => c.pair === "index-thumb").kept, 1, "the pinch stays a pinch");
    assert.ok(result.warnings.some((w) => w.includes("bridged")), "the lost frame is named");
    assertUnitQuats(result);
    const glb = await alice.retarget(pinch, webxr.id, { mode: "copy", accept: "glb" });
    assert.equal(new TextDecoder().decode(glb.subarray(0, 4)), "glTF");
    const job = await alice.waitJob(await alice.submitJob(pinch, webxr, { mode: "direction_copy" }), { pollIntervalMs: 50 });
    assert.deepEqual((await alice.jobResult(job)).rotations, result.rotations);
    const lost = mediapipeLandmarks([null, null, Array.from({ length: 21 }, (_, i) => [i, i * i, 1])], "left");
    await assert.rejects(alice.retarget(lost, webxr, { mode: "copy" }), (error) => {
      assert.ok(error instanceof Unprocessable && /at most half may be missing/.test(error.detail));
      return true;
    });
  });

  test("a flat WebXR target hand gets translations too", async () => {
    const webxr = await alice.registerRig(await readFile(join(FIXTURES, "rigs", "webxr-generic-hand", "right.glb")), { filename: "right.glb" });
    const result = await alice.retarget(source, webxr, leftPose("Pinch Tight"), { mode: "tbs_copy" });
    assert.deepEqual(new Set(Object.keys(result.rotations)), fingerNodes(webxr, "right"));
    assert.ok(result.translations && Object.keys(result.translations).length > 0, "positions for flat hands");
    for (const track of Object.values(result.translations)) assert.ok(track.every((p) => p.length === 3));
    assertUnitQuats(result);
  });

  test("asrn takes a frame policy", async () => {
    for (const framePolicy of ["native", "resample"]) {
      const result = await alice.retarget(source, target, leftClip(8), { mode: "asrn", framePolicy });
      assert.equal(result.frames, 8, `${framePolicy}: the result has the request's frames`);
    }
  });

  test("fixes the fingers of an animation stored in the target file", async () => {
    const animated = await alice.registerRig(await readFile(join(FIXTURES, "examples", "hand_l_ok_pinch.glb")), { filename: "hand_l_ok_pinch.glb" });
    const [stored] = animated.animations;
    const result = await alice.retarget(source, animated, leftPose("Pinch Tight"), { mode: "tbs_copy", targetAnimation: stored.name });
    assert.equal(result.frames, stored.frames, "one frame per key of the animation");
    assert.equal(result.times.length, stored.frames);
    assert.ok(Math.abs(result.times.at(-1) - stored.duration_s) < 1e-6, "its key times, in seconds");
    const glb = await alice.retarget(source, animated, leftPose("Pinch Tight"), { mode: "tbs_copy", targetAnimation: 0, accept: "glb" });
    const length = new DataView(glb.buffer, glb.byteOffset).getUint32(12, true);
    const gltf = JSON.parse(new TextDecoder().decode(glb.subarray(20, 20 + length)));
    assert.deepEqual(gltf.animations.map((a) => a.name), [stored.name], "that animation, under its own name");
    await assert.rejects(alice.retarget(source, animated, leftPose(), { targetAnimation: "Walk" }), (error) => {
      assert.ok(error instanceof NotFound && error.detail.includes(`0: '${stored.name}'`), error.detail);
      return true;
    });
  });

  test("retargets a clip as GLB", async () => {
    const glb = await alice.retarget(source.id, target.id, leftClip(6), { mode: "copy", accept: "glb" });
    assert.ok(glb instanceof Uint8Array);
    assert.equal(new TextDecoder().decode(glb.subarray(0, 4)), "glTF");
  });

  test("PATCH changes the frames and the result", async () => {
    const motion = leftPose("Peace");
    const before = await alice.retarget(source, target, motion, { mode: "tbs_copy", hands: { left: "right" } });
    const patched = await alice.patchRig(target, { right: { index: 20 } });
    assert.equal(patched.hands.right.annotation, "override");
    const afterPatch = await alice.retarget(source, target, motion, { mode: "tbs_copy", hands: { left: "right" } });
    assert.notDeepEqual(afterPatch.rotations, before.rotations);
    await alice.patchRig(target, { right: { index: { splay_rotation_deg: -20 } } });
  });

  test("long clips go through jobs", async () => {
    const clip = leftClip(SYNC_MAX_FRAMES + 5);
    await assert.rejects(alice.retarget(source, target, clip, { mode: "copy" }), (error) => {
      assert.ok(error instanceof PayloadTooLarge && error.status === 413);
      assert.equal(error.problem.jobs, "/v1/jobs");
      return true;
    });
    const job = await alice.submitJob(source, target, clip, { mode: "copy" });
    const done = await alice.waitJob(job, { timeoutMs: 120_000 });
    assert.equal(done.status, "succeeded");
    const result = await alice.jobResult(done);
    assert.equal(result.frames, SYNC_MAX_FRAMES + 5);
    const glb = await alice.jobResult(done.id, { accept: "glb" });
    assert.equal(new TextDecoder().decode(glb.subarray(0, 4)), "glTF");
  });

  test("the same Idempotency-Key gives the same job", async () => {
    const first = await alice.submitJob(source, target, leftClip(2), { mode: "copy", idempotencyKey: "ts-k-1" });
    const again = await alice.submitJob(source, target, leftClip(2), { mode: "copy", idempotencyKey: "ts-k-1" });
    const other = await alice.submitJob(source, target, leftClip(2), { mode: "copy" });
    assert.equal(again.id, first.id);
    assert.notEqual(other.id, first.id);
  });

  test("a failed job throws JobFailed and its result conflicts", async () => {
    const job = await alice.submitJob(source, target, motionFromPose({ NoSuchNode: [0, 0, 0, 1] }), { mode: "copy" });
    await assert.rejects(alice.waitJob(job, { timeoutMs: 120_000, pollIntervalMs: 100 }), (error) => {
      assert.ok(error instanceof JobFailed && error.status === 422 && error.job.status === "failed");
      return true;
    });
    await assert.rejects(alice.jobResult(job), Conflict);
  });

  test("problem+json becomes typed errors", async () => {
    await assert.rejects(alice.getRig("0".repeat(64)), (error) => {
      assert.ok(error instanceof NotFound && error instanceof S2HError);
      assert.equal(error.status, 404);
      assert.equal(error.type, "urn:s2h:problem:not-found");
      assert.ok(error.title.length > 0 && error.detail.includes("0".repeat(64)));
      return true;
    });
    await assert.rejects(alice.retarget(source, target, motionFromPose({ NoSuchNode: [0, 0, 0, 1] })), Unprocessable);
    await assert.rejects(alice.retarget(source, target, { fps: 30, rotations: { Index_Proximal_L: [[0, 0, 1]] } }), Unprocessable);
    await assert.rejects(new S2HClient({ baseUrl: server.baseUrl }).listRigs(), Unauthorized);
    await assert.rejects(new S2HClient({ baseUrl: server.baseUrl, apiKey: "wrong" }).getRig(source), Unauthorized);
    const bob = new S2HClient({ baseUrl: server.baseUrl, apiKey: KEYS.bob });
    await assert.rejects(bob.getRig(source), NotFound);
    assert.ok(!(await bob.listRigs()).some((r) => r.id === source.id));
  });

  test("the README's TypeScript example runs", async () => {
    const readme = await readFile(join(REPO, "README.md"), "utf8");
    const code = readme
      .split("## Clients")[1]
      .split("```js\n")[1]
      .split("```")[0]
      .replace('"./clients/typescript/dist/index.js"', JSON.stringify(fileURLToPath(new URL("../dist/index.js", import.meta.url))))
      .replace('{ baseUrl: "http://127.0.0.1:8000" }', JSON.stringify({ baseUrl: server.baseUrl, apiKey: KEYS.alice }));
    const dir = await mkdtemp(join(tmpdir(), "s2h-readme-"));
    try {
      await writeFile(join(dir, "example.mjs"), code);
      const { stdout } = await promisify(execFile)(process.execPath, [join(dir, "example.mjs")], { cwd: REPO });
      assert.match(stdout, /^0\.\d+/, "prints S_finger first");
    } finally {
      await rm(dir, { recursive: true, force: true });
    }
  });

  test("deletes a rig", async () => {
    const extra = await alice.registerRig(await readFile(join(FIXTURES, "rigs", "webxr-generic-hand", "left.glb")));
    assert.equal(extra.format, "glb");
    await alice.deleteRig(extra);
    await assert.rejects(alice.getRig(extra.id), NotFound);
  });
});

describe("retries (injected fetch)", () => {
  function flaky(failures, retryAfter = "0") {
    const seen = [];
    const fetch = async (url, init) => {
      seen.push(`${init.method} ${new URL(url).pathname}`);
      if (seen.length <= failures) {
        return new Response(JSON.stringify({ type: "urn:s2h:problem:overloaded", title: "Overloaded", status: 503, detail: "busy" }), {
          status: 503,
          headers: { "Content-Type": "application/problem+json", "Retry-After": retryAfter },
        });
      }
      return Response.json({ data: [], count: 0 });
    };
    return { seen, fetch };
  }

  test("idempotent calls retry on 503, honouring Retry-After", async () => {
    const { seen, fetch } = flaky(2);
    assert.deepEqual(await new S2HClient({ baseUrl: "http://s2h.test", fetch }).listRigs(), []);
    assert.deepEqual(seen, ["GET /v1/rigs", "GET /v1/rigs", "GET /v1/rigs"]);
    const tooLong = flaky(1, "3600");
    await assert.rejects(new S2HClient({ baseUrl: "http://s2h.test", fetch: tooLong.fetch }).listRigs(), (error) => {
      assert.ok(error instanceof Overloaded && error.retryAfter === 3600);
      return true;
    });
    assert.equal(tooLong.seen.length, 1, "a Retry-After over maxRetryAfterS is not waited for");
  });

  test("retarget is not retried; rig uploads and jobs (one Idempotency-Key) are", async () => {
    const { seen, fetch } = flaky(2);
    const client = new S2HClient({ baseUrl: "http://s2h.test/", fetch });
    await assert.rejects(client.retarget("a", "b", motionFromPose({ n: [0, 0, 0, 1] })), Overloaded);
    await client.registerRig(new Uint8Array([0x67, 0x6c, 0x54, 0x46])); // 503 once, then the fake's 200
    assert.deepEqual(seen, ["POST /v1/retarget", "POST /v1/rigs", "POST /v1/rigs"]);
    const keys = [];
    const jobFetch = async (_url, init) => {
      keys.push(init.headers["Idempotency-Key"]);
      if (keys.length === 1) return new Response(null, { status: 503, headers: { "Retry-After": "0" } });
      return Response.json({ id: "j", status: "queued" }, { status: 202 });
    };
    const job = await new S2HClient({ baseUrl: "http://s2h.test", fetch: jobFetch }).submitJob("a", "b", motionFromPose({ n: [0, 0, 0, 1] }));
    assert.equal(job.id, "j");
    assert.equal(keys.length, 2);
    assert.ok(/^[0-9a-f]{32}$/.test(keys[0]) && keys[0] === keys[1], "the retry reuses the key");
  });
});
