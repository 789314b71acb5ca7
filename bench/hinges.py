"""Benchmark: the error of each hinge (bend) axis estimate where the true hinges are known.

Run with ``.venv/bin/python bench/hinges.py [--hands N] [--rows] [--markdown]`` (``make bench-hinges``).

Estimates (``service.rigs.hinges``): ``mesh`` (today's §2.2 ray fan), ``orientation`` (the rig's joint
orientation), ``animation`` (the principal axis of a stored animation's rotations), ``curl`` (the rest curl
plane) and ``chosen`` (what registration keeps, :func:`service.rigs.hinges.choose_hinge`). The error of an
estimate is the angle between it and the true hinge, both orthogonalised against the DIP/IP twist (the only
part of b the frames use, §2.2 step 10), in degrees, 0–180: a wrong sign shows as ~180°.

Rig families with known hinges:

* ``proc-identity``: procedural hands (``models.procedural.generate_hand``; random styles, Y/Z up, T/A pose,
  with and without tip joints), world-aligned rest frames; truth ``bend_axes``;
* ``proc-bone``: the same with ``joint_orient="bone"`` (local +Y along the bone, random roll about it: an
  orientation that says nothing about the hinge);
* ``proc-hinge``: bone-oriented, with the roll set so that a local axis (x or z, either sign, ±1° noise) is
  the hinge, as a rig authored with hinge axes (Blender bone roll, 3ds Max Biped);
* ``proc-hard``, ``proc-hinge-hard``: ``proc-identity`` and ``proc-hinge`` with every finger's section
  near-circular (width/thickness 1.05–1.15, ``hard_case_rate=1``), where the mesh is weakest;
* ``proc-anim``: world-aligned rest frames plus a 40-frame clip that flexes the fingers about their hinges
  (PIP/DIP/IP 0–90°, MCP flexion and abduction) with 3° of random off-axis rotation per joint and frame;
* ``godot-xr``: ``rigs/godot-xr-hand`` left and right; the truth per finger is the principal axis of the
  rest-relative rotations of the finger's hinge joints (PIP + DIP; the thumb's IP) over all of
  ``motions/godot-xr-hand-poses``. Its ``animation`` row is fitted on the odd-numbered poses and scored
  against the truth from the even-numbered ones (the fixture has no animation of its own);
* ``godot-xr-unoriented``: the same hands with every joint's rest rotation replaced by the identity (what
  the rule does on such a rig without joint orientation: mesh and curl plane only);
* ``webxr-generic``: ``rigs/webxr-generic-hand/left.glb`` against ``motions/iwer-webxr-hand-poses`` (3
  poses: a weak truth, reported for information).

Prints a table (rig, finger, estimate, error) with ``--rows`` and always the summary per family and
estimate (mean / max over fingers, long fingers and thumbs apart).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from machine import cpu_model

from models.procedural import generate_hand
from service.geometry.quat import matrix_to_quat, quat_to_axis_angle
from service.rigs import annotate as A
from service.rigs import hinges as H
from service.rigs.handfind import find_hands
from service.rigs.readers import read_rig
from tests.rigs.hinge_rigs import FIXTURES, fitted_hinges, flex_clip, godot_pose_scene, hinge_oriented

ESTIMATES = ("mesh", "orientation", "animation", "curl", "chosen")
FINGERS = A.FINGER_NAMES

Row = dict[str, Any]


def error_deg(est: np.ndarray | None, truth: np.ndarray, t: np.ndarray) -> float | None:
    """Angle between ``est`` and ``truth`` after removing their components along the twist ``t``."""
    if est is None or not np.all(np.isfinite(truth)):
        return None
    a = est - (est @ t) * t
    b = truth - (truth @ t) * t
    return H.angle_deg(a, b)


def evaluate(scene: Any, mapping: Any, truth: np.ndarray, rig: str, family: str) -> list[Row]:
    """Annotate one hand of ``scene`` the service's way and score every estimate against ``truth (5, 3)``."""
    soup = A.SkinSoup.from_meshes(scene.meshes)
    per, hand = A.finger_meshes(scene, mapping, soup)
    tips, _ = A.synthesise_tips(scene, mapping, per, hand, soup)
    rest_pos = mapping.positions(scene.world_rest[:, :3, 3], tips)
    ann = A.annotate_hand(scene, mapping, rest_pos=rest_pos, soup=soup)
    rows = []
    for f in range(5):
        t = H.dip_twist(rest_pos, f)
        est = ann.hinges[f].estimates
        row: Row = {"rig": rig, "family": family, "finger": FINGERS[f], "source": ann.hinges[f].source}
        for name in ("mesh", "orientation", "animation", "curl"):
            e = est.get("skeleton" if name == "mesh" and "mesh" not in est else name)
            row[name] = None if e is None else error_deg(e.axis, truth[f], t)
            row[name + "_conf"] = None if e is None else e.confidence
        row["chosen"] = error_deg(ann.bend[f], truth[f], t)
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------------------- procedural
def procedural_rows(n: int) -> list[Row]:
    rows: list[Row] = []
    for i in range(n):
        kw: dict[str, Any] = {
            "up": "z" if i % 3 == 1 else "y",
            "pose": "a" if i % 4 == 2 else "t",
            "tips": i % 2 == 0,
            "metacarpals": i % 5 == 3,
        }
        for family in (
            "proc-identity",
            "proc-hard",
            "proc-bone",
            "proc-hinge",
            "proc-hinge-hard",
            "proc-anim",
        ):
            orient = "bone" if family.startswith(("proc-bone", "proc-hinge")) else "identity"
            hard = 1.0 if family.endswith("hard") else 0.05
            h = generate_hand(9000 + i, joint_orient=orient, hard_case_rate=hard, **kw)
            if family.startswith("proc-hinge"):
                h = hinge_oriented(h, 9000 + i)
            scene = h.to_scene()
            if family == "proc-anim":
                scene.animations = {"flex": flex_clip(h, scene, 9000 + i)}
            mapping = find_hands(scene)[h.side]
            rows += evaluate(scene, mapping, h.bend_axes, f"{family}#{i}", family)
    return rows


