"""Skeleton validation and batched forward kinematics (§3) against a slow loop reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from service.geometry.conventions import ShapeError, SkeletonError
from service.geometry.hand import HAND_PARENTS, JOINT_NAMES
from service.geometry.skeleton import Skeleton, forward_kinematics

from .hands import random_model, random_pose, random_rotation, seeds


def fk_reference(parents: np.ndarray, offsets: np.ndarray, local_rot: np.ndarray) -> tuple[np.ndarray, ...]:
    """Slow, loop-based FK over frames and joints."""
    n_t, n_j = local_rot.shape[:2]
    g = np.zeros((n_t, n_j, 3, 3))
    p = np.zeros((n_t, n_j, 3))
    for t in range(n_t):
        for j in range(n_j):
            if parents[j] < 0:
                g[t, j] = local_rot[t, j]
                p[t, j] = offsets[j]
            else:
                g[t, j] = g[t, parents[j]] @ local_rot[t, j]
                p[t, j] = p[t, parents[j]] + g[t, parents[j]] @ offsets[j]
    return g, p


@given(seeds)
def test_fk_matches_loop_reference_and_keeps_bone_lengths(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng)
    rot = random_rotation(rng, (7, 21))
    g, p = forward_kinematics(HAND_PARENTS, model.rest_offsets, rot)
    g_ref, p_ref = fk_reference(HAND_PARENTS, model.rest_offsets, rot)
    np.testing.assert_allclose(g, g_ref, atol=1e-12)
    np.testing.assert_allclose(p, p_ref, atol=1e-12 * model.sigma)
    bones = np.linalg.norm(p[:, 1:] - p[:, HAND_PARENTS[1:]], axis=-1)
    rest = np.linalg.norm(model.rest_offsets[1:], axis=-1)
    np.testing.assert_allclose(bones, np.broadcast_to(rest, bones.shape), rtol=1e-12)


@given(seeds)
def test_rest_pose_and_rigid_root_commute(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng)
    eye = np.broadcast_to(np.eye(3), (21, 3, 3))
    _, p = model.fk(eye)
    np.testing.assert_allclose(p, model.rest_pos, atol=1e-12 * model.sigma)
    loc = random_pose(rng, model, (5,))
    w = random_rotation(rng)
    t = rng.normal(size=3)
    loc_w = loc.copy()
    loc_w[:, 0] = w
    off = model.rest_offsets.copy()
    off[0] = t
    g2, p2 = forward_kinematics(HAND_PARENTS, off, loc_w)
    g1, p1 = model.fk(loc)
    np.testing.assert_allclose(g2, w @ g1, atol=1e-12)
    np.testing.assert_allclose(p2, p1 @ w.T + t, atol=1e-12 * model.sigma)


def test_fk_broadcasts_offsets_and_batches() -> None:
    rng = np.random.default_rng(1)
    model = random_model(rng)
    rot = random_rotation(rng, (2, 3, 21))
    g, p = forward_kinematics(HAND_PARENTS, np.broadcast_to(model.rest_offsets, (3, 21, 3)), rot)
    assert g.shape == (2, 3, 21, 3, 3) and p.shape == (2, 3, 21, 3)
    _, p1 = model.fk(rot[1, 2])
    np.testing.assert_allclose(p[1, 2], p1, atol=1e-13)


def test_skeleton_validation() -> None:
    sk = Skeleton(JOINT_NAMES, HAND_PARENTS, np.ones((21, 3)))
    assert sk.n_joints == 21 and sk.index("thumb4") == 20
    assert sk.rest_positions().shape == (21, 3)
    with pytest.raises(SkeletonError):
        Skeleton(("a", "b"), np.array([-1, 1]), np.zeros((2, 3)))
    with pytest.raises(SkeletonError):
        Skeleton(("a", "b"), np.array([0, -1]), np.zeros((2, 3)))
    with pytest.raises(SkeletonError):
        Skeleton(("a", "a"), np.array([-1, 0]), np.zeros((2, 3)))
    with pytest.raises(ShapeError):
        Skeleton(("a", "b"), np.array([-1, 0]), np.zeros((3, 3)))
    with pytest.raises(ShapeError):
        forward_kinematics(HAND_PARENTS, np.zeros((21, 3)), np.zeros((4, 20, 3, 3)))
