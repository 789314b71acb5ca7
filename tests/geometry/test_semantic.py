"""The semantic refinement (service.geometry.semantic): its normal equations against finite differences, the
solver climbing the real metric inside its bounds, and constrain_tbs with it."""

from __future__ import annotations

import numpy as np
import pytest

from service.geometry import metrics
from service.geometry.asm import asm, asm_features
from service.geometry.contact import pair_distances
from service.geometry.kinematics import hands_of, pose_from_angles
from service.geometry.refine import constrain_tbs
from service.geometry.semantic import (
    SemanticRefinement,
    _unit,
    asm_vectors,
    interpolate_keys,
    key_frames,
    normal_equations,
    optimise_asm,
    residuals,
)
from tests.geometry.hands import random_model

LOW, HIGH = metrics.PLAUSIBLE_LIMITS.bounds()
BENT = np.array([0.0, 0.5, 0.0])  # (twist, bend, splay) offset: curled hands


def random_angles(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.clip(rng.normal(0.0, 0.4, (n, 5, 3, 3)) + BENT, LOW, HIGH)


def source_asm(model, rng: np.random.Generator, n: int) -> np.ndarray:
    _, G, p = pose_from_angles(model, random_angles(rng, n))
    return asm_features(G, p, model.M)


def s_finger(model, ang: np.ndarray, src: np.ndarray) -> float:
    _, G, p = pose_from_angles(model, ang)
    a, b = asm_vectors(src), asm_vectors(asm_features(G, p, model.M))
    return metrics.s_finger(a[:, :, :20], b[:, :, :20])[1]


def test_asm_vectors_is_the_asm_in_frame_point_order() -> None:
    model = random_model(np.random.default_rng(1))
    _, G, p = pose_from_angles(model, np.random.default_rng(2).normal(0.0, 0.3, (3, 5, 3, 3)))
    D_F, D_P = asm(G, p, model.M)
    v = asm_vectors(asm_features(G, p, model.M))
    np.testing.assert_array_equal(v[:, :, :20], D_F)
    np.testing.assert_array_equal(v[:, :, 20:], D_P)


def test_normal_equations_match_finite_differences() -> None:
    rng = np.random.default_rng(0)
    model = random_model(rng)
    n = 3
    ang = rng.normal(0.0, 0.3, (n, 5, 3, 3))
    u_src = _unit(asm_vectors(source_asm(random_model(rng), rng, n)))[0]
    r, pose = residuals(model, ang, u_src)
    JtJ, Jtr = normal_equations(model, ang, pose, r)
    eps = 1e-6
    J = np.zeros((n, r[0].size, 45))
    for q in range(45):
        bumped = ang.reshape(n, 45).copy()
        bumped[:, q] += eps
        J[:, :, q] = ((residuals(model, bumped.reshape(ang.shape), u_src)[0] - r) / eps).reshape(n, -1)
    Jt = np.swapaxes(J, 1, 2)
    scale = np.abs(Jt @ J).max()
    np.testing.assert_allclose(JtJ, Jt @ J, atol=1e-4 * scale)  # float32 products
    np.testing.assert_allclose(
        Jtr, Jt @ r.reshape(n, -1, 1), atol=1e-4 * np.abs(Jt @ r.reshape(n, -1, 1)).max()
    )


def test_optimise_raises_s_finger_inside_the_bounds_and_reports_its_cost() -> None:
    rng = np.random.default_rng(3)
    src_model, dst = random_model(rng), random_model(rng)
    src = source_asm(src_model, rng, 8)
    start = np.clip(np.zeros((8, 5, 3, 3)), LOW, HIGH)
    ang, cost = optimise_asm(dst, start, src, (LOW, HIGH), iterations=6)
    assert np.all(ang >= LOW) and np.all(ang <= HIGH)
    before, after = s_finger(dst, start, src), s_finger(dst, ang, src)
    assert after > before + 0.01, (before, after)
    r, _ = residuals(dst, ang, _unit(asm_vectors(src))[0])
    np.testing.assert_allclose(cost, np.sum(r**2, axis=(1, 2, 3)))


def test_a_batch_of_two_hands_is_solved_as_each_hand_alone() -> None:
    rng = np.random.default_rng(7)
    hands = [random_model(rng), random_model(rng)]
    ang = random_angles(rng, 10)
    src = np.concatenate([source_asm(random_model(rng), rng, 5) for _ in hands])
    which = np.repeat([0, 1], 5)
    joint, joint_cost = optimise_asm(
        hands_of(hands, which), ang, src, (LOW, HIGH), 4, chunk=4
    )  # a mixed chunk
    for i, model in enumerate(hands):
        alone, cost = optimise_asm(model, ang[which == i], src[which == i], (LOW, HIGH), 4, chunk=4)
        np.testing.assert_allclose(joint[which == i], alone, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(joint_cost[which == i], cost, rtol=1e-9)


def test_constrain_tbs_with_semantics_beats_the_plain_clamp_and_needs_the_source_asm() -> None:
    rng = np.random.default_rng(4)
    src_model, dst = random_model(rng), random_model(rng)
    T = 6
    src_ang = random_angles(rng, T)
    Q_src = metrics.euler_to_tbs(src_ang[..., 0], src_ang[..., 1], src_ang[..., 2])
    _, G, p = pose_from_angles(src_model, src_ang)
    src = asm_features(G, p, src_model.M)
    d_src = pair_distances(p)
    kw = {"fps": 30.0, "contacts": None}
    plain = constrain_tbs(Q_src, dst, Q_src, d_src, **kw)
    refined = constrain_tbs(Q_src, dst, Q_src, d_src, semantics=SemanticRefinement(), source_asm=src, **kw)
    low, high = metrics.limit_bounds(metrics.PLAUSIBLE_LIMITS, allow=Q_src)
    ang = metrics.limit_angles(refined)
    assert np.all(ang >= low - 1e-9) and np.all(ang <= high + 1e-9)
    assert s_finger(dst, ang, src) > s_finger(dst, metrics.limit_angles(plain), src) + 0.003
    with pytest.raises(ValueError, match="source_asm"):
        constrain_tbs(Q_src, dst, Q_src, d_src, semantics=SemanticRefinement(), **kw)


def test_key_frames_every_tenth_of_a_second_and_around_every_jump_of_the_source() -> None:
    still = np.zeros((31, 5, 3, 3))
    np.testing.assert_array_equal(key_frames(still, 30.0, 10.0, 0.2), np.arange(0, 31, 3))
    np.testing.assert_array_equal(key_frames(still[:7], 5.0, 10.0, 0.2), np.arange(7))  # at 5 fps: all
    np.testing.assert_array_equal(key_frames(still[:1], 30.0, 10.0, 0.2), [0])
    jump = still.copy()
    jump[10:, 2, 1, 1] = 0.5  # a joint bends by 0.5 rad between frames 9 and 10
    np.testing.assert_array_equal(
        key_frames(jump, 30.0, 10.0, 0.2), [0, 3, 6, 9, 10, 12, 15, 18, 21, 24, 27, 30]
    )


def test_interpolate_keys_is_exact_at_the_keys_and_linear_between() -> None:
    keys = np.array([0, 3, 4, 8])
    values = np.array([[0.0], [3.0], [-1.0], [7.0]])
    out = interpolate_keys(keys, values, 9)
    np.testing.assert_allclose(out[:, 0], [0.0, 1.0, 2.0, 3.0, -1.0, 1.0, 3.0, 5.0, 7.0])


def test_constrain_tbs_solves_unrelated_poses_each_on_its_own() -> None:
    """A pose library at 30 fps: every frame jumps, so every frame is a key (no interpolation)."""
    rng = np.random.default_rng(8)
    src_model, dst = random_model(rng), random_model(rng)
    ang = random_angles(rng, 6)
    Q_src = metrics.euler_to_tbs(ang[..., 0], ang[..., 1], ang[..., 2])
    _, G, p = pose_from_angles(src_model, ang)
    src, d_src = asm_features(G, p, src_model.M), pair_distances(p)
    assert len(key_frames(ang, 30.0, 10.0, SemanticRefinement().same_pose)) == 6
    kw = {"fps": 30.0, "contacts": None, "source_asm": src}
    keyed = constrain_tbs(Q_src, dst, Q_src, d_src, semantics=SemanticRefinement(), **kw)
    every = constrain_tbs(Q_src, dst, Q_src, d_src, semantics=SemanticRefinement(key_fps=1e6), **kw)
    np.testing.assert_array_equal(keyed, every)
