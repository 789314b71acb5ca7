"""Hand order tables (§1.1) and HandModel.build (§2.2 step 10, §2.8, §4.2)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given

from service.geometry.conventions import DegenerateHandError, GeometryError, ShapeError
from service.geometry.hand import (
    FINGER_JOINTS,
    FINGERS,
    HAND_PARENTS,
    JOINT_NAMES,
    ROTATED,
    TIPS,
    HandModel,
    hand_index,
)

from .hands import random_hand, random_model, seeds


def test_tables_match_spec() -> None:
    assert FINGERS == ("middle", "ring", "pinky", "index", "thumb")
    np.testing.assert_array_equal(
        HAND_PARENTS, [-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19]
    )
    np.testing.assert_array_equal(FINGER_JOINTS, np.arange(1, 21).reshape(5, 4))
    np.testing.assert_array_equal(ROTATED, [1, 2, 3, 5, 6, 7, 9, 10, 11, 13, 14, 15, 17, 18, 19])
    np.testing.assert_array_equal(TIPS, [4, 8, 12, 16, 20])
    assert len(JOINT_NAMES) == 21 and JOINT_NAMES[0] == "wrist" and JOINT_NAMES[13] == "index1"
    assert hand_index(4, 3) == 20
    with pytest.raises(GeometryError):
        hand_index(5, 0)


@given(seeds)
def test_build_caches_consistent_quantities(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pos, bend = random_hand(rng)
    shift = rng.normal(size=3)
    model = HandModel.build(pos + shift, bend, "right")
    np.testing.assert_allclose(model.rest_pos, pos, atol=1e-12 * np.abs(pos).max())
    assert model.rest_offsets[0].tolist() == [0.0, 0.0, 0.0]
    assert model.sigma == pytest.approx(np.linalg.norm(pos[1] - pos[0]))
    m = model.M
    np.testing.assert_allclose(np.swapaxes(m, -1, -2) @ m, np.broadcast_to(np.eye(3), m.shape), atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-13)
    for f in range(5):
        for j in range(3):
            h = FINGER_JOINTS[f, j]
            bone = pos[h + 1] - pos[h]
            np.testing.assert_allclose(m[h - 1][:, 0], bone / np.linalg.norm(bone), atol=1e-12)
        np.testing.assert_allclose(m[FINGER_JOINTS[f, 3] - 1], m[FINGER_JOINTS[f, 2] - 1], atol=0)
        # one annotated bend per finger, orthogonalised per joint: all b_j lie in span(b, t_j)
        b = bend[f] / np.linalg.norm(bend[f])
        for j in range(4):
            t, bj = m[4 * f + j][:, 0], m[4 * f + j][:, 1]
            assert abs(np.dot(np.cross(b, t), bj)) < 1e-12
            assert np.dot(b, bj) > 0
    eye_r = model.R[[0, *TIPS]]
    np.testing.assert_allclose(eye_r, np.broadcast_to(np.eye(3), eye_r.shape), atol=0)
    np.testing.assert_allclose(model.bend_axes, m[FINGER_JOINTS[:, 2] - 1, :, 1])


def test_model_is_frozen_and_read_only() -> None:
    model = random_model(np.random.default_rng(3))
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.sigma = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        model.M[0, 0, 0] = 1.0
    assert model.skeleton().n_joints == 21


def test_build_rejects_bad_input() -> None:
    rng = np.random.default_rng(4)
    pos, bend = random_hand(rng)
    with pytest.raises(ShapeError):
        HandModel.build(pos[:20], bend, "right")
    with pytest.raises(GeometryError):
        HandModel.build(pos, bend, "up")
    bad = bend.copy()
    bad[1] = pos[7] - pos[6]  # ring bend axis along its DIP bone
    with pytest.raises(DegenerateHandError):
        HandModel.build(pos, bad, "right")
    dup = pos.copy()
    dup[3] = dup[2]
    with pytest.raises(DegenerateHandError):
        HandModel.build(dup, bend, "right")
    nan = pos.copy()
    nan[5, 0] = np.nan
    with pytest.raises(DegenerateHandError):
        HandModel.build(nan, bend, "right")
