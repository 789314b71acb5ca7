"""Copy and TBS Copy (§7.3)."""

from __future__ import annotations

import numpy as np
from hypothesis import given

from service.geometry.baselines import copy_retarget, direction_copy, swing, tbs_copy
from service.geometry.canonical import CANONICAL_MIRROR, canonical_frame
from service.geometry.hand import FINGER_JOINTS, ROTATED, HandModel
from service.geometry.mirror import mirror_local, mirror_points

from .hands import random_hand, random_local, random_model, random_pose, seeds


@given(seeds)
def test_tbs_copy_onto_the_same_rig_reproduces_positions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng, "left" if seed % 2 else "right")
    loc = random_pose(rng, model, (6,)) if seed % 3 else random_local(rng, (6,))
    out = tbs_copy(loc, model, model)
    np.testing.assert_allclose(out, loc, atol=1e-12)
    np.testing.assert_allclose(model.fk(out)[1], model.fk(loc)[1], atol=1e-12 * model.sigma)


def test_copy_keeps_finger_rotations_only() -> None:
    loc = random_local(np.random.default_rng(0), (4,))
    loc[:, 0] = np.diag([1.0, -1.0, -1.0])  # a wrist rotation is dropped
    out = copy_retarget(loc)
    np.testing.assert_array_equal(out[:, ROTATED], loc[:, ROTATED])
    fixed = out[:, [0, *FINGER_JOINTS[:, 3]]]
    np.testing.assert_array_equal(fixed, np.broadcast_to(np.eye(3), fixed.shape))


@given(seeds)
def test_tbs_copy_between_mirrored_hands_is_the_mirrored_motion(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pos, bend = random_hand(rng, "right")
    p = np.diag([-1.0, 1.0, 1.0])
    right = HandModel.build(pos, bend, "right")
    left = HandModel.build(mirror_points(pos, p), -mirror_points(bend, p), "left")
    loc = random_pose(rng, right, (3,))
    np.testing.assert_allclose(tbs_copy(loc, right, left), mirror_local(loc, p), atol=1e-12)


def _bone_directions_in_palm_frame(model: HandModel, loc: np.ndarray) -> np.ndarray:
    """``(T, 15, 3)`` unit directions of the bones out of the 15 rotated joints, in the canonical frame."""
    p = model.fk(loc)[1]
    d = p[:, ROTATED + 1] - p[:, ROTATED]
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return d @ canonical_frame(model.rest_pos, model.side)


@given(seeds)
def test_direction_copy_points_every_finger_bone_where_the_source_does(seed: int) -> None:
    rng = np.random.default_rng(seed)
    src = random_model(rng, "right")
    loc = random_pose(rng, src, (5,)) if seed % 3 else random_local(rng, (5,))
    for dst in (random_model(rng, "right"), random_model(rng, "left")):
        out = direction_copy(loc, src, dst)
        want = _bone_directions_in_palm_frame(src, loc)
        if dst.side != src.side:
            want = want @ CANONICAL_MIRROR
        np.testing.assert_allclose(_bone_directions_in_palm_frame(dst, out), want, atol=1e-9)
        fixed = out[:, [0, *FINGER_JOINTS[:, 3]]]
        np.testing.assert_array_equal(fixed, np.broadcast_to(np.eye(3), fixed.shape))


def test_direction_copy_adds_no_twist() -> None:
    """Each joint's rotation relative to where its parent left it is a swing: its axis is perpendicular to
    the bone it moves (the rest bone in the joint's frame)."""
    rng = np.random.default_rng(3)
    src, dst = random_model(rng, "right"), random_model(rng, "right")
    out = direction_copy(random_local(rng, (4,)), src, dst)
    for h in ROTATED:
        R = out[:, h]
        axis = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=-1)
        bone = dst.rest_offsets[h + 1] / np.linalg.norm(dst.rest_offsets[h + 1])
        np.testing.assert_allclose(axis @ bone, 0.0, atol=1e-9)


def test_swing_turns_a_onto_b_also_when_opposite() -> None:
    rng = np.random.default_rng(5)
    a = rng.normal(size=(50, 3))
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    b = rng.normal(size=(50, 3))
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    b[:3] = -a[:3]  # opposite
    b[3:5] = a[3:5]  # equal
    R = swing(a, b)
    np.testing.assert_allclose(np.einsum("nab,nb->na", R, a), b, atol=1e-12)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
