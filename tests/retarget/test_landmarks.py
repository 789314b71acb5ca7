"""Tracked landmarks as a source (service.retarget.landmarks): layouts, invariance, lost frames, the side
check, jitter, and the pipeline on the synthetic rig with the shipped model."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from service.geometry.baselines import swing
from service.geometry.conventions import normalize
from service.geometry.hand import HAND_PARENTS
from service.geometry.quat import axis_angle_to_quat, quat_to_matrix
from service.inference import AsrnModel
from service.retarget import RetargetInputError, retarget
from service.retarget.landmarks import (
    LAYOUTS,
    about_nearest,
    hand_local_from_positions,
    landmark_source,
    palm_frames,
)
from service.retarget.nodes import hand_local_rotations
from tests.conftest import REPO
from tests.retarget.landmark_support import (
    godot_hand_positions,
    iwer_positions,
    similarity,
    to_layout,
)
from tests.retarget.test_fixture_rigs import record

QUATERNIUS = "quaternius-superhero-male/Superhero_Male_FullBody.glb"


@cache
def model() -> AsrnModel:
    return AsrnModel(REPO / "models" / "asrn.onnx")


@cache
def godot(side: str = "left") -> np.ndarray:
    """The godot-xr poses of one side as MediaPipe-21 landmarks, one frame each (rig units: metres)."""
    return to_layout(godot_hand_positions(side))


def held(side: str = "left", hold: int = 6) -> np.ndarray:
    """The same poses, each held for ``hold`` frames (what a tracker would see of a pose sequence)."""
    return np.repeat(godot(side), hold, axis=0)


def _max_dq(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float:
    """The largest component difference of two rotation sets, each quaternion's sign ignored."""
    assert a.keys() == b.keys()
    return max(float(np.minimum(abs(a[n] - b[n]), abs(a[n] + b[n])).max()) for n in a)


def test_both_layouts_give_the_same_motion() -> None:
    mediapipe = landmark_source("mediapipe-21", "left", 30.0, godot())
    webxr = landmark_source("webxr-25", "left", 30.0, to_layout(godot_hand_positions("left"), "webxr-25"))
    assert _max_dq(mediapipe.motion.rotations, webxr.motion.rotations) < 1e-12
    assert LAYOUTS["mediapipe-21"].tolist()[:5] == [0, 9, 10, 11, 12]  # wrist, then the middle finger


def test_each_bone_points_where_the_landmarks_bone_does() -> None:
    """The synthetic hand posed with its motion has the landmarks' bone directions in the palm frame."""
    pos = godot()[:, LAYOUTS["mediapipe-21"]]
    source = landmark_source("mediapipe-21", "left", 30.0, godot(), smoothing=False)
    rig = source.rig
    hand = rig.hands["left"]
    rotations = {rig.node_index[n]: q for n, q in source.motion.rotations.items()}
    L = hand_local_rotations(rig.tree, hand.nodes, rotations, source.motion.frames)
    posed = source.model.fk(L)[1]
    F, sigma, _ = palm_frames(pos)
    local = np.einsum("tjc,tcd->tjd", pos - pos[:, :1], F) / sigma[:, None, None]
    child = np.arange(1, 21)
    want = normalize(local[:, child] - local[:, HAND_PARENTS[child]])
    have = normalize(posed[:, child] - posed[:, HAND_PARENTS[child]])
    np.testing.assert_allclose(have, want, atol=1e-9)


@pytest.mark.parametrize("per_frame", [False, True])
@pytest.mark.parametrize("mode", ["tbs_copy", "direction_copy", "asrn"])
def test_the_same_hand_moved_turned_or_scaled_gives_the_same_rotations(mode: str, per_frame: bool) -> None:
    rng = np.random.default_rng(7)
    x = held()
    target = record(QUATERNIUS)
    results = []
    for positions in (x, similarity(rng, x, per_frame)):
        source = landmark_source("mediapipe-21", "left", 30.0, positions)
        results.append(retarget(source.rig, target, source.motion, mode=mode, model=model()))
    assert _max_dq(results[0].rotations, results[1].rotations) < 1e-6


def test_lost_frames_are_bridged_and_listed() -> None:
    x = held(hold=4)
    lost = x.copy()
    lost[[5, 6, 13]] = np.nan
    source = landmark_source("mediapipe-21", "left", 30.0, lost)
    assert source.motion.frames == len(x)
    assert any("3 frame(s) without landmarks" in w and "5, 6, 13" in w for w in source.warnings)
    for q in source.motion.rotations.values():
        assert np.all(np.isfinite(q))


def test_a_clip_with_more_than_half_its_frames_lost_is_refused() -> None:
    x = godot()[:3].copy()
    x[[0, 2]] = np.nan
    with pytest.raises(RetargetInputError, match="2 of 3 frames have no landmarks"):
        landmark_source("mediapipe-21", "left", 30.0, x)


