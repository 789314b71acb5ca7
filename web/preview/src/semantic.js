// Per-joint semantic error, computed in the page from the posed joints of the source and the result.
//
// The service reports the paper's S_palm / S_finger per hand (`scores`), not per joint. For the colours the
// page uses a rotation- and scale-invariant proxy of the same idea (the ASM compares where joints are
// relative to each other, and weighs near pairs most): for joint j, the weighted mean over the other
// joints k of | d_src(j,k) - d_dst(j,k) |, with d the joint distance over the hand size (wrist to middle
// knuckle) and weight exp(-min(d_src, d_dst)^2 / 2 SIGMA^2), so that a lost or a new contact counts most.

import * as THREE from 'three';
import { FINGERS } from './view.js';

export const ERROR_FULL_SCALE = 0.3; // a joint this far off (in hand sizes) is drawn fully red
const SIGMA = 0.35; // hand sizes

function size(p) {
  const w = p[0];
  const m = p[1 + 4 * FINGERS.indexOf('middle')];
  return w && m ? Math.max(w.distanceTo(m), 1e-9) : null;
}

/** (21,) errors (null where a joint is missing on either side) for one frame. */
export function jointErrors(src, dst) {
  const ss = size(src);
  const sd = size(dst);
  const out = new Array(src.length).fill(null);
  if (!ss || !sd) return out;
  for (let j = 0; j < src.length; j += 1) {
    if (!src[j] || !dst[j]) continue;
    let total = 0;
    let weights = 0;
    for (let k = 0; k < src.length; k += 1) {
      if (k === j || !src[k] || !dst[k]) continue;
      const a = src[j].distanceTo(src[k]) / ss;
      const b = dst[j].distanceTo(dst[k]) / sd;
      const near = Math.min(a, b);
      const w = Math.exp(-(near * near) / (2 * SIGMA * SIGMA));
      total += w * Math.abs(a - b);
      weights += w;
    }
    out[j] = weights > 0 ? total / weights : null;
  }
  return out;
}

export function errorColour(e) {
  const t = Math.min(1, Math.max(0, e / ERROR_FULL_SCALE));
  return new THREE.Color().setHSL((1 - t) * (120 / 360), 0.85, 0.5);
}

/** Mean per finger (and the whole hand) over frames of per-joint errors (frames × 21). */
export function summarise(perFrame) {
  const mean = (values) => {
    const v = values.filter((x) => x !== null);
    return v.length ? v.reduce((a, b) => a + b, 0) / v.length : null;
  };
  const joint = (j) => mean(perFrame.map((e) => e[j]));
  const fingers = Object.fromEntries(
    FINGERS.map((f, i) => [f, mean([0, 1, 2, 3].map((j) => joint(1 + 4 * i + j)))]),
  );
  const all = mean(perFrame.flat());
  return { fingers, hand: all, joints: perFrame[0].map((_, j) => joint(j)) };
}