# ---------------------------------------------------------------------------------------------- fixtures
def godot_rows() -> list[Row]:
    rows: list[Row] = []
    for side in ("left", "right"):
        scene, mapping = godot_pose_scene(side)
        anims = list(scene.animations)
        truth = fitted_hinges(scene, mapping)
        even = [a for a in anims if int(a[:2]) % 2 == 0]
        odd = [a for a in anims if int(a[:2]) % 2 == 1]
        truth_even = fitted_hinges(scene, mapping, even)
        # the service path without the poses (the file has no animation) ...
        plain = replace(scene, animations={})
        r = evaluate(plain, mapping, truth, f"godot-{side}", "godot-xr")
        # ... the same rig with its joint orientation removed (world-aligned rest frames) ...
        world = plain.world_rest.copy()
        world[:, :3, :3] = np.eye(3)
        unoriented = replace(plain, world_rest=world)
        extra = evaluate(unoriented, mapping, truth, f"godot-{side}-noori", "godot-xr-unoriented")
        # ... and the animation estimate from the odd poses against the even poses' truth
        held = replace(scene, animations={a: scene.animations[a] for a in odd})
        r_anim = evaluate(held, mapping, truth_even, f"godot-{side}", "godot-xr")
        for x, y in zip(r, r_anim, strict=True):
            x["animation"] = y["animation"]
            x["animation_conf"] = y["animation_conf"]
        rows += r + extra
    return rows


def principal(v: np.ndarray) -> np.ndarray:
    axis, _share, _n = H.principal_axis(v, min_angle_deg=10.0)
    return np.full(3, np.nan) if axis is None else axis


def webxr_rows() -> list[Row]:
    """The WebXR generic left hand against the iwer poses (joint matrices, WebXR axes)."""
    data = json.loads((FIXTURES / "motions/iwer-webxr-hand-poses/poses.json").read_text())["poses"]
    path = FIXTURES / "rigs/webxr-generic-hand/left.glb"
    scene = read_rig(path.read_bytes(), path.name)
    mapping = find_hands(scene)["left"]
    u, _s, vt = np.linalg.svd(scene.world_rest[:, :3, :3])
    world = u @ vt
    chains = {}
    for f, fm in enumerate(mapping.fingers):
        nodes = [*([fm.metacarpal] if fm.metacarpal is not None else []), *fm.joints]
        chains[f] = nodes
    names = scene.names
    truth = []
    for f, nodes in chains.items():
        vs = []
        for j in H.hinge_joints(f):
            node = mapping.fingers[f].joints[j]
            par = nodes[nodes.index(node) - 1]
            rest_rel = world[par].T @ world[node]
            for pose in data.values():
                m = {k: np.array(v["matrix"]).reshape(4, 4).T[:3, :3] for k, v in pose.items()}
                if names[node] not in m or names[par] not in m:
                    continue
                pose_rel = m[names[par]].T @ m[names[node]]
                d = rest_rel.T @ pose_rel  # in the joint's rest frame
                q = matrix_to_quat(d)
                vs.append(world[node] @ quat_to_axis_angle(q))
        truth.append(principal(np.array(vs).reshape(-1, 3)))
    return evaluate(scene, mapping, np.array(truth), "webxr-left", "webxr-generic")


