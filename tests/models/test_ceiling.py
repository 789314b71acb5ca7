"""models.ceiling: the analytic Jacobian of the ASM directions, and the solver climbing the real metric."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")  # models.data → models.motion uses torch

from models import ceiling
from models import data as mdata
from service.geometry import metrics
from service.geometry.asm import asm, asm_features
from service.geometry.refine import _pose

pytestmark = pytest.mark.torch


@pytest.fixture(scope="module")
def hands() -> list[mdata.Rig]:
    return mdata.procedural_rigs("val", 2)


def _source(model: object, rng: np.random.Generator, n: int) -> np.ndarray:
    _, G, p = _pose(model, rng.normal(0.0, 0.3, (n, 5, 3, 3)))  # type: ignore[arg-type]
    return asm_features(G, p, model.M)  # type: ignore[attr-defined]


def test_asm_vectors_is_the_asm_in_frame_point_order(hands: list[mdata.Rig]) -> None:
    model = hands[0].model
    _, G, p = _pose(model, np.random.default_rng(1).normal(0.0, 0.3, (3, 5, 3, 3)))
    D_F, D_P = asm(G, p, model.M)
    v = ceiling.asm_vectors(asm_features(G, p, model.M))
    np.testing.assert_array_equal(v[:, :, :20], D_F)
    np.testing.assert_array_equal(v[:, :, 20:], D_P)


def test_jacobian_matches_finite_differences(hands: list[mdata.Rig]) -> None:
    model = hands[0].model
    rng = np.random.default_rng(0)
    n = 3
    ang = rng.normal(0.0, 0.3, (n, 5, 3, 3))
    u_src = ceiling._unit(ceiling.asm_vectors(_source(model, rng, n)))[0]
    r, pose = ceiling.residuals(model, ang, u_src)
    J = ceiling.jacobian(model, ang, pose)  # (n, 45, 29, 20, 3): (q, m, k, c)
    eps = 1e-6
    for q in range(45):
        bumped = ang.reshape(n, 45).copy()
        bumped[:, q] += eps
        fd = (ceiling.residuals(model, bumped.reshape(ang.shape), u_src)[0] - r) / eps  # (n, 20, 29, 3)
        np.testing.assert_allclose(J[:, q], np.swapaxes(fd, 1, 2), atol=1e-4 * max(1.0, np.abs(fd).max()))


def test_optimise_raises_s_finger_and_stays_inside_the_bounds(hands: list[mdata.Rig]) -> None:
    src, dst = hands
    rng = np.random.default_rng(2)
    src_flat = _source(src.model, rng, 8)
    low, high = metrics.PLAUSIBLE_LIMITS.bounds()
    bounds = (np.broadcast_to(low, (8, 5, 3, 3)), np.broadcast_to(high, (8, 5, 3, 3)))
    start = np.clip(np.zeros((8, 5, 3, 3)), *bounds)
    ang, cost = ceiling.optimise(dst.model, start, src_flat, bounds, iterations=6)
    assert np.all(ang >= bounds[0]) and np.all(ang <= bounds[1])

    def s_finger(a: np.ndarray) -> float:
        _, G, p = _pose(dst.model, a)
        D_src, D_dst = ceiling.asm_vectors(src_flat), ceiling.asm_vectors(asm_features(G, p, dst.model.M))
        return metrics.s_finger(D_src[:, :, :20], D_dst[:, :, :20])[1]

    before, after = s_finger(start), s_finger(ang)
    assert after > before + 0.01, (before, after)
    u_src = ceiling._unit(ceiling.asm_vectors(src_flat))[0]
    r, _ = ceiling.residuals(dst.model, ang, u_src)
    np.testing.assert_allclose(cost, np.sum(r**2, axis=(1, 2, 3)))
