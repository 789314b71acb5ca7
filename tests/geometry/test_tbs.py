"""TBS frames, the flattening R and the §2.7 conversions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from service.geometry.conventions import DegenerateHandError
from service.geometry.hand import FINGER_JOINTS, HAND_PARENTS, HandModel
from service.geometry.tbs import (
    flattening,
    local_from_tbs,
    minimal_rotation,
    palm_forward,
    palm_normal,
    tbs_frames,
    tbs_from_local,
    tbs_world_frames,
)

from .hands import euler_xyz, random_local, random_model, random_tbs, seeds

EYE_Q = np.broadcast_to(np.eye(3), (5, 3, 3, 3))


@given(seeds)
def test_round_trip_is_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng, "left" if seed % 2 else "right", planar=seed % 3 == 0)
    loc = random_local(rng, (6,))
    q = tbs_from_local(loc, model.R, model.M)
    assert q.shape == (6, 5, 3, 3, 3)
    np.testing.assert_allclose(local_from_tbs(q, model.R, model.M), loc, rtol=0, atol=1e-12)
    q2 = random_tbs(rng, (6,))
    back = tbs_from_local(local_from_tbs(q2, model.R, model.M), model.R, model.M)
    np.testing.assert_allclose(back, q2, rtol=0, atol=1e-12)


def test_local_from_tbs_keeps_wrist_and_tips_identity() -> None:
    model = random_model(np.random.default_rng(5))
    loc = local_from_tbs(random_tbs(np.random.default_rng(6), (3,)), model.R, model.M)
    fixed = loc[:, [0, *FINGER_JOINTS[:, 3]]]
    np.testing.assert_array_equal(fixed, np.broadcast_to(np.eye(3), fixed.shape))
    np.testing.assert_allclose(local_from_tbs(EYE_Q, model.R, model.M), model.R, atol=1e-15)


@given(seeds)
def test_identity_tbs_gives_straight_parallel_fingers_in_palm_plane(seed: int) -> None:
    rng = np.random.default_rng(seed)
    side = "left" if seed % 2 else "right"
    model = random_model(rng, side, planar=seed % 3 == 0)
    n = palm_normal(model.rest_pos, side)
    u = palm_forward(model.rest_pos, side)
    _, p = model.fk(local_from_tbs(EYE_Q, model.R, model.M))
    for f in range(5):
        bones = p[FINGER_JOINTS[f, 1:]] - p[FINGER_JOINTS[f, :3]]
        d = bones / np.linalg.norm(bones, axis=-1, keepdims=True)
        np.testing.assert_allclose(d @ n, 0.0, atol=1e-12)  # in the palm plane
        if f <= 3:
            np.testing.assert_allclose(d, np.broadcast_to(u, d.shape), atol=1e-12)  # straight, parallel to u
    # bone lengths untouched
    np.testing.assert_allclose(
        np.linalg.norm(p[1:] - p[HAND_PARENTS[1:]], axis=-1),
        np.linalg.norm(model.rest_offsets[1:], axis=-1),
        rtol=1e-12,
    )


def _t_pose(side: str) -> np.ndarray:
    """A Y-up, palm-down Mixamo-like T-pose: right hand along −X, left along +X, index towards +Z."""
    sx = -1.0 if side == "right" else 1.0
    pos = np.zeros((21, 3))
    for f, z in enumerate((0.0, -0.2, -0.4, 0.2)):
        for j in range(4):
            pos[1 + 4 * f + j] = (sx * (1.0 + 0.3 * j), 0.0, z)
    for j in range(4):
        pos[17 + j] = (sx * (0.3 + 0.25 * j), -0.05, 0.3 + 0.2 * j)
    return pos


@pytest.mark.parametrize("side", ["left", "right"])
def test_palm_normal_points_up_for_palm_down_t_pose(side: str) -> None:
    pos = _t_pose(side)
    np.testing.assert_allclose(palm_normal(pos, side), [0.0, 1.0, 0.0], atol=1e-12)
    u = palm_forward(pos, side)
    np.testing.assert_allclose(u, [-1.0 if side == "right" else 1.0, 0.0, 0.0], atol=1e-12)
    # a perfectly planar, straight rig: the NaN guard keeps R finite
    off = pos - pos[HAND_PARENTS]
    assert np.all(np.isfinite(flattening(off, side)))


def test_planar_rig_flattening_is_finite_and_identity_where_already_flat() -> None:
    pos = _t_pose("right")
    pos[:, 1] = 0.0  # exactly planar
    bend = np.tile([0.0, 0.0, 1.0], (5, 1))
    model = HandModel.build(pos, bend, "right")
    assert np.all(np.isfinite(model.R))
    np.testing.assert_allclose(model.R, np.broadcast_to(np.eye(3), (21, 3, 3)), atol=1e-15)


def test_positive_bend_is_flexion() -> None:
    # s dorsal (hands.py builds it so): +bend about b moves the tip towards the palm side (−n)
    model = random_model(np.random.default_rng(11), "right")
    n = palm_normal(model.rest_pos, "right")
    q = np.array(EYE_Q)
    _, p0 = model.fk(local_from_tbs(q, model.R, model.M))
    q[0, 1] = euler_xyz(np.array(0.0), np.array(0.6), np.array(0.0))
    _, p1 = model.fk(local_from_tbs(q, model.R, model.M))
    assert (p1[4] - p0[4]) @ n < -0.05 * model.sigma
    # and the world TBS frame of the PIP is the flattened frame turned by Q (§2.7)
    g0, _ = model.fk(local_from_tbs(EYE_Q, model.R, model.M))
    g1, _ = model.fk(local_from_tbs(q, model.R, model.M))
    f0, f1 = tbs_world_frames(g0, model.M), tbs_world_frames(g1, model.M)
    np.testing.assert_allclose(f1[1], f0[1] @ q[0, 1], atol=1e-12)


def test_minimal_rotation_gotchas() -> None:
    a = np.array([1.0, 0.0, 0.0])
    np.testing.assert_array_equal(minimal_rotation(a, a), np.eye(3))
    r = minimal_rotation(a, -a, fallback_axis=np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(r @ a, -a, atol=1e-15)
    b = np.array([-0.6, 0.8, 0.0])  # > 90°: asin would fail, atan2 does not
    np.testing.assert_allclose(minimal_rotation(a, b) @ a, b, atol=1e-15)


def test_tbs_frames_batched_and_degenerate() -> None:
    model = random_model(np.random.default_rng(2))
    pos = np.stack([model.rest_pos, 2.0 * model.rest_pos])
    m = tbs_frames(pos, model.bend_axes)
    assert m.shape == (2, 20, 3, 3)
    np.testing.assert_allclose(m[0], m[1], atol=1e-13)
    with pytest.raises(DegenerateHandError):
        tbs_frames(model.rest_pos, np.zeros((5, 3)))
    flat = model.rest_pos.copy()
    flat[[9, 13]] = 0.0
    with pytest.raises(DegenerateHandError):
        palm_normal(flat, "right")


def test_conversions_with_batched_rig_data_match_the_fast_path() -> None:
    rng = np.random.default_rng(12)
    model = random_model(rng)
    loc = random_local(rng, (4,))
    fast = tbs_from_local(loc, model.R, model.M)
    r4 = np.broadcast_to(model.R, (4, 21, 3, 3))
    m4 = np.broadcast_to(model.M, (4, 20, 3, 3))
    np.testing.assert_allclose(tbs_from_local(loc, r4, m4), fast, atol=1e-14)
    np.testing.assert_allclose(
        local_from_tbs(fast, r4, m4), local_from_tbs(fast, model.R, model.M), atol=1e-14
    )
    one = tbs_from_local(loc[0], model.R, model.M)
    assert one.shape == (5, 3, 3, 3)
    np.testing.assert_allclose(one, fast[0], atol=1e-15)
