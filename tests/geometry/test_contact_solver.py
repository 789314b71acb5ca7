"""The compiled contact solver (service.geometry.contact_solver) against the numpy contact objective
(service.geometry.contact_objective) it implements."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from service.geometry.contact import CONTACT_PAIRS, pair_distances
from service.geometry.contact_objective import contact_jacobian, contact_residuals
from service.geometry.contact_solver import LMSettings, solve_contacts
from service.geometry.kinematics import hands_of, pose_from_angles
from service.geometry.refine import ContactRefinement
from tests.geometry.hands import random_model
from tests.geometry.test_refine import BOUNDS, PINCH, open_pose, pinch_on, positions

NEAR = ContactRefinement().pair_near()
PAIRS = np.array(
    [*PINCH, CONTACT_PAIRS.index("tip:middle-tip:thumb"), CONTACT_PAIRS.index("tip:index-anchor:4")]
)


def problem(seed: int, frames: int = 6) -> tuple[list, np.ndarray, np.ndarray, np.ndarray]:
    """Two hands of other proportions, frames alternating between them: (models, hand, start, d_src)."""
    rng = np.random.default_rng(seed)
    source, targets = random_model(rng), [random_model(rng), random_model(rng)]
    pinch = np.concatenate([pinch_on(source), open_pose(frames - 3)])
    d_src = pair_distances(positions(source, pinch), source.sigma)[:, PAIRS]
    start = pinch + rng.normal(scale=0.05, size=pinch.shape)
    return targets, np.arange(frames) % 2, np.clip(start, *BOUNDS), d_src


def cost(models, hand, ang, ang0, d_src, prior: float) -> np.ndarray:
    """The objective in numpy: the squared pull/push residuals of the pairs, plus the prior."""
    model = hands_of(models, hand)
    r, _ = contact_residuals(
        pair_distances(pose_from_angles(model, ang)[2], model.sigma)[:, PAIRS], d_src, NEAR[PAIRS]
    )
    out: np.ndarray = np.sum(r**2, axis=(1, 2)) + prior * np.sum((ang - ang0) ** 2, axis=(1, 2, 3))
    return out


def settings(iterations: int) -> LMSettings:
    s = ContactRefinement()
    return LMSettings(iterations, s.prior, s.damping, converged=0.0, relative=0.0)


def numpy_lm(models, hand, start, bounds, d_src, s: LMSettings) -> np.ndarray:
    """Levenberg–Marquardt on the numpy objective, every frame for ``s.iterations`` steps (the prior at the
    start), the damping ÷ 3 after an accepted step and × 10 after a rejected one."""
    model = hands_of(models, hand)
    ang, lam = start.copy(), np.full(len(start), s.damping)
    for _ in range(s.iterations):
        _, J, res = contact_jacobian(model, (ang, *pose_from_angles(model, ang)), d_src, NEAR[PAIRS], PAIRS)
        Jt = np.swapaxes(J, 1, 2)
        g = Jt @ res[..., None] + s.prior * (ang - start).reshape(-1, 45, 1)
        step = -np.linalg.solve(Jt @ J + (s.prior + lam)[:, None, None] * np.eye(45), g)
        cand = np.clip(ang + step.reshape(ang.shape), *bounds)
        better = cost(models, hand, cand, start, d_src, s.prior) < cost(
            models, hand, ang, start, d_src, s.prior
        )
        ang[better] = cand[better]
        lam = np.where(better, lam / 3.0, lam * 10.0)
    return ang


@pytest.mark.parametrize(("seed", "iterations"), [(0, 1), (1, 1), (0, 4), (1, 4)])
def test_the_steps_are_the_damped_gauss_newton_steps_of_the_numpy_objective(
    seed: int, iterations: int
) -> None:
    models, hand, start, d_src = problem(seed)
    bounds = tuple(np.broadcast_to(b, start.shape) for b in BOUNDS)
    s = settings(iterations)
    solved = solve_contacts(models, hand, start, start, bounds, d_src, PAIRS, NEAR[PAIRS], s)
    want = numpy_lm(models, hand, start, bounds, d_src, s)
    assert np.any(want != start)
    np.testing.assert_allclose(solved, want, atol=1e-10)


def test_the_solve_lowers_every_frames_cost_inside_the_bounds_frame_by_frame() -> None:
    models, hand, start, d_src = problem(2, frames=8)
    ang0 = np.clip(start + 0.02, *BOUNDS)
    lo, hi = (np.broadcast_to(b, start.shape) for b in BOUNDS)
    s = settings(16)
    solved = solve_contacts(models, hand, start, ang0, (lo, hi), d_src, PAIRS, NEAR[PAIRS], s)
    before, after = (cost(models, hand, a, ang0, d_src, s.prior) for a in (start, solved))
    assert np.all(after <= before) and np.all(after[:3] < 0.5 * before[:3])  # the pinches gain most
    assert np.all(solved >= lo) and np.all(solved <= hi)
    for i in range(len(start)):  # each frame is its own problem: alone it solves the same
        one = solve_contacts(
            models,
            hand[i : i + 1],
            start[i : i + 1],
            ang0[i : i + 1],
            (lo[i : i + 1], hi[i : i + 1]),
            d_src[i : i + 1],
            PAIRS,
            NEAR[PAIRS],
            s,
        )
        np.testing.assert_array_equal(one[0], solved[i])


def test_more_pairs_than_there_are_is_refused() -> None:
    models, hand, start, _ = problem(0)
    pairs = np.arange(116) % 115
    with pytest.raises(ValueError, match="at most 115 pairs"):
        solve_contacts(
            models, hand, start, start, BOUNDS, np.zeros((6, 116)), pairs, NEAR[pairs], settings(1)
        )


def test_concurrent_solves_in_threads_match_the_sequential_ones() -> None:
    """The kernel runs without the GIL (the pipeline's pair threads): its scratch space is per thread."""
    problems = [problem(seed, frames=40) for seed in (3, 4)]
    bounds = tuple(np.broadcast_to(b, (40, 5, 3, 3)) for b in BOUNDS)

    def solve(p: tuple) -> np.ndarray:
        models, hand, start, d_src = p
        return solve_contacts(models, hand, start, start, bounds, d_src, PAIRS, NEAR[PAIRS], settings(16))

    sequential = [solve(p) for p in problems]
    with ThreadPoolExecutor(max_workers=2) as pool:
        for _ in range(20):
            for got, want in zip(pool.map(solve, problems), sequential, strict=True):
                np.testing.assert_array_equal(got, want)
