"""Benchmark: frames/s of FK + TBS conversion + ASM for one hand over T = 1000 frames.

Run with ``make bench-geometry`` (or ``.venv/bin/python bench/geometry.py [--frames T] [--repeats N]``).
One frame = TBS rotations → hand-local rotations (§2.7) → forward kinematics (§3) → ASM D^F, D^P (§4) and
its flat 1740-channel layout (§5.1), plus the inverse conversion local → TBS (§2.7). The figure is the median
of several repeats. Prints the machine it ran on.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
from machine import cpu_model

from service.geometry.asm import asm, asm_features, asm_flat
from service.geometry.hand import FINGER_JOINTS, HandModel
from service.geometry.tbs import local_from_tbs, tbs_from_local


def demo_hand() -> HandModel:
    """A fixed, plausible right hand (Y-up, palm down, fingers along −X, σ ≈ 9.5 cm)."""
    pos = np.zeros((21, 3))
    for f, (z, length) in enumerate(((0.0, 1.0), (-0.2, 0.95), (-0.4, 0.75), (0.2, 0.9))):
        for j in range(4):
            pos[FINGER_JOINTS[f, j]] = (-(1.0 + 0.33 * length * j), -0.03 * j * j, z)
    for j in range(4):
        pos[FINGER_JOINTS[4, j]] = (-(0.25 + 0.22 * j), -0.05 - 0.02 * j, 0.25 + 0.2 * j)
    bend = np.tile([0.0, 0.0, 1.0], (5, 1))
    bend[4] = (0.5, 0.3, 0.8)
    return HandModel.build(9.5 * pos, bend, "right")


def rot_y(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(angle), np.ones_like(angle)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape((*angle.shape, 3, 3))


def one_pass(model: HandModel, q: np.ndarray) -> dict[str, float]:
    """One timed pass; the ASM step is :func:`asm_features` (the flat 1740 layout the network takes)."""
    t0 = time.perf_counter()
    loc = local_from_tbs(q, model.R, model.M)
    t1 = time.perf_counter()
    g, p = model.fk(loc)
    t2 = time.perf_counter()
    flat = asm_features(g, p, model.M)
    t3 = time.perf_counter()
    q_back = tbs_from_local(loc, model.R, model.M)
    t4 = time.perf_counter()
    if flat.shape[-1] != 1740 or q_back.shape != q.shape:
        raise RuntimeError("unexpected shapes")
    return {"tbs->local": t1 - t0, "fk": t2 - t1, "asm": t3 - t2, "local->tbs": t4 - t3, "total": t4 - t0}


def asm_two_step(model: HandModel, g: np.ndarray, p: np.ndarray) -> float:
    """``asm()`` then ``asm_flat()`` (the tuple API plus a copy), for comparison."""
    t0 = time.perf_counter()
    asm_flat(*asm(g, p, model.M))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    model = demo_hand()
    rng = np.random.default_rng(0)
    q = rot_y(rng.uniform(-0.2, 1.4, (args.frames, 5, 3)))
    one_pass(model, q)  # warm-up
    runs = [one_pass(model, q) for _ in range(args.repeats)]
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores (load average {load:.2f} at the end of the runs)")
    print(f"Python {platform.python_version()}, numpy {np.__version__}")
    print(f"T = {args.frames} frames, one hand, median of {args.repeats} runs")
    for k, v in med.items():
        print(f"  {k:<11} {1e3 * v:8.3f} ms")
    g, p = model.fk(local_from_tbs(q, model.R, model.M))
    two = statistics.median(asm_two_step(model, g, p) for _ in range(args.repeats))
    print(f"  (asm() + asm_flat() instead of asm_features(): {1e3 * two:.3f} ms)")
    print(f"FK + TBS + ASM: {args.frames / med['total']:,.0f} frames/s")


if __name__ == "__main__":
    main()
