"""The causal decode of a live stream (``retarget(live=True)``, :mod:`service.retarget.live`) and the
landmark source of a stream (:mod:`service.retarget.landmark_stream`), in process with the shipped model:
key frames, a held pose answered as its key, causality, and landmarks' rigid invariance."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from service.inference import AsrnModel
from service.retarget import Motion, Rig, retarget, rig_from_record
from service.retarget import live as live_decode
from service.retarget.errors import RetargetInputError
from service.retarget.landmark_stream import LandmarkStream
from service.retarget.live import LiveState
from tests.conftest import REPO
from tests.retarget.landmark_support import godot_hand_positions, similarity, to_layout
from tests.retarget.test_fixture_rigs import godot_motion, record

TARGET = "quaternius-superhero-male/Superhero_Male_FullBody.glb"


@cache
def model() -> AsrnModel:
    return AsrnModel(REPO / "models" / "asrn.onnx")


@cache
def rigs() -> tuple[Rig, Rig]:
    return rig_from_record(record("godot-xr-hand/hand_l.gltf")), rig_from_record(record(TARGET))


def frame(motion: Motion, k: int) -> Motion:
    """Frame ``k`` of ``motion`` as a one-frame motion."""
    return Motion(fps=motion.fps, rotations={n: q[k : k + 1] for n, q in motion.rotations.items()})


def play(frames: list[Motion], **options: object) -> list[dict[str, np.ndarray]]:
    """Each frame's answer ``{node: (1, 4) xyzw}``, the state carried from frame to frame."""
    source, target = rigs()
    state: LiveState | None = None
    out = []
    for f in frames:
        result = retarget(
            source, target, f, mode="asrn", model=model(), live=True, live_state=state, **options
        )
        state = result.live
        out.append(result.rotations)
    return out


def test_a_held_pose_is_answered_as_its_key_frame() -> None:
    """The frames between keys start from the network plus the key's correction: for a held pose that is the
    key's answer again (the clamp and the contact pass leave it where it is)."""
    ok = frame(godot_motion("left"), 5)
    answers = play([ok] * 6)
    for later in answers[1:]:
        for node, q in answers[0].items():
            np.testing.assert_allclose(np.abs(np.sum(later[node] * q)), 1.0, atol=1e-6)


def test_the_first_frame_is_the_one_frame_clip_answer() -> None:
    source, target = rigs()
    ok = frame(godot_motion("left"), 5)
    clip = retarget(source, target, ok, mode="asrn", model=model(), semantic_refinement=False)
    streamed = play([ok], semantic_refinement=False)[0]
    for node, q in clip.rotations.items():
        np.testing.assert_allclose(streamed[node], q, atol=1e-9)


def test_answers_use_no_later_frame() -> None:
    motion = godot_motion("left")
    a = play([frame(motion, k) for k in (1, 2, 3, 4)])
    b = play([frame(motion, k) for k in (1, 2, 3, 9)])
    for node in a[0]:
        for k in range(3):
            np.testing.assert_array_equal(a[k][node], b[k][node])
    assert any(not np.allclose(a[3][n], b[3][n]) for n in a[3])


def test_key_frames_come_first_then_on_time_and_on_jumps() -> None:
    angles = [np.zeros((5, 3, 3))]
    assert live_decode.is_key(None, angles, 60.0)
    state = LiveState(source=(np.zeros((5, 3, 3)),), delta=(np.zeros((5, 3, 3)),), age=0)
    assert not live_decode.is_key(state, angles, 60.0)
    old = LiveState(state.source, state.delta, age=round(live_decode.KEY_SECONDS * 60) - 1)
    assert live_decode.is_key(old, angles, 60.0)
    moved = [np.zeros((5, 3, 3))]
    moved[0][1, 0, 1] = live_decode.SAME_POSE * 1.5  # the index knuckle's bend
    assert live_decode.is_key(state, moved, 60.0)
    assert live_decode.is_key(state, angles * 2, 60.0)  # another number of hand pairs


def test_live_decodes_one_frame_of_mode_asrn_only() -> None:
    source, target = rigs()
    motion = godot_motion("left")
    with pytest.raises(ValueError, match="one frame"):
        retarget(source, target, motion, mode="asrn", model=model(), live=True)
    with pytest.raises(ValueError, match="asrn"):
        retarget(source, target, frame(motion, 0), mode="tbs_copy", live=True)


def test_a_landmark_stream_ignores_placement_turn_and_scale() -> None:
    positions = to_layout(godot_hand_positions("left"))  # (T, 21, 3)
    stream = LandmarkStream.start("mediapipe-21", "left", positions[0])
    moved = similarity(np.random.default_rng(3), positions, per_frame=True)
    for k in (1, 4, 7):
        a = stream.motion(positions[k], 30.0).rotations
        b = stream.motion(moved[k], 30.0).rotations
        for node, q in a.items():
            np.testing.assert_allclose(np.abs(np.sum(q * b[node], axis=-1)), 1.0, atol=1e-9)


def test_a_landmark_frame_that_is_no_hand_names_the_fix() -> None:
    positions = to_layout(godot_hand_positions("left"))
    stream = LandmarkStream.start("mediapipe-21", "left", positions[0])
    with pytest.raises(RetargetInputError, match="21 points"):
        stream.motion(positions[1][:20], 30.0)
    with pytest.raises(RetargetInputError, match="NaN"):
        stream.motion(np.where(np.arange(21)[:, None] == 3, np.nan, positions[1]), 30.0)
    with pytest.raises(RetargetInputError, match="span no palm"):
        stream.motion(np.zeros((21, 3)), 30.0)
    with pytest.raises(RetargetInputError, match="layout"):
        LandmarkStream.start("openpose", "left", positions[0])