def fixture_choices() -> list[Row]:
    """Every fixture rig (no known hinges except Godot's and WebXR's): per hand and finger, the estimate
    chosen and how far it turned the bend axis from the mesh's."""
    out: list[Row] = []
    for path in sorted((FIXTURES / "rigs").glob("*/*")):
        if path.suffix.lower() not in (".glb", ".gltf"):  # the FBX files read as their .assimp.glb
            continue
        scene = read_rig(path.read_bytes(), path.name)
        for side, mapping in sorted(find_hands(scene).items()):
            ann = A.annotate_hand(scene, mapping)
            for f in range(5):
                ch = ann.hinges[f]
                base = ch.estimates.get("mesh") or ch.estimates["skeleton"]
                o = ch.estimates.get("orientation")
                out.append(
                    {
                        "rig": f"{path.parent.name}/{path.name} {side}",
                        "finger": FINGERS[f],
                        "source": ch.source,
                        "turned": H.angle_deg(ch.axis, base.axis) if base.axis is not None else None,
                        "orient": None if o is None or o.axis is None else H.angle_deg(o.axis, base.axis),
                        "orient_conf": None if o is None else o.confidence,
                        "local": None if o is None else o.detail.get("local_axis"),
                    }
                )
    return out


# ---------------------------------------------------------------------------------------------- summary
def summarise(rows: list[Row]) -> list[Row]:
    out = []
    for family in dict.fromkeys(r["family"] for r in rows):
        for group, keep in (
            ("long", lambda r: r["finger"] != "thumb"),
            ("thumb", lambda r: r["finger"] == "thumb"),
        ):
            sel = [r for r in rows if r["family"] == family and keep(r)]
            rec: Row = {"family": family, "fingers": group, "n": len(sel)}
            for e in ESTIMATES:
                v = np.array([r[e] for r in sel if r[e] is not None and np.isfinite(r[e])])
                rec[e] = (float(v.mean()), float(v.max()), len(v)) if len(v) else None
            srcs: dict[str, int] = {}
            for r in sel:
                srcs[r["source"]] = srcs.get(r["source"], 0) + 1
            rec["sources"] = ", ".join(f"{k} {v}" for k, v in sorted(srcs.items(), key=lambda kv: -kv[1]))
            out.append(rec)
    return out


def _cell(v: tuple[float, float, int] | None, n: int) -> str:
    if v is None:
        return "—"
    mean, mx, k = v
    return f"{mean:.1f} / {mx:.1f}" + ("" if k == n else f" ({k})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", type=int, default=24, help="procedural hands per family")
    ap.add_argument("--rows", action="store_true", help="print every finger's errors")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--fixtures", action="store_true", help="also what the rule picks on every fixture rig")
    args = ap.parse_args()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores")
    rows = godot_rows() + webxr_rows() + procedural_rows(args.hands)
    if args.rows:
        print(f"{'rig':18s} {'finger':7s} {'source':22s} " + " ".join(f"{e:>11s}" for e in ESTIMATES))
        for r in rows:
            cells = []
            for e in ESTIMATES:
                v = r[e]
                c = r.get(e + "_conf")
                cells.append(
                    "—".rjust(11)
                    if v is None
                    else (f"{v:6.1f}" + (f" ({c:.1f})" if c is not None else "      ")).rjust(11)
                )
            print(f"{r['rig']:18s} {r['finger']:7s} {r['source'] or '':22s} " + " ".join(cells))
    summ = summarise(rows)
    head = ["family", "fingers", "n", *ESTIMATES, "chosen from"]
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
    else:
        print("errors in degrees, mean / max (count where an estimate exists for fewer fingers)")
        print(
            f"{'family':15s} {'fingers':7s} {'n':>4s} "
            + " ".join(f"{e:>13s}" for e in ESTIMATES)
            + "  chosen from"
        )
    for s in summ:
        cells = [_cell(s[e], s["n"]) for e in ESTIMATES]
        if args.markdown:
            print(
                f"| {s['family']} | {s['fingers']} | {s['n']} | " + " | ".join(cells) + f" | {s['sources']} |"
            )
        else:
            print(
                f"{s['family']:15s} {s['fingers']:7s} {s['n']:4d} "
                + " ".join(f"{c:>13s}" for c in cells)
                + f"  {s['sources']}"
            )

    if args.fixtures:
        print("\nfixture rigs (hinges known for Godot and WebXR only): the estimate chosen per finger,")
        print(
            "how far it turned the bend axis from the mesh's; orientation: local axis, angle to mesh, conf."
        )
        fx = fixture_choices()
        for rig in dict.fromkeys(r["rig"] for r in fx):
            sel = [r for r in fx if r["rig"] == rig]
            print(f"  {rig}")
            for r in sel:
                o = (
                    "—"
                    if r["orient"] is None
                    else f"{r['local']} {r['orient']:.1f}° ({r['orient_conf']:.2f})"
                )
                print(f"    {r['finger']:7s} {r['source']:18s} turned {r['turned']:5.1f}°   orientation {o}")


if __name__ == "__main__":
    main()