def test_a_palm_without_extent_is_named() -> None:
    x = godot()[:3].copy()
    x[1] = 0.0  # a tracker that reports zeros instead of null
    with pytest.raises(RetargetInputError, match=r"positions\[1\].*send null"):
        landmark_source("mediapipe-21", "left", 30.0, x)


def test_a_hand_whose_geometry_says_the_other_side_is_warned() -> None:
    assert not landmark_source("mediapipe-21", "left", 30.0, godot("left")).warnings
    assert not landmark_source("mediapipe-21", "right", 30.0, godot("right")).warnings
    wrong = landmark_source("mediapipe-21", "right", 30.0, godot("left")).warnings
    assert len(wrong) == 1 and "look like a left hand" in wrong[0]
    mirrored = godot("left") * np.array([-1.0, 1.0, 1.0])  # a mirror image is the other hand
    assert "look like a right hand" in landmark_source("mediapipe-21", "left", 30.0, mirrored).warnings[0]
    pinch = iwer_positions("pinch")  # a real WebXR left hand
    assert not landmark_source("webxr-25", "left", 72.0, pinch).warnings
    assert landmark_source("webxr-25", "right", 72.0, pinch).warnings


def _rms_step_deg(rotations: dict[str, np.ndarray]) -> float:
    """Root mean square over joints and frames of each rotation's change from one frame to the next."""
    steps = [
        2.0 * np.degrees(np.arccos(np.clip(abs(np.sum(q[1:] * q[:-1], -1)), 0, 1)))
        for q in rotations.values()
    ]
    return float(np.sqrt(np.mean(np.square(steps))))


@pytest.mark.parametrize("pose", [0, 4, 6, 9])  # Default pose, Peace, Pinch Tight, Sign_Point
def test_jitter_on_a_held_pose_stays_within_2_degrees_frame_to_frame(pose: int) -> None:
    """2 mm of Gaussian noise on every landmark (the godot hand is 0.11 m wrist to middle knuckle), held
    for 2 s at 30 fps: the result's finger rotations move < 2° RMS from frame to frame (asrn, onto the
    Quaternius body); without the filter they would move ≈ 17°."""
    rng = np.random.default_rng(pose)
    x = np.repeat(godot()[pose : pose + 1], 60, axis=0)
    noisy = x + rng.normal(scale=0.002, size=x.shape)
    source = landmark_source("mediapipe-21", "left", 30.0, noisy)
    result = retarget(source.rig, record(QUATERNIUS), source.motion, mode="asrn", model=model())
    assert _rms_step_deg(result.rotations) < 2.0
    raw = landmark_source("mediapipe-21", "left", 30.0, noisy, smoothing=False)
    assert _rms_step_deg(raw.motion.rotations) > 8.0 * _rms_step_deg(source.motion.rotations)


def test_the_filter_keeps_a_jump_between_held_poses() -> None:
    """The godot poses held for 3 frames each: the filtered motion stays near the exact one (a change of
    pose mixes little across it: ≈ 1° on average, a distal joint whose small change is within the noise
    level the filter averages at most ≈ 20°)."""
    x = held(hold=3)
    smooth = landmark_source("mediapipe-21", "left", 30.0, x).motion.rotations
    exact = landmark_source("mediapipe-21", "left", 30.0, x, smoothing=False).motion.rotations
    angle = np.array(
        [2.0 * np.degrees(np.arccos(np.clip(abs(np.sum(smooth[n] * exact[n], -1)), 0, 1))) for n in exact]
    )
    assert angle.mean() < 1.5 and angle.max() < 25.0


def test_the_thumb_turns_about_its_opposition_axis() -> None:
    """A bone that moves on a cone about the axis turns about it exactly; with the axis normal to both
    directions the rotation is the swing."""
    rng = np.random.default_rng(3)
    axis = normalize(rng.normal(size=3))
    have = normalize(rng.normal(size=(8, 3)))
    angle = rng.uniform(-1.0, 1.0, size=8)
    R = quat_to_matrix(axis_angle_to_quat(np.broadcast_to(axis, (8, 3)), angle))
    want = np.einsum("tab,tb->ta", R, have)
    np.testing.assert_allclose(about_nearest(have, want, axis, np.pi), R, atol=1e-9)
    normal = normalize(np.cross(have, want))
    np.testing.assert_allclose(
        about_nearest(have, want, normal[0], np.pi)[0], swing(have[:1], want[:1])[0], atol=1e-9
    )


def test_the_synthetic_rest_pose_is_the_identity() -> None:
    source = landmark_source("mediapipe-21", "left", 30.0, godot(), smoothing=False)
    rest = source.model.fk(np.broadcast_to(np.eye(3), (1, 21, 3, 3)))[1]
    L = hand_local_from_positions(source.model, rest)
    np.testing.assert_allclose(L, np.broadcast_to(np.eye(3), L.shape), atol=1e-12)
