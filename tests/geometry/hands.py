"""Random plausible hands and poses for the geometry tests.

A right hand is built in a canonical frame (x forward along the fingers, y dorsal, z = x × y towards the
pinky), then rotated by a random rigid rotation and scaled; the wrist stays at the origin. A left hand is the
mirror image (reflection of the lateral axis), with bend axes ``b_L = −P b_R`` so that s stays dorsal
(method-spec §10.3).
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from service.geometry.hand import FINGER_JOINTS, HandModel
from service.geometry.tbs import local_from_tbs

seeds = st.integers(min_value=0, max_value=2**32 - 1)

_MCP = np.array([[1.0, 0.0, 0.0], [0.95, 0.0, 0.2], [0.85, 0.0, 0.4], [0.97, 0.0, -0.2]])
_FAN = np.array([0.0, 0.08, 0.18, -0.08])
_LEN = np.array([0.45, 0.30, 0.22])
_SCALE = np.array([1.0, 0.95, 0.75, 0.9])


def random_rotation(rng: np.random.Generator, shape: tuple[int, ...] = ()) -> np.ndarray:
    """Uniform random rotations ``(*shape, 3, 3)`` (QR of a Gaussian, sign-fixed)."""
    a = rng.normal(size=(*shape, 3, 3))
    q, r = np.linalg.qr(a)
    d = np.sign(np.diagonal(r, axis1=-2, axis2=-1))
    q = q * d[..., None, :]
    det = np.linalg.det(q)
    q[..., :, 0] *= det[..., None]
    return q


def euler_xyz(tw: np.ndarray, bd: np.ndarray, sp: np.ndarray) -> np.ndarray:
    """``Rx(tw) Ry(bd) Rz(sp)`` for arrays of angles → ``(..., 3, 3)``."""
    c, s = np.cos, np.sin
    one, zero = np.ones_like(tw), np.zeros_like(tw)
    rx = np.stack([one, zero, zero, zero, c(tw), -s(tw), zero, s(tw), c(tw)], -1).reshape((*tw.shape, 3, 3))
    ry = np.stack([c(bd), zero, s(bd), zero, one, zero, -s(bd), zero, c(bd)], -1).reshape((*tw.shape, 3, 3))
    rz = np.stack([c(sp), -s(sp), zero, s(sp), c(sp), zero, zero, zero, one], -1).reshape((*tw.shape, 3, 3))
    return rx @ ry @ rz


def canonical_right_hand(rng: np.random.Generator, planar: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A right hand in the canonical frame: ``(rest_pos (21, 3), bend_axes (5, 3))``, σ ≈ 1."""
    pos = np.zeros((21, 3))
    bend = np.zeros((5, 3))
    y = np.array([0.0, 1.0, 0.0])
    for f in range(4):
        root = _MCP[f] + rng.uniform(-0.03, 0.03, 3) * (1.0, 0.0 if planar else 1.0, 1.0)
        fan = _FAN[f] + rng.uniform(-0.05, 0.05)
        curl = 0.0 if planar else rng.uniform(0.0, 0.25)
        x = root
        h0 = FINGER_JOINTS[f, 0]
        pos[h0] = x
        pitch = 0.0
        for j in range(3):
            pitch += curl * rng.uniform(0.5, 1.0)
            d = np.array([np.cos(fan) * np.cos(pitch), -np.sin(pitch), np.sin(fan) * np.cos(pitch)])
            x = x + _LEN[j] * _SCALE[f] * rng.uniform(0.9, 1.1) * d
            pos[h0 + j + 1] = x
        t = pos[h0 + 3] - pos[h0 + 2]
        b = np.cross(y, t / np.linalg.norm(t))
        bend[f] = b / np.linalg.norm(b) + rng.normal(scale=0.08, size=3)
    # thumb: from near the wrist, forwards and towards the index side, slightly palmar
    root = np.array([0.25, -0.05, -0.25]) + rng.uniform(-0.03, 0.03, 3) * (1.0, 0.0 if planar else 1.0, 1.0)
    a = rng.uniform(0.6, 0.9)
    d = np.array([np.cos(a), 0.0 if planar else -0.25, -np.sin(a)])
    d = d / np.linalg.norm(d)
    x = root
    pos[17] = x
    for j, length in enumerate((0.3, 0.25, 0.2)):
        x = x + length * rng.uniform(0.9, 1.1) * d
        pos[18 + j] = x
    s_thumb = np.array([0.0, 1.0, -0.6])
    b = np.cross(s_thumb, d)
    bend[4] = b / np.linalg.norm(b) + rng.normal(scale=0.08, size=3)
    return pos, bend


MIRROR_CANONICAL = np.diag([1.0, 1.0, -1.0])
"""Reflection of the lateral axis in the canonical frame: right hand ↔ left hand."""


def random_hand(
    rng: np.random.Generator, side: str = "right", planar: bool = False, orient: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """A plausible hand in a random armature orientation and scale: ``(rest_pos (21, 3), bend (5, 3))``."""
    pos, bend = canonical_right_hand(rng, planar=planar)
    if side == "left":
        pos, bend = pos @ MIRROR_CANONICAL.T, -(bend @ MIRROR_CANONICAL.T)
    w = random_rotation(rng) if orient else np.eye(3)
    scale = rng.uniform(0.3, 30.0) if orient else 1.0
    return scale * pos @ w.T, bend @ w.T


def random_model(rng: np.random.Generator, side: str = "right", **kw: bool) -> HandModel:
    pos, bend = random_hand(rng, side, **kw)
    return HandModel.build(pos, bend, side)


def random_tbs(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Plausible TBS rotations ``(*shape, 5, 3, 3, 3)``: bends in [−0.2, 1.4], small twist and splay."""
    full = (*shape, 5, 3)
    tw = rng.uniform(-0.15, 0.15, full)
    bd = rng.uniform(-0.2, 1.4, full)
    sp = rng.uniform(-0.3, 0.3, full)
    return euler_xyz(tw, bd, sp)


def random_pose(rng: np.random.Generator, model: HandModel, shape: tuple[int, ...]) -> np.ndarray:
    """Plausible hand-local rotations ``(*shape, 21, 3, 3)`` on ``model`` (wrist and tips identity)."""
    return local_from_tbs(random_tbs(rng, shape), model.R, model.M)


def random_local(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Arbitrary hand-local rotations ``(*shape, 21, 3, 3)`` with wrist and tips identity."""
    rot = random_rotation(rng, (*shape, 21))
    rot[..., 0, :, :] = np.eye(3)
    rot[..., FINGER_JOINTS[:, 3], :, :] = np.eye(3)
    return rot
