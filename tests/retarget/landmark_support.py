"""Landmarks made from real poses (test helpers): the godot-xr poses posed by the service's FK on the godot
hand, and the iwer WebXR joint poses, in the wire layouts ``mediapipe-21`` and ``webxr-25``."""

from __future__ import annotations

import json

import numpy as np

from service.geometry.quat import quat_to_matrix
from service.retarget import Motion, rig_from_record
from service.retarget.landmarks import LAYOUTS
from service.retarget.nodes import hand_local_rotations
from tests.conftest import FIXTURES
from tests.retarget.test_fixture_rigs import godot_motion, record

IWER = FIXTURES / "motions" / "iwer-webxr-hand-poses" / "poses.json"
WEBXR_JOINTS = (
    "wrist",
    *(f"thumb-{j}" for j in ("metacarpal", "phalanx-proximal", "phalanx-distal", "tip")),
    *(
        f"{f}-finger-{j}"
        for f in ("index", "middle", "ring", "pinky")
        for j in ("metacarpal", "phalanx-proximal", "phalanx-intermediate", "phalanx-distal", "tip")
    ),
)
"""The 25 XRHand joints in their order (the ``webxr-25`` layout)."""


def godot_rig(side: str) -> str:
    return f"godot-xr-hand/hand_{side[0]}.gltf"


def godot_hand_positions(side: str, motion: Motion | None = None) -> np.ndarray:
    """``(T, 21, 3)`` hand-order joint positions of the godot hand (its FK, wrist-relative, rig units) posed
    with ``motion`` (default: the godot-xr poses of that side, one frame each)."""
    motion = godot_motion(side) if motion is None else motion
    rig = rig_from_record(record(godot_rig(side)))
    hand = rig.hands[side]
    rotations = {rig.node_index[n]: q for n, q in motion.rotations.items()}
    L = hand_local_rotations(rig.tree, hand.nodes, rotations, motion.frames)
    return hand.model.fk(L)[1]


def to_layout(pos: np.ndarray, layout: str = "mediapipe-21") -> np.ndarray:
    """Hand-order positions ``(T, 21, 3)`` in a wire layout's order (WebXR's long-finger metacarpals put
    halfway between the wrist and the knuckle)."""
    order = LAYOUTS[layout]
    points = 21 if layout == "mediapipe-21" else 25
    out = np.zeros((pos.shape[0], points, 3))
    out[:, order] = pos
    if layout == "webxr-25":
        for knuckle in (6, 11, 16, 21):  # the metacarpal before each long finger's phalanx-proximal
            out[:, knuckle - 1] = 0.5 * (out[:, 0] + out[:, knuckle])
    return out


def similarity(rng: np.random.Generator, x: np.ndarray, per_frame: bool = False) -> np.ndarray:
    """``x (T, P, 3)`` moved, turned and uniformly scaled (one transform, or one per frame)."""
    count = x.shape[0] if per_frame else 1
    q = rng.normal(size=(count, 4))
    R = quat_to_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True))
    scale = rng.uniform(0.01, 100.0, size=(count, 1, 1))
    shift = rng.normal(scale=10.0, size=(count, 1, 3))
    return scale * np.einsum("tab,tpb->tpa", R, x) + shift


def iwer_positions(name: str) -> np.ndarray:
    """``(1, 25, 3)`` the translations of one iwer WebXR pose's joint matrices (column-major, metres)."""
    pose = json.loads(IWER.read_text())["poses"][name]
    return np.array([[pose[j]["matrix"][12:15] for j in WEBXR_JOINTS]])
