"""Training / validation / test data: procedural rigs × generated motion, features by service.geometry.

Rigs (§11.2): right hands from :func:`models.procedural.generate_hand`, split by seed range into
train / val / test (val ≠ test, §10.1 row 15), with random proportions, styles, units, up axes and T/A poses.
Motion (§11.3): :mod:`models.motion` clips in TBS Euler space, realised on each rig with §2.7.

Every feature is computed with :mod:`service.geometry` — the serving implementation — namely
``local_from_tbs`` (§2.7), ``HandModel.fk`` (§3), ``asm`` / ``asm_flat`` (§4, §5.1), ``matrix_to_sixd``
(§0.2) and ``static_input`` (§5.1, canonical frame §10.2). Torch only appears in the losses.

Layout of a :class:`Split` (frames at 5 fps, windows of 8 frames with stride 4, §8.3):

* ``asm (N_f, 1740) float32`` and ``q6d (N_f, 90) float32`` (6D of the true Q_tbs, channel (f·3 + j)·6 + d);
* ``win (N_w, 4) int64``: (first frame, rig, contact plan or −1, frame within the plan);
* ``plan_q6d (P, N_rigs, T_p, 90) float32``: every contact plan realised on *every* rig of the split by the
  per-rig IK — the true cross-rig semantic target of a contact window (§11.3.4).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from models import motion
from service.geometry import asm as gasm
from service.geometry import quat as gquat
from service.geometry import tbs as gtbs
from service.geometry.hand import HandModel

SPLIT_SEEDS = {"train": 10_000, "val": 20_000, "test": 30_000}
KINDS = ("random", "synergy", "gesture", "contact")


@dataclass(frozen=True)
class Rig:
    name: str
    model: HandModel
    static: np.ndarray  # (243,) float32, service.geometry.canonical.static_input
    palm_normal: np.ndarray  # (3,) dorsal, armature frame
    meta: dict[str, Any] = field(default_factory=dict)


def make_rig(name: str, model: HandModel, meta: dict[str, Any] | None = None) -> Rig:
    from service.geometry.canonical import static_input

    return Rig(
        name=name,
        model=model,
        static=np.asarray(static_input(model), dtype=np.float32),
        palm_normal=gtbs.palm_normal(model.rest_pos, model.side),
        meta=meta or {},
    )


def procedural_rigs(split: str, n: int) -> list[Rig]:
    """``n`` right hands from the split's seed range, with random unit / up axis / T-or-A pose."""
    from models.procedural import generate_hand

    rigs = []
    for i in range(n):
        seed = SPLIT_SEEDS[split] + i
        rng = np.random.default_rng(seed)
        kw = {
            "unit": str(rng.choice(["m", "cm"])),
            "up": str(rng.choice(["y", "z"])),
            "pose": str(rng.choice(["t", "a"])),
        }
        h = generate_hand(seed, side="right", unit=kw["unit"], up=kw["up"], pose=kw["pose"])
        model = HandModel.build(h.rest_pos, h.bend_axes, "right")
        rigs.append(make_rig(f"proc-{split}-{seed}", model, {"seed": seed, "style": h.style, **kw}))
    return rigs


FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
REAL_TRAIN = {
    "godot-xr-hand": "godot-xr-hand/hand_r.gltf",
    "webxr-generic-hand": "webxr-generic-hand/right.glb",
}
REAL_TEST = {
    "quaternius-superhero-male": "quaternius-superhero-male/Superhero_Male_FullBody.glb",
    "ultraleap-lopoly-hand": "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb",
    "rocketbox-male-adult-01": "rocketbox-male-adult-01/Male_Adult_01.assimp.glb",
}
"""Real fixture rigs (CC0 / MIT / Apache-2.0), right hands. REAL_TEST never enters training or selection."""


def real_rigs(which: dict[str, str]) -> list[Rig]:
    """Register fixture rigs with the service's own registration (service.rigs.register) -> right hands."""
    from service.rigs.register import register_rig

    rigs = []
    for name, rel in which.items():
        record = register_rig((FIXTURES / "rigs" / rel).read_bytes(), Path(rel).name)
        rigs.append(make_rig(f"real-{name}", record.hand_model("right"), {"style": "real", "file": rel}))
    return rigs


GODOT_TRAIN_POSES = ("Grip", "OK", "Pinch Flat", "Pistol", "Ring", "Straight")
"""The godot-xr-hand fixture poses that training may use (right-hand versions, as gesture keyframes); the
others (Default pose, Middle, Peace, Pinch Tight, Sign_Point, Thumb), left and right, stay held out for
``make evaluate``. The shipped model predates this list: it was trained on OK, Pinch Flat, Pistol and
Straight (its manifest lists them; models/evaluate.py holds out whatever a model's manifest does not)."""


