// Motions the page can send: fixture poses (node-local x, y, z, w rotations of the godot-xr hand, held as
// a short rest → pose → rest clip so that there is something to play) or an animation stored in the source
// rig's own file.

export const FPS = 30;
const RAMP = 18; // frames from one pose to the next
const HOLD = 12; // frames a pose is held

/** The JSON of a glTF (text) or GLB (binary) file, or null for anything else (FBX). */
export function gltfJson(buffer) {
  const bytes = new Uint8Array(buffer);
  const view = new DataView(buffer);
  try {
    if (bytes.length >= 20 && view.getUint32(0, true) === 0x46546c67) {
      const length = view.getUint32(12, true);
      return JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + length)));
    }
    if (bytes[0] === 0x7b || bytes[0] === 0xef || bytes[0] === 0x20 || bytes[0] === 0x0a) {
      return JSON.parse(new TextDecoder().decode(bytes));
    }
  } catch {
    return null;
  }
  return null;
}

/** What the page needs of a source file: node rest rotations by name and the animation names. */
export function describeFile(json) {
  const rest = new Map();
  for (const [i, node] of (json?.nodes ?? []).entries()) {
    const name = typeof node.name === 'string' && node.name ? node.name : `node${i}`;
    if (!rest.has(name)) rest.set(name, node.rotation ?? [0, 0, 0, 1]);
  }
  const animations = (json?.animations ?? []).map((a, i) => (typeof a.name === 'string' && a.name ? a.name : i));
  return { rest, animations };
}

/** Pose sides of the fixture file whose node names all exist in the source rig. */
export function applicablePoseSides(poses, rest) {
  if (!poses || !rest) return [];
  return Object.entries(poses.poses)
    .filter(([, set]) => {
      const first = Object.values(set)[0];
      return first && Object.keys(first).every((name) => rest.has(name));
    })
    .map(([side]) => side);
}

function slerp(a, b, t) {
  let [ax, ay, az, aw] = a;
  let [bx, by, bz, bw] = b;
  let dot = ax * bx + ay * by + az * bz + aw * bw;
  if (dot < 0) {
    bx = -bx; by = -by; bz = -bz; bw = -bw; dot = -dot;
  }
  let s0;
  let s1;
  if (dot > 0.9995) {
    s0 = 1 - t;
    s1 = t;
  } else {
    const theta = Math.acos(Math.min(1, dot));
    const sin = Math.sin(theta);
    s0 = Math.sin((1 - t) * theta) / sin;
    s1 = Math.sin(t * theta) / sin;
  }
  const q = [s0 * ax + s1 * bx, s0 * ay + s1 * by, s0 * az + s1 * bz, s0 * aw + s1 * bw];
  const n = Math.hypot(...q) || 1;
  return q.map((v) => Number((v / n).toFixed(7)));
}

/**
 * A clip through `keys` (an array of {node: xyzw} poses; nodes missing from a pose are at rest), starting and
 * ending at rest: rest → keys[0] → keys[1] … → rest, each held for a moment.
 */
export function poseClip(keys, rest) {
  const nodes = [...new Set(keys.flatMap((k) => Object.keys(k)))];
  const full = (pose) => Object.fromEntries(nodes.map((n) => [n, pose[n] ?? rest.get(n) ?? [0, 0, 0, 1]]));
  const restPose = full({});
  const stops = [restPose, ...keys.map(full), restPose];
  const rotations = Object.fromEntries(nodes.map((n) => [n, []]));
  const push = (pose) => nodes.forEach((n) => rotations[n].push(pose[n]));
  for (let s = 0; s + 1 < stops.length; s += 1) {
    const a = stops[s];
    const b = stops[s + 1];
    for (let f = 0; f < RAMP; f += 1) {
      const t = 0.5 - 0.5 * Math.cos((Math.PI * f) / RAMP); // ease in and out
      push(Object.fromEntries(nodes.map((n) => [n, slerp(a[n], b[n], t)])));
    }
    if (s + 2 < stops.length) for (let f = 0; f < HOLD; f += 1) push(b);
  }
  push(restPose);
  return { fps: FPS, rotations };
}
