"""Metrics (§7) and the anatomical Euler decomposition and limits (§6.3)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from service.geometry.asm import asm_from_local
from service.geometry.metrics import (
    ANATOMICAL_LIMITS,
    CODE_LIMITS,
    PLAUSIBLE_LIMITS,
    AnatomicalLimits,
    anatomical_loss,
    clamp_to_limits,
    cosine_similarity,
    euler_to_tbs,
    limit_angles,
    limit_excess,
    limit_violations,
    mse_positions,
    s_finger,
    s_palm,
    tbs_euler,
    violation_rate,
)

from .hands import euler_xyz, random_model, random_pose, random_rotation, seeds


@given(seeds)
def test_scores_of_a_motion_against_itself(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng)
    d_f, d_p = asm_from_local(random_pose(rng, model, (5,)), model)
    code, offdiag = s_finger(d_f, d_f)
    assert code == pytest.approx(0.95, abs=1e-12)
    assert offdiag == pytest.approx(1.0, abs=1e-12)
    assert s_palm(d_p, d_p) == pytest.approx(1.0, abs=1e-12)
    assert s_finger(d_f, -d_f)[1] == pytest.approx(-1.0, abs=1e-12)


def test_cosine_of_zero_vector_is_zero_and_mse() -> None:
    assert cosine_similarity(np.zeros(3), np.ones(3)) == 0.0
    a = np.zeros((2, 21, 3))
    b = a.copy()
    b[:, 5] = (3.0, 4.0, 0.0)
    assert mse_positions(a, b) == pytest.approx(25.0 / 21.0)
    assert mse_positions(a, a) == 0.0


@given(seeds)
def test_euler_xyz_round_trip(seed: int) -> None:
    rng = np.random.default_rng(seed)
    tw = rng.uniform(-np.pi, np.pi, 50)
    bd = rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, 50)
    sp = rng.uniform(-np.pi, np.pi, 50)
    got = tbs_euler(euler_xyz(tw, bd, sp))
    np.testing.assert_allclose(np.stack(got), np.stack([tw, bd, sp]), atol=1e-9)


def test_compat_asin_bug_saturates_bend() -> None:
    q = euler_xyz(np.array([0.0, 0.0]), np.array([1.0, -1.2]), np.array([0.0, 0.0]))
    _, bend, _ = tbs_euler(q)
    np.testing.assert_allclose(bend, [1.0, -1.2], atol=1e-12)
    _, bend_bug, _ = tbs_euler(q, compat_asin_bug=True)
    np.testing.assert_allclose(bend_bug, [np.arcsin(2 / np.pi - 1e-7), -1.2], atol=1e-12)
    assert bend_bug[0] == pytest.approx(0.690, abs=1e-3)


def _loss_reference(q: np.ndarray) -> float:
    """§6.3 table, term by term."""
    tw, bd, sp = tbs_euler(q)  # (..., 5, 3)
    relu = lambda x: np.maximum(x, 0.0)  # noqa: E731
    total = (tw**2).sum((-2, -1))
    total += (sp[..., :, 1:] ** 2).sum((-2, -1))
    total += (relu(np.abs(sp[..., :4, 0]) - np.pi / 6) ** 2).sum(-1)
    total += relu(np.abs(sp[..., 4, 0]) - np.pi / 3) ** 2
    total += (np.minimum(bd[..., :, 1:], 0.0) ** 2).sum((-2, -1))
    total += (np.maximum(bd - np.pi / 2, 0.0) ** 2).sum((-2, -1))
    total += (np.minimum(bd[..., :4, 0] + np.pi / 18, 0.0) ** 2).sum(-1)
    total += np.minimum(bd[..., 4, 0] + np.pi / 3, 0.0) ** 2
    return float(total.mean())


@given(seeds)
def test_anatomical_loss_matches_spec_table(seed: int) -> None:
    rng = np.random.default_rng(seed)
    shape = (7, 5, 3)
    q = euler_xyz(
        rng.uniform(-0.5, 0.5, shape), rng.uniform(-1.2, 1.55, shape), rng.uniform(-1.3, 1.3, shape)
    )
    assert anatomical_loss(q, CODE_LIMITS) == pytest.approx(_loss_reference(q), rel=1e-12, abs=1e-15)
    # no bend reaches 90° here, where the per-joint maxima differ from the code's: the same loss
    assert anatomical_loss(q) == pytest.approx(_loss_reference(q), rel=1e-12, abs=1e-15)


def test_limits_and_violations() -> None:
    eye = np.broadcast_to(np.eye(3), (2, 5, 3, 3, 3))
    assert not limit_violations(eye).any()
    assert violation_rate(eye) == 0.0
    shape = (2, 5, 3)
    bd = np.zeros(shape)
    bd[0, 0, 0] = -0.5  # middle MCP hyper-extended by 0.5 rad (allowed: π/18)
    bd[1, 4, 0] = -0.5  # thumb CMC: allowed down to −π/3
    sp = np.zeros(shape)
    sp[1, 3, 1] = 0.2  # index PIP splay: allowed 0
    q = euler_xyz(np.zeros(shape), bd, sp)
    e = limit_excess(q)
    assert e[0, 0, 0, 1] == pytest.approx(0.5 - np.pi / 18)
    assert e[1, 4, 0, 1] == 0.0
    assert e[1, 3, 1, 2] == pytest.approx(0.2)
    v = limit_violations(q)
    assert v.sum() == 2 and v[0, 0, 0] and v[1, 3, 1]
    assert violation_rate(q) == pytest.approx(2 / 30)
    assert not limit_violations(q, tolerance=0.6).any()
    paper = AnatomicalLimits(mcp_bend_min=0.0, thumb_cmc_bend_min=0.0, mcp_splay_max=np.pi / 18)
    assert limit_violations(q, paper).sum() == 3
    assert CODE_LIMITS.bounds()[0].shape == (5, 3, 3)


def test_euler_to_tbs_inverts_tbs_euler() -> None:
    rng = np.random.default_rng(5)
    ang = rng.uniform([-3.0, -1.5, -3.0], [3.0, 1.5, 3.0], (200, 3))
    q = euler_to_tbs(ang[:, 0], ang[:, 1], ang[:, 2])
    np.testing.assert_allclose(q, euler_xyz(ang[:, 0], ang[:, 1], ang[:, 2]), atol=1e-12)
    np.testing.assert_allclose(np.stack(tbs_euler(q), axis=-1), ang, atol=1e-9)


def _limit_angles_numpy(Q: np.ndarray, limits: AnatomicalLimits) -> np.ndarray:
    """The array form ``limit_angles`` had before the kernel: the reference."""
    low, high = limits.bounds()
    ang = np.stack(tbs_euler(Q), axis=-1)
    alt = np.stack(
        [
            ang[..., 0] - np.pi * np.sign(ang[..., 0]),
            np.pi * np.where(ang[..., 1] < 0, -1.0, 1.0) - ang[..., 1],
            ang[..., 2] - np.pi * np.sign(ang[..., 2]),
        ],
        axis=-1,
    )
    excess = np.sum(np.maximum(ang - high, 0) + np.maximum(low - ang, 0), axis=-1)
    alt_excess = np.sum(np.maximum(alt - high, 0) + np.maximum(low - alt, 0), axis=-1)
    return np.where((alt_excess < excess)[..., None], alt, ang)


def test_limit_angles_equals_the_array_form() -> None:
    """Random rotations (half of them past 90° of flexion, where the other Euler solution wins), exact
    zeros and a gimbal-locked bend: the kernel picks the same solution as the array form, to 1 ulp."""
    rng = np.random.default_rng(8)
    Q = random_rotation(rng, (40, 5, 3))
    fists = euler_xyz(*(rng.uniform(lo, hi, (40, 5, 3)) for lo, hi in ((-0.3, 0.3), (1.2, 2.4), (-0.3, 0.3))))
    zeros = np.zeros((1, 5, 3))
    locked = euler_xyz(zeros + 0.1, zeros + np.pi / 2, zeros + 0.2)  # bend at the gimbal lock
    Q = np.concatenate([Q, fists, euler_xyz(zeros, zeros, zeros), locked])
    for limits in (PLAUSIBLE_LIMITS, CODE_LIMITS):
        got, ref = limit_angles(Q, limits), _limit_angles_numpy(Q, limits)
        assert got.shape == (len(Q), 5, 3, 3)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
    chose_alt = np.abs(limit_angles(fists)[..., 1]) > np.pi / 2
    assert 0.2 < chose_alt.mean() < 1.0  # both solutions occur
    np.testing.assert_allclose(euler_to_tbs(*np.moveaxis(limit_angles(Q), -1, 0)), Q, atol=1e-9)


def test_clamp_to_limits_removes_every_violation_and_keeps_plausible_poses() -> None:
    rng = np.random.default_rng(6)
    wild = euler_xyz(*(rng.uniform(-1.2, 1.2, (50, 5, 3)) for _ in range(3)))  # (50, 5, 3, 3, 3)
    assert limit_violations(wild).any()
    clamped = clamp_to_limits(wild)
    assert not limit_violations(clamped).any()
    np.testing.assert_allclose(clamp_to_limits(clamped), clamped, atol=1e-9)  # idempotent
    low, high = PLAUSIBLE_LIMITS.bounds()
    inside = euler_xyz(*(rng.uniform(low[..., c], high[..., c], (50, 5, 3)) for c in range(3)))
    np.testing.assert_allclose(clamp_to_limits(inside), inside, atol=1e-9)


def test_clamp_keeps_a_fist_beyond_ninety_degrees_a_flexion() -> None:
    """A 100° hinge flexion decomposes with twist and splay near ±π; the clamp must not twist it."""
    fist = np.broadcast_to(euler_xyz(np.zeros(()), np.deg2rad(np.array(100.0)), np.zeros(())), (5, 3, 3, 3))
    clamped = clamp_to_limits(fist)
    np.testing.assert_allclose(
        clamped,
        euler_xyz(np.zeros(()), np.full((), PLAUSIBLE_LIMITS.bend_max), np.zeros(())) + 0 * fist,
        atol=1e-9,
    )


def _flexed(mcp: float, pip: float, dip: float, twist: float = 0.0) -> np.ndarray:
    """``(5, 3, 3, 3)``: every long finger's MCP, PIP and DIP bent by the given degrees (with ``twist``
    degrees of twist everywhere), the thumb at rest."""
    bend = np.zeros((5, 3))
    bend[:4] = np.deg2rad([mcp, pip, dip])
    return euler_xyz(np.full((5, 3), np.deg2rad(twist)), bend, np.zeros((5, 3)))


def test_a_fist_past_ninety_degrees_is_a_flexion_not_a_violation() -> None:
    """A 100° MCP, 110° PIP and 90° DIP (a fist, §6.3's human ranges) reads as 100° / 110° / 90° bends in
    the Euler solution nearer the limits, not as bends below 90° with twist and splay near ±π, and
    violates nothing; the plain decomposition would call every MCP and PIP a twist violation."""
    fist = _flexed(100.0, 110.0, 90.0, twist=2.0)
    tw, _, sp = tbs_euler(fist)
    assert np.all(np.abs(tw[:4, :2]) > 3.0) and np.all(np.abs(sp[:4, :2]) > 3.0)  # the plain reading
    assert not limit_violations(fist).any()
    assert violation_rate(fist[None]) == 0.0
    excess = limit_excess(fist)
    np.testing.assert_allclose(excess[..., 1:], 0.0, atol=1e-12)  # bends and splays inside the limits
    np.testing.assert_allclose(excess[..., 0], np.deg2rad(2.0), atol=1e-12)  # only the 2° of twist
    assert anatomical_loss(fist) == pytest.approx(15 * np.deg2rad(2.0) ** 2)
    # the code's π/2 cap calls the 100° MCPs and 110° PIPs bend violations (not twist ones) ...
    code = limit_excess(fist, CODE_LIMITS)
    np.testing.assert_allclose(code[:4, :2, 1], np.deg2rad([[10.0, 20.0]] * 4), atol=1e-9)
    np.testing.assert_allclose(code[:4, :2, 0], np.deg2rad(2.0), atol=1e-12)
    assert limit_violations(fist, CODE_LIMITS)[:4, :2].all()
    # ... and past the anatomical maxima a flexion is a violation again, of the bend
    too_far = limit_excess(_flexed(110.0, 125.0, 100.0))
    np.testing.assert_allclose(too_far[:4, :, 1], np.deg2rad([[10.0, 10.0, 10.0]] * 4), atol=1e-9)
    assert np.all(too_far[..., 0] < 1e-9) and np.all(too_far[..., 2] < 1e-9)


def test_per_joint_bend_maxima() -> None:
    low, high = ANATOMICAL_LIMITS.bounds()
    np.testing.assert_allclose(np.rad2deg(high[:4, :, 1]), [[100.0, 115.0, 90.0]] * 4)
    np.testing.assert_allclose(high[4, :, 1], np.pi / 2)  # the thumb keeps the code's cap
    code_low, code_high = CODE_LIMITS.bounds()
    np.testing.assert_array_equal(low, code_low)
    np.testing.assert_array_equal(np.delete(high, 1, axis=-1), np.delete(code_high, 1, axis=-1))
    assert np.all(code_high[..., 1] == np.pi / 2)
    own = AnatomicalLimits(bend_max=1.0, pip_bend_max=2.0)
    high = own.bounds()[1]
    assert high[0, 1, 1] == 2.0 and high[0, 2, 1] == 1.0 and high[4, 1, 1] == 1.0
