"""Canonical wrist frame and the static input (§5.1, §10.2, §10.3)."""

from __future__ import annotations

import numpy as np
from hypothesis import given

from service.geometry.canonical import CANONICAL_MIRROR, canonical_frame, canonical_rest, static_input
from service.geometry.hand import HandModel
from service.geometry.mirror import reflection
from service.geometry.tbs import palm_forward, palm_normal

from .hands import canonical_right_hand, random_hand, random_rotation, seeds


@given(seeds)
def test_frame_is_u_n_and_their_cross(seed: int) -> None:
    rng = np.random.default_rng(seed)
    side = "left" if seed % 2 else "right"
    pos, _ = random_hand(rng, side)
    c = canonical_frame(pos, side)
    np.testing.assert_allclose(c.T @ c, np.eye(3), atol=1e-13)
    assert np.linalg.det(c) > 0
    np.testing.assert_allclose(c[:, 0], palm_forward(pos, side))
    np.testing.assert_allclose(c[:, 1], palm_normal(pos, side))


@given(seeds)
def test_static_input_ignores_armature_orientation_and_scale(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pos, bend = canonical_right_hand(rng)
    a = static_input(HandModel.build(pos, bend, "right"))
    w = random_rotation(rng)
    b = static_input(
        HandModel.build(rng.uniform(0.1, 50.0) * pos @ w.T + rng.normal(size=3), bend @ w.T, "right")
    )
    assert a.shape == (243,)
    np.testing.assert_allclose(b, a, atol=1e-12)


@given(seeds)
def test_mirrored_right_hand_built_as_left_gives_the_right_static_input(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pos, bend = random_hand(rng, "right")
    right = HandModel.build(pos, bend, "right")
    # any reflection: the body's sagittal mirror diag(−1, 1, 1), or a random plane, composed with a rotation
    p = np.diag([-1.0, 1.0, 1.0]) if seed % 2 else random_rotation(rng) @ reflection(rng.normal(size=3))
    left = HandModel.build(pos @ p.T, -(bend @ p.T), "left")
    np.testing.assert_allclose(static_input(left), static_input(right), atol=1e-12)
    # without the mirroring, the left canonical data are the right ones reflected by D = diag(1, 1, −1)
    off_l, m_l = canonical_rest(left, mirror_left=False)
    off_r, m_r = canonical_rest(right)
    np.testing.assert_allclose(off_l, off_r @ CANONICAL_MIRROR, atol=1e-12)
    np.testing.assert_allclose(m_l, CANONICAL_MIRROR @ m_r @ np.diag([1.0, -1.0, 1.0]), atol=1e-12)


def test_layout() -> None:
    rng = np.random.default_rng(7)
    pos, bend = random_hand(rng, "right")
    model = HandModel.build(pos, bend, "right")
    s = static_input(model)
    c = canonical_frame(model.rest_pos, "right")
    off = s[:63].reshape(21, 3)
    np.testing.assert_allclose(off[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(off[1]), 1.0)
    assert abs(off[1, 2]) < 1e-14  # the middle MCP lies in the (u, n) plane
    np.testing.assert_allclose(off[13], c.T @ model.rest_offsets[13] / model.sigma, rtol=0, atol=1e-13)
    k, row, col = 13, 2, 1
    # another product order may round differently: near zero, only an absolute tolerance holds
    np.testing.assert_allclose(
        s[63 + 9 * k + 3 * row + col], (c.T @ model.M[k])[row, col], rtol=1e-12, atol=1e-15
    )
