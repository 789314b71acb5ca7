"""The hand's joint layout (spec §1.1): finger order, hand indices, parents, names; the side check."""

from __future__ import annotations

import numpy as np

from service.geometry.conventions import SIDES, GeometryError, IntArray, Side

FINGERS: tuple[str, ...] = ("middle", "ring", "pinky", "index", "thumb")
"""Finger names in hand order (f = 0..4)."""

N_HAND = 21
N_FINGER_JOINTS = 20

WRIST = 0
MIDDLE1 = 1
"""Hand index of the middle MCP (σ = ‖p_Middle1 − p_wrist‖, §4.2)."""

HAND_PARENTS: IntArray = np.array([-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19])
"""``(21,)`` parent hand index of every joint (§1.1)."""

FINGER_JOINTS: IntArray = np.arange(1, 21, dtype=np.int64).reshape(5, 4)
"""``(5, 4)`` hand indices ``h(f, j) = 1 + 4f + j``."""

ROTATED: IntArray = FINGER_JOINTS[:, :3].reshape(-1).copy()
"""``(15,)`` hand indices of the rotated joints (j = 0, 1, 2 of each finger, row-major in (f, j))."""

K_OF_ROTATED: IntArray = ROTATED - 1
"""``(15,)`` ASM / M indices k of the rotated joints."""

TIPS: IntArray = FINGER_JOINTS[:, 3].copy()
"""``(5,)`` hand indices of the fingertips (never rotated)."""

FINGER_ROOTS: IntArray = FINGER_JOINTS[:, 0].copy()
"""``(5,)`` hand indices of the finger roots (MCPs; thumb CMC)."""

_JOINT_SUFFIX = ("1", "2", "3", "4")
JOINT_NAMES: tuple[str, ...] = ("wrist", *(f + s for f in FINGERS for s in _JOINT_SUFFIX))
"""``(21,)`` names in hand order: ``wrist, middle1..middle4, ring1.., pinky1.., index1.., thumb1..thumb4``."""


def hand_index(finger: int, joint: int) -> int:
    """Hand index ``h = 1 + 4f + j`` (§1.1)."""
    if not (0 <= finger < 5 and 0 <= joint < 4):
        raise GeometryError(f"finger must be in 0..4 and joint in 0..3, got ({finger}, {joint})")
    return 1 + 4 * finger + joint


def check_side(side: str) -> Side:
    """Validate a side string (``"left"`` or ``"right"``)."""
    if side not in SIDES:
        raise GeometryError(f"side must be 'left' or 'right', got {side!r}")
    return "left" if side == "left" else "right"
