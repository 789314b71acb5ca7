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


def _rotations(rng: np.random.Generator) -> np.ndarray:
    """(3, 6, 5, 3, 3, 3): rotations far outside the limits, fists flexed past 90° (where the other Euler
    solution is nearer the limits) and the generated motion's poses."""
    wild = rng.normal(0, 0.8, size=(6, 5, 3, 3))
    fists = rng.uniform([-0.1, 1.2, -0.2], [0.1, 2.3, 0.2], size=(6, 5, 3, 3))
    generated = np.stack([motion.random_pose(rng) for _ in range(6)])
    return motion.euler_to_matrix(np.stack([wild, fists, generated]))


def test_anatomical_loss_matches_geometry() -> None:
    gmetrics = pytest.importorskip("service.geometry.metrics")

    Q = _rotations(np.random.default_rng(3))
    for limits in (gmetrics.ANATOMICAL_LIMITS, gmetrics.CODE_LIMITS):
        want = gmetrics.anatomical_loss(Q, limits)
        got = float(tk.anatomical_loss(_t(Q), limits=limits))
        assert got == pytest.approx(want, rel=1e-9)
    want = gmetrics.anatomical_loss(Q, gmetrics.CODE_LIMITS, compat_asin_bug=True)
    assert float(tk.anatomical_loss(_t(Q), True, gmetrics.CODE_LIMITS)) == pytest.approx(want, rel=1e-6)
    tw, be, sp = tk.tbs_euler(_t(Q))
    np.testing.assert_allclose(np.stack([tw, be, sp], -1), np.stack(gmetrics.tbs_euler(Q), -1), atol=ATOL)


def test_limit_angles_match_geometry() -> None:
    """The torch decomposition picks the same Euler solution as service.geometry.metrics.limit_angles, joint
    by joint, and both solutions occur."""
    gmetrics = pytest.importorskip("service.geometry.metrics")

    Q = _rotations(np.random.default_rng(4))
    for limits in (gmetrics.ANATOMICAL_LIMITS, gmetrics.CODE_LIMITS, gmetrics.PLAUSIBLE_LIMITS):
        low, high = (_t(b) for b in limits.bounds())
        got = tk.limit_angles(_t(Q), low, high).numpy()
        np.testing.assert_allclose(got, gmetrics.limit_angles(Q, limits), atol=ATOL)
    flexed = np.abs(got[..., 1]) > np.pi / 2
    assert 0.1 < flexed.mean() < 0.9
    np.testing.assert_allclose(motion.euler_to_matrix(got), Q, atol=ATOL)


def test_a_fist_past_ninety_degrees_costs_no_anatomical_loss() -> None:
    """A 100° MCP, 110° PIP, 90° DIP fist: no loss (plain asin reads it as an 80° / 70° bend with twist and
    splay near ±π, a loss of about 2π² per joint); past the per-joint maxima the bend is punished, not a
    twist."""
    e = np.zeros((1, 1, 5, 3, 3))
    e[..., :4, :, 1] = np.deg2rad([100.0, 110.0, 90.0])
    Q = _t(motion.euler_to_matrix(e))
    loss = tk.anatomical_loss(Q)
    assert float(loss) < 1e-20
    tw, _, _ = tk.tbs_euler(Q)
    assert float(tw[..., :4, :2].abs().min()) > 3.0
    e[..., :4, :, 1] = np.deg2rad([105.0, 115.0, 95.0])
    past = float(tk.anatomical_loss(_t(motion.euler_to_matrix(e))))
    assert past == pytest.approx(4 * (2 * np.deg2rad(5.0) ** 2), rel=1e-6)  # MCP and DIP 5° past, PIP at 115°


def test_gesture_keyframes_survive_a_rig_round_trip(hand: HandModel) -> None:
    """Every gesture and contact-IK start keyframe is still inside the limits after §2.7 and back on a rig:
    no bend sits on the gimbal lock (exactly 90°), where rounding alone splits the angle into large twist
    and splay."""
    gmetrics = pytest.importorskip("service.geometry.metrics")

    keys = np.stack([*motion.GESTURES.values(), *motion.CONTACT_INIT.values()])
    Q = gtbs.tbs_from_local(gtbs.local_from_tbs(motion.euler_to_matrix(keys), hand.R, hand.M), hand.R, hand.M)
    assert not gmetrics.limit_violations(Q).any()
    np.testing.assert_allclose(gmetrics.limit_angles(Q, gmetrics.ANATOMICAL_LIMITS), keys, atol=1e-6)


def test_generated_motion_reaches_real_flexion() -> None:
    """MCP ≈ 100°, PIP ≈ 110°, DIP ≈ 90° and tight fists (§6.3: real fingers flex past π/2) occur in the
    generated motion, all inside the limits."""
    gmetrics = pytest.importorskip("service.geometry.metrics")

    rng = np.random.default_rng(2)
    random = np.stack([motion.random_pose(rng) for _ in range(300)])
    bends = np.rad2deg(random[:, :4, :, 1]).reshape(-1, 3).max(axis=0)
    assert bends[0] > 97.0 and bends[1] > 107.0 and bends[2] > 87.0
    fist = np.rad2deg(motion.GESTURES["fist_tight"][:4, :, 1])
    assert np.all(fist[:, 0] >= 99.0) and np.all(fist[:, 1] >= 109.0) and np.all(fist[:, 2] >= 87.0)
    clips = [motion.random_clip(rng, 20.0), motion.synergy_clip(rng, 20.0), motion.gesture_clip(rng, 20.0)]
    reached = np.rad2deg(np.concatenate(clips)[:, :4, :, 1]).reshape(-1, 3).max(axis=0)
    assert reached[0] > 95.0 and reached[1] > 105.0 and reached[2] > 85.0
    for clip in [random, *clips]:
        Q = motion.euler_to_matrix(clip)
        assert not gmetrics.limit_violations(Q).any()
        np.testing.assert_allclose(gmetrics.limit_angles(Q, gmetrics.ANATOMICAL_LIMITS), clip, atol=1e-9)


def test_real_curled_poses_are_kept_and_fitted_inside_the_limits() -> None:
    """Every godot-xr-hand pose, the deeply curled ones included, becomes a keyframe inside the limits whose
    joints lie within a few hundredths of σ of the real pose's; training takes GODOT_TRAIN_POSES only."""
    from models import data as mdata

    everything = mdata.real_pose_keyframes(None)
    assert len(everything) == 11
    grip = np.rad2deg(everything["godot:Grip"][:4, :, 1])
    assert grip[:, 0].max() > 90.0 and np.all(grip[:, 2] > 85.0)  # a fist, not a twisted open hand
    for pose in everything.values():
        assert np.all(pose >= motion.CLIP_LOW - 1e-12) and np.all(pose <= motion.CLIP_HIGH + 1e-12)
    assert set(mdata.gesture_library(True)) - set(motion.GESTURES) == {
        f"godot:{n}" for n in mdata.GODOT_TRAIN_POSES
    }
