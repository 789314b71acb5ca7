// S2HClient.stream (built dist/) against a real s2h server started here: frames in, answers in order, an
// async iterator, landmarks, and the service's problems as typed errors. Node 20: --experimental-websocket.
import assert from "node:assert/strict";
import { readFile } from "node:fs/promises";
import { join } from "node:path";
import { after, before, describe, test } from "node:test";

import { NotFound, S2HClient, Unauthorized, Unprocessable } from "../dist/index.js";
import { FIXTURES, KEYS, startServer } from "./server.mjs";

const POSES = JSON.parse(await readFile(join(FIXTURES, "motions", "godot-xr-hand-poses", "poses.json"), "utf8")).poses.left;

// the iwer WebXR poses: each joint's position is its 4x4 matrix's translation (column-major), webxr-25 order
const IWER = JSON.parse(await readFile(join(FIXTURES, "motions", "iwer-webxr-hand-poses", "poses.json"), "utf8"));
const JOINTS = ["wrist", ...["metacarpal", "phalanx-proximal", "phalanx-distal", "tip"].map((j) => `thumb-${j}`)];
for (const f of ["index", "middle", "ring", "pinky"]) {
  for (const j of ["metacarpal", "phalanx-proximal", "phalanx-intermediate", "phalanx-distal", "tip"]) JOINTS.push(`${f}-finger-${j}`);
}
const webxrFrame = (pose) => JOINTS.map((j) => IWER.poses[pose][j].matrix.slice(12, 15));

describe("S2HClient.stream against a real server", () => {
  let server;
  let alice;
  let godot;
  let webxr;

  before(async () => {
    server = await startServer();
    alice = new S2HClient({ baseUrl: server.baseUrl, apiKey: KEYS.alice, timeoutMs: 120_000 });
    godot = await alice.registerRig(await readFile(join(FIXTURES, "rigs", "godot-xr-hand", "hand_l.gltf")), { filename: "hand_l.gltf" });
    webxr = await alice.registerRig(await readFile(join(FIXTURES, "rigs", "webxr-generic-hand", "left.glb")), { filename: "left.glb" });
  });

  after(async () => {
    await server?.stop();
  });

  test("one answer per frame, in order, through the async iterator", async () => {
    const live = await alice.stream(webxr, { rig: godot }, { scoreEvery: 2 });
    assert.equal(live.targetNodes.length, 15);
    const names = ["Pinch Tight", "OK", "Grip"];
    names.forEach((name) => live.send({ rotations: POSES[name] }));
    const answers = [];
    for await (const answer of live) {
      answers.push(answer);
      if (answers.length === names.length) live.close();
    }
    assert.deepEqual(answers.map((a) => a.seq), [0, 1, 2]);
    assert.deepEqual(answers.map((a) => "scores" in a), [true, false, true]);
    for (const a of answers) {
      assert.deepEqual(new Set(Object.keys(a.rotations)), new Set(live.targetNodes));
      for (const q of Object.values(a.rotations)) assert.ok(Math.abs(Math.hypot(...q) - 1) < 1e-5, "[x, y, z, w], unit");
    }
    assert.ok(answers[0].translations, "a flat WebXR hand");
    assert.notDeepEqual(answers[0].rotations, answers[1].rotations);
  });

  test("landmark frames, and a frame the service cannot take answered with the fix", async () => {
    const live = await alice.stream(webxr, { landmarks: { layout: "webxr-25", side: "left" } }, { fps: 72, mode: "direction_copy" });
    const good = await live.frame({ positions: webxrFrame("pinch") });
    const bad = await live.frame({ positions: webxrFrame("pinch").slice(0, 5) });
    live.close();
    assert.equal(good.seq, 0);
    assert.deepEqual(new Set(Object.keys(good.rotations)), new Set(live.targetNodes));
    assert.equal(bad.seq, 1);
    assert.match(bad.error.detail, /25 points/);
    assert.equal(await live.next(), null, "closed: no more answers");
  });

  test("the service's problems are typed errors", async () => {
    const wrong = new S2HClient({ baseUrl: server.baseUrl, apiKey: "wrong" });
    await assert.rejects(wrong.stream(webxr, { rig: godot }), Unauthorized);
    const bob = new S2HClient({ baseUrl: server.baseUrl, apiKey: KEYS.bob });
    await assert.rejects(bob.stream(webxr, { rig: godot }), (e) => e instanceof NotFound && /target_rig/.test(e.detail));
    await assert.rejects(alice.stream(webxr, { rig: godot }, { hands: { right: "left" } }), (e) => e instanceof Unprocessable && /no right hand/.test(e.detail));
  });
});
