"""The torch kinematics inside the losses agree with service.geometry (the one reference implementation)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from models import motion  # noqa: E402
from models import torch_kinematics as tk  # noqa: E402
from models.procedural import generate_hand  # noqa: E402
from service.geometry import asm as gasm  # noqa: E402
from service.geometry import quat as gquat  # noqa: E402
from service.geometry import tbs as gtbs  # noqa: E402
from service.geometry.hand import HandModel  # noqa: E402

pytestmark = pytest.mark.torch
ATOL = 1e-6


@pytest.fixture(scope="module")
def hand() -> HandModel:
    h = generate_hand(7, side="right", unit="cm")
    return HandModel.build(h.rest_pos, h.bend_axes, "right")


@pytest.fixture(scope="module")
def poses() -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.stack([motion.random_pose(rng) for _ in range(6)])  # (6, 5, 3, 3)


def _t(x: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.array(x, dtype=np.float64))  # a writable copy


def test_local_from_tbs_and_fk_match_geometry(hand: HandModel, poses: np.ndarray) -> None:
    Q = motion.euler_to_matrix(poses)  # (6, 5, 3, 3, 3)
    L_np = gtbs.local_from_tbs(Q, hand.R, hand.M)
    L_t = tk.local_from_tbs(_t(Q), _t(hand.R), _t(hand.M))
    np.testing.assert_allclose(L_t.numpy(), L_np, atol=ATOL)
    G_np, p_np = hand.fk(L_np)
    G_t, p_t = tk.forward_kinematics(_t(hand.rest_offsets), L_t)
    np.testing.assert_allclose(G_t.numpy(), G_np, atol=ATOL)
    np.testing.assert_allclose(p_t.numpy() / hand.sigma, p_np / hand.sigma, atol=ATOL)
    Q_back = tk.tbs_from_local(L_t, _t(hand.R), _t(hand.M))
    np.testing.assert_allclose(Q_back.numpy(), gtbs.tbs_from_local(L_np, hand.R, hand.M), atol=ATOL)
    np.testing.assert_allclose(Q_back.numpy(), Q, atol=ATOL)


def test_asm_matches_geometry(hand: HandModel, poses: np.ndarray) -> None:
    L = gtbs.local_from_tbs(motion.euler_to_matrix(poses), hand.R, hand.M)
    G, p = hand.fk(L)
    D_F, D_P = gasm.asm(G, p, hand.M)
    tF, tP = tk.asm(_t(G), _t(p), _t(hand.M))
    np.testing.assert_allclose(tF.numpy(), D_F, atol=ATOL)
    np.testing.assert_allclose(tP.numpy(), D_P, atol=ATOL)
    np.testing.assert_allclose(tk.asm_flat(tF, tP).numpy(), gasm.asm_flat(D_F, D_P), atol=ATOL)
    np.testing.assert_allclose(tk.semantic_weights(tF).numpy(), gasm.semantic_weights(D_F), atol=ATOL)


def test_sixd_round_trip_matches_geometry(poses: np.ndarray) -> None:
    Q = motion.euler_to_matrix(poses)
    d6 = gquat.matrix_to_sixd(Q)
    np.testing.assert_allclose(tk.matrix_to_sixd(_t(Q)).numpy(), d6, atol=ATOL)
    noisy = d6 * np.array([1.3, 1.3, 1.3, 0.7, 0.7, 0.7]) + 0.05
    np.testing.assert_allclose(tk.sixd_to_matrix(_t(noisy)).numpy(), gquat.sixd_to_matrix(noisy), atol=ATOL)


def test_euler_uses_the_correct_asin() -> None:
    e = torch.tensor([[0.1, 1.2, -0.3]], dtype=torch.float64)  # bend 69° > 39.5°
    tw, be, sp = tk.tbs_euler(tk.euler_to_matrix(e))
    torch.testing.assert_close(torch.stack([tw, be, sp], -1), e)
    _, be_bug, _ = tk.tbs_euler(tk.euler_to_matrix(e), compat_asin_bug=True)
    assert float(be_bug) == pytest.approx(np.arcsin(2 / np.pi - 1e-7))


def test_generated_poses_respect_the_anatomical_limits(poses: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    clips = [motion.random_clip(rng, 3.0), motion.synergy_clip(rng, 3.0), motion.gesture_clip(rng, 3.0)]
    for clip in [poses, *clips]:
        Q = _t(motion.euler_to_matrix(clip))[None]  # (1, T, 5, 3, 3, 3)
        # only the small twist noise (≤ 4°, §11.3.1) and distal splay (≤ 2°) remain; no limit is broken
        assert float(tk.anatomical_loss(Q)) < 15 * ((4 * motion.D) ** 2 + (2 * motion.D) ** 2)


def test_anatomical_loss_matches_geometry() -> None:
    gmetrics = pytest.importorskip("service.geometry.metrics")

    rng = np.random.default_rng(3)
    e = rng.normal(0, 0.8, size=(4, 7, 5, 3, 3))  # far outside the limits too
    Q = motion.euler_to_matrix(e)
    want = gmetrics.anatomical_loss(Q)
    got = float(tk.anatomical_loss(_t(Q)))
    assert got == pytest.approx(want, rel=1e-9)
    tw, be, sp = tk.tbs_euler(_t(Q))
    np.testing.assert_allclose(np.stack([tw, be, sp], -1), np.stack(gmetrics.tbs_euler(Q), -1), atol=ATOL)
