"""Left ↔ right mirroring (§10.3): the ASM's bend component flips and Q_tbs maps by conjugation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from service.geometry.asm import asm_flat, asm_from_local
from service.geometry.conventions import ShapeError
from service.geometry.hand import HandModel
from service.geometry.metrics import tbs_euler
from service.geometry.mirror import (
    MIRROR_TBS,
    mirror_asm,
    mirror_asm_flat,
    mirror_local,
    mirror_points,
    mirror_tbs,
    reflection,
)
from service.geometry.tbs import local_from_tbs, tbs_from_local

from .hands import random_hand, random_pose, random_rotation, random_tbs, seeds


def _pair(rng: np.random.Generator, seed: int) -> tuple[HandModel, HandModel, np.ndarray]:
    pos, bend = random_hand(rng, "right", planar=seed % 5 == 0)
    p = np.diag([-1.0, 1.0, 1.0]) if seed % 2 else random_rotation(rng) @ reflection(rng.normal(size=3))
    right = HandModel.build(pos, bend, "right")
    left = HandModel.build(mirror_points(pos, p), -mirror_points(bend, p), "left")
    return right, left, p


@given(seeds)
def test_left_asm_is_right_asm_with_bend_negated(seed: int) -> None:
    rng = np.random.default_rng(seed)
    right, left, p = _pair(rng, seed)
    np.testing.assert_allclose(left.R, mirror_local(right.R, p), atol=1e-12)
    loc_r = random_pose(rng, right, (4,))
    loc_l = mirror_local(loc_r, p)
    d_f, d_p = asm_from_local(loc_r, right)
    e_f, e_p = asm_from_local(loc_l, left)
    m_f, m_p = mirror_asm(d_f, d_p)
    np.testing.assert_allclose(e_f, m_f, atol=1e-12)
    np.testing.assert_allclose(e_p, m_p, atol=1e-12)
    np.testing.assert_allclose(asm_flat(e_f, e_p), mirror_asm_flat(asm_flat(d_f, d_p)), atol=1e-12)


@given(seeds)
def test_tbs_maps_by_conjugation(seed: int) -> None:
    rng = np.random.default_rng(seed)
    right, left, p = _pair(rng, seed)
    loc_r = random_pose(rng, right, (3,))
    q_r = tbs_from_local(loc_r, right.R, right.M)
    q_l = tbs_from_local(mirror_local(loc_r, p), left.R, left.M)
    np.testing.assert_allclose(q_l, mirror_tbs(q_r), atol=1e-12)
    q = random_tbs(rng, (3,))
    np.testing.assert_allclose(
        local_from_tbs(mirror_tbs(q), left.R, left.M),
        mirror_local(local_from_tbs(q, right.R, right.M), p),
        atol=1e-12,
    )


def test_mirror_tbs_flips_twist_and_splay() -> None:
    q = random_tbs(np.random.default_rng(0), (10,))
    tw, bd, sp = tbs_euler(q)
    tw2, bd2, sp2 = tbs_euler(mirror_tbs(q))
    np.testing.assert_allclose(tw2, -tw, atol=1e-13)
    np.testing.assert_allclose(bd2, bd, atol=1e-13)
    np.testing.assert_allclose(sp2, -sp, atol=1e-13)
    np.testing.assert_allclose(mirror_tbs(mirror_tbs(q)), q, atol=0)
    np.testing.assert_allclose(mirror_tbs(q), MIRROR_TBS @ q @ MIRROR_TBS, atol=0)


def test_mirror_asm_flat_axis_and_errors() -> None:
    x = np.random.default_rng(1).normal(size=(2, 1740, 5))
    y = mirror_asm_flat(x, axis=1)
    np.testing.assert_array_equal(y[:, 1::3], -x[:, 1::3])
    np.testing.assert_array_equal(y[:, 0::3], x[:, 0::3])
    np.testing.assert_array_equal(mirror_asm_flat(y, axis=1), x)
    with pytest.raises(ShapeError):
        mirror_asm_flat(x)
