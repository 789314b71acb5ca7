"""Copy and TBS Copy (§7.3)."""

from __future__ import annotations

import numpy as np
from hypothesis import given

from service.geometry.baselines import copy_retarget, tbs_copy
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
