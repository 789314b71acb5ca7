"""Benchmark: rig registration time (read → find hands → tips → §2.2 annotation → HandModel → record).

Run with ``.venv/bin/python bench/rigs.py [--repeats N] [--fixtures] [--markdown]``.

* The main figure: a procedural right hand with about 35k vertices (``ring_segments=88, stations=22``),
  written as GLB by the service's writer and registered from the bytes with :func:`register_rig`; the
  median of ``--repeats`` runs after one warm-up, with the per-stage breakdown of the last run.
* ``--fixtures``: the same for every rig in ``fixtures/rigs`` (GLB, glTF and FBX forms) and the VRM
  examples of ``fixtures/examples``;
  ``--markdown`` prints that as the table of docs/rigs.md.

Target (issue 3): ≤ 2 s for the 35k-vertex rig on the CI/dev machine. Prints the machine it ran on and the
ray engine (Embree via embreex, or trimesh's triangle intersector).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from machine import cpu_model

from models.procedural import generate_hand
from service.rigs.annotate import HAS_EMBREE
from service.rigs.register import RigRecord, register_rig

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "rigs"


def timed(data: bytes, name: str, repeats: int) -> tuple[float, RigRecord]:
    rec = register_rig(data, name)  # warm-up (imports, embree, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        rec = register_rig(data, name)
        times.append(time.perf_counter() - t)
    return statistics.median(times), rec


def fixture_rows(repeats: int) -> list[dict[str, str]]:
    rows = []
    for path in [*sorted(FIXTURES.glob("*/*")), *sorted(FIXTURES.parent.glob("examples/*.vrm"))]:
        if path.suffix.lower() not in (".glb", ".gltf", ".fbx", ".vrm"):
            continue
        seconds, rec = timed(path.read_bytes(), path.name, repeats)
        hands = []
        for side, h in sorted(rec.hands.items()):
            n_joints = sum(1 for f in h.fingers for j in f.joints if j is not None)
            tips = {s: h.tip_source.count(s) for s in dict.fromkeys(h.tip_source)}
            hands.append(
                {
                    "side": side,
                    "joints": f"{n_joints} + 5 tips",
                    "tips": ", ".join(f"{k}×{v}" if v < 5 else k for k, v in tips.items()),
                    "annotation": h.annotation,
                    "convention": h.convention + (" (flat)" if h.flat else ""),
                }
            )
        rows.append(
            {
                "rig": f"{path.parent.name}/{path.name}",
                "format": rec.format,
                "convention": "; ".join(sorted({h["convention"] for h in hands})),
                "hands": " + ".join(h["side"] for h in hands),
                "joints": "; ".join(h["joints"] for h in hands),
                "tips": "; ".join(sorted({h["tips"] for h in hands})),
                "annotation": "; ".join(sorted({h["annotation"] for h in hands})),
                "ms": f"{seconds * 1e3:.0f}",
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--fixtures", action="store_true")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()

    print(
        f"machine: {cpu_model()}, {os.cpu_count()} cores; "
        f"ray engine: {'embree' if HAS_EMBREE else 'triangle'}"
    )
    hand = generate_hand(1, side="right", ring_segments=88, stations=22)
    data = hand.to_glb()
    seconds, rec = timed(data, "procedural.glb", args.repeats)
    print(
        f"procedural hand: {len(hand.vertices)} vertices, {len(hand.faces)} triangles, "
        f"GLB {len(data) / 1e6:.1f} MB:"
        f" registration {seconds:.3f} s (median of {args.repeats}; target ≤ 2 s)"
    )
    print("  stages (ms): " + ", ".join(f"{k} {v:.0f}" for k, v in rec.timings_ms.items()))
    if args.fixtures or args.markdown:
        rows = fixture_rows(args.repeats)
        if args.markdown:
            cols = ["rig", "format", "convention", "hands", "joints", "tips", "annotation", "ms"]
            heads = [
                "rig",
                "format",
                "convention",
                "hands found",
                "joints per hand",
                "tip source",
                "annotation",
                "registration (ms)",
            ]
            print("| " + " | ".join(heads) + " |")
            print("|" + "---|" * len(cols))
            for r in rows:
                print("| " + " | ".join(f"`{r[c]}`" if c == "rig" else r[c] for c in cols) + " |")
        else:
            for r in rows:
                print(
                    f"  {r['rig']:60s} {r['hands']:14s} {r['tips']:12s} {r['annotation']:8s} {r['ms']:>6s} ms"
                )


if __name__ == "__main__":
    main()