def real_pose_keyframes(names: tuple[str, ...] | None = GODOT_TRAIN_POSES) -> dict[str, np.ndarray]:
    """The godot-xr-hand fixture poses (right hand) ``names`` (``None``: all 11) as TBS Euler keyframes
    (5, 3, 3) inside :func:`models.motion.clip_to_limits`.

    Node-local rotations → hand-local L (service.retarget.nodes) → Q_tbs (§2.7) on the godot rig's own
    registered frames → Euler XYZ in the solution nearer the anatomical limits
    (:func:`service.geometry.metrics.limit_angles` with :data:`~service.geometry.metrics.ANATOMICAL_LIMITS`:
    a curled finger past 90° reads as a flexion, not as a twist), clipped to the limits, then fitted
    (:func:`fit_inside_limits`) so that the clipped pose's joints lie where the real pose's do. No pose is
    left out for how far it flexes.
    """
    from service.geometry import metrics as gmetrics
    from service.retarget.nodes import hand_local_rotations
    from service.retarget.rig import rig_from_record
    from service.rigs.register import register_rig

    rel = REAL_TRAIN["godot-xr-hand"]
    rig = rig_from_record(register_rig((FIXTURES / "rigs" / rel).read_bytes(), Path(rel).name))
    hand = rig.hands["right"]
    index = {n: i for i, n in enumerate(rig.tree.names)}
    poses = json.loads((FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json").read_text())["poses"]
    chosen = [n for n in poses["right"] if names is None or n in names]
    Q = []
    for name in chosen:
        pose = poses["right"][name]
        node_rot = {index[n]: np.asarray(q, dtype=np.float64)[None] for n, q in pose.items() if n in index}
        L = hand_local_rotations(rig.tree, hand.nodes, node_rot, 1)
        Q.append(gtbs.tbs_from_local(L, hand.model.R, hand.model.M)[0])
    start = motion.clip_to_limits(gmetrics.limit_angles(np.stack(Q), gmetrics.ANATOMICAL_LIMITS))
    fitted = fit_inside_limits(hand.model, np.stack(Q), start)
    return {f"godot:{name}": fitted[i] for i, name in enumerate(chosen)}


def fit_inside_limits(model: HandModel, Q: np.ndarray, start: np.ndarray, iters: int = 300) -> np.ndarray:
    """The TBS Euler angles inside :func:`models.motion.clip_to_limits` whose joints lie nearest those of the
    rotations ``Q`` (N, 5, 3, 3, 3) on ``model`` (mean squared distance of the 20 finger joints, σ units), by
    projected Adam from ``start`` (N, 5, 3, 3) -> (N, 5, 3, 3).

    Clipping the Euler angles alone moves a joint near the gimbal lock (bend ≈ 90°, where twist and splay
    nearly cancel) by its whole twist: up to 0.2 σ of keypoint error on the curled godot poses."""
    import torch

    from models import torch_kinematics as tk

    off = torch.from_numpy(np.array(model.rest_offsets / model.sigma))
    R, M = torch.from_numpy(np.array(model.R)), torch.from_numpy(np.array(model.M))
    low, high = torch.from_numpy(motion.CLIP_LOW), torch.from_numpy(motion.CLIP_HIGH)
    _, goal = tk.forward_kinematics(off, tk.local_from_tbs(torch.from_numpy(Q), R, M))
    theta = torch.from_numpy(np.array(start, dtype=np.float64)).requires_grad_(True)
    opt = torch.optim.Adam([theta], lr=0.01)
    for _ in range(iters):
        opt.zero_grad()
        _, p = tk.forward_kinematics(off, tk.local_from_tbs(tk.euler_to_matrix(theta), R, M))
        loss = (p[..., 1:, :] - goal[..., 1:, :]).square().sum(-1).mean()
        loss.backward()
        opt.step()
        with torch.no_grad():
            theta.copy_(torch.maximum(torch.minimum(theta, high), low))
    out: np.ndarray = theta.detach().numpy()
    return out


def gesture_library(real_poses: bool) -> dict[str, np.ndarray]:
    """:data:`models.motion.GESTURES`, plus the :data:`GODOT_TRAIN_POSES` keyframes with ``real_poses``."""
    return {**motion.GESTURES, **(real_pose_keyframes() if real_poses else {})}


def clip_features(model: HandModel, euler: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Euler clip (T, 5, 3, 3) on one rig -> asm (T, 1740) f32, q6d (T, 90) f32, pos (T, 21, 3) f64."""
    Q = motion.euler_to_matrix(euler)  # (T, 5, 3, 3, 3)
    L = gtbs.local_from_tbs(Q, model.R, model.M)  # (T, 21, 3, 3)
    G, pos = model.fk(L)
    D_F, D_P = gasm.asm(G, pos, model.M)
    q6d = gquat.matrix_to_sixd(Q).reshape(len(Q), 90)  # (T, 5, 3, 6) -> (T, 90)
    return gasm.asm_flat(D_F, D_P).astype(np.float32), q6d.astype(np.float32), pos


def solve_rig_contacts(rigs: list[Rig]) -> dict[str, np.ndarray]:
    """Per-rig IK of every contact gesture: {name: (N, 5, 3, 3)} (offsets in σ units)."""
    offsets = np.stack([r.model.rest_offsets / r.model.sigma for r in rigs])
    R = np.stack([r.model.R for r in rigs])
    M = np.stack([r.model.M for r in rigs])
    normal = np.stack([r.palm_normal for r in rigs])
    return motion.solve_contacts(offsets, R, M, normal)


GENERATORS = {"random": motion.random_clip, "synergy": motion.synergy_clip, "gesture": motion.gesture_clip}


@dataclass
class Split:
    name: str
    rigs: list[Rig]
    asm: np.ndarray
    q6d: np.ndarray
    win: np.ndarray
    plan_q6d: np.ndarray
    description: dict[str, Any]

    @property
    def static(self) -> np.ndarray:
        return np.stack([r.static for r in self.rigs])  # (N, 243)


def build_split(
    name: str,
    rigs: list[Rig],
    clips_per_kind: int,
    seconds: float,
    n_plans: int,
    seed: int,
    library: dict[str, np.ndarray] | None = None,
) -> Split:
    """Generate motion for every rig (its own clips; contact clips from the split's shared plans), compute
    features with service.geometry and index the 8-frame windows at 5 fps. Real rigs get twice the clips."""
    rng = np.random.default_rng(seed)
    lib = library or motion.GESTURES
    gens = {
        "random": motion.random_clip,
        "synergy": motion.synergy_clip,
        "gesture": lambda g, s: motion.gesture_clip(g, s, lib),
    }
    plans = [motion.contact_schedule(rng, seconds) for _ in range(n_plans)]
    solved = solve_rig_contacts(rigs)
    # every plan on every rig (targets only), 5 fps
    plan_eul = [
        [motion.to_5fps(motion.contact_clip(p, solved, r, rng)) for r in range(len(rigs))] for p in plans
    ]
    T_p = min(len(c) for row in plan_eul for c in row)
    plan_q6d = np.zeros((n_plans, len(rigs), T_p, 90), dtype=np.float32)
    for p, row in enumerate(plan_eul):
        for r, clip in enumerate(row):
            Q = motion.euler_to_matrix(clip[:T_p])
            plan_q6d[p, r] = gquat.matrix_to_sixd(Q).reshape(T_p, 90)

    asm_parts, q6d_parts, win_rows = [], [], []
    n_frames = 0
    for r, rig in enumerate(rigs):
        clips: list[tuple[np.ndarray, int]] = []
        n_clips = clips_per_kind * (2 if rig.meta.get("style") == "real" else 1)
        for kind in ("random", "synergy", "gesture"):
            clips += [(motion.to_5fps(gens[kind](rng, seconds)), -1) for _ in range(n_clips)]
        for p in rng.choice(n_plans, size=min(n_clips, n_plans), replace=False):
            clips.append((plan_eul[int(p)][r][:T_p], int(p)))
        for euler, plan in clips:
            a, q, _ = clip_features(rig.model, euler)
            asm_parts.append(a)
            q6d_parts.append(q)
            for s, _ in motion.windows(len(a)):
                win_rows.append((n_frames + s, r, plan, s if plan >= 0 else -1))
            n_frames += len(a)
    desc = {
        "split": name,
        "rigs": len(rigs),
        "rig_names": [r.name for r in rigs],
        "styles": {
            s: sum(r.meta.get("style") == s for r in rigs) for s in {r.meta.get("style") for r in rigs}
        },
        "clips_per_rig": {
            "random": clips_per_kind,
            "synergy": clips_per_kind,
            "gesture": clips_per_kind,
            "contact": min(clips_per_kind, n_plans),
        },
        "clip_seconds": seconds,
        "contact_plans": n_plans,
        "frames_5fps": n_frames,
        "windows": len(win_rows),
        "motion_seed": seed,
        "gestures": sorted(lib),
    }
    return Split(
        name=name,
        rigs=rigs,
        asm=np.concatenate(asm_parts),
        q6d=np.concatenate(q6d_parts),
        win=np.asarray(win_rows, dtype=np.int64),
        plan_q6d=plan_q6d,
        description=desc,
    )
