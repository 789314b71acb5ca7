"""service.retarget.timeline: which stored animation, its key times, the motion cut to them, the result
sampled at them (frame k at k / fps, slerped between frames, held past the last)."""

from __future__ import annotations

import numpy as np
import pytest

from service.core.errors import InvalidInput, NotFound
from service.geometry.quat import axis_angle_to_quat, quat_slerp
from service.retarget.motion import Motion
from service.retarget.pipeline import RetargetResult
from service.retarget.timeline import Timeline, cut_motion, on_timeline, pick_animation
from service.rigs.scene import Animation, Track


def turning(frames: int) -> np.ndarray:
    """(T, 4) xyzw: 0.1 rad more about z each frame."""
    return axis_angle_to_quat(np.array([0.0, 0.0, 1.0]) * 0.1 * np.arange(frames)[:, None])


def test_pick_animation_by_name_or_index_and_the_problems_name_the_choices() -> None:
    names = ["Walk", "Run"]
    assert pick_animation(names, "Run", "target_animation", "target") == 1
    assert pick_animation(names, 0, "target_animation", "target") == 0
    with pytest.raises(
        NotFound, match=r"no animation named 'Jump'; send a name or an index of 0: 'Walk', 1: 'Run'"
    ):
        pick_animation(names, "Jump", "target_animation", "target")
    with pytest.raises(NotFound, match=r"has 2 animation\(s\), so there is no index 2"):
        pick_animation(names, 2, "target_animation", "target")
    with pytest.raises(
        NotFound, match=r"holds no animation \(so no animation named 'Walk'\); omit motion\.animation"
    ):
        pick_animation([], "Walk", "motion.animation", "source")


def test_the_timeline_is_the_union_of_the_channels_keys() -> None:
    walk = Animation(
        "Walk",
        rotations={0: Track(np.array([0.0, 0.5, 1.0]), np.tile([0.0, 0, 0, 1], (3, 1)))},
        translations={1: Track(np.array([0.25, 1.0, 1.5]), np.zeros((3, 3)))},
    )
    timeline = Timeline.of(
        {"Idle": Animation("Idle", scales={0: Track(np.zeros(1), np.ones((1, 3)))}), "Walk": walk}, "Walk"
    )
    assert (timeline.index, timeline.name, timeline.end_s) == (1, "Walk", 1.5)
    assert timeline.times.tolist() == [0.0, 0.25, 0.5, 1.0, 1.5]
    with pytest.raises(InvalidInput, match="moves no node"):
        Timeline.of({"Faces": Animation("Faces")}, 0)


def test_a_longer_motion_is_cut_after_the_last_key_and_a_shorter_one_is_kept() -> None:
    timeline = Timeline(0, "Walk", np.array([0.0, 0.5, 1.05]))
    motion = Motion.parse(10.0, {"a": turning(30)})
    cut, warnings = cut_motion(motion, timeline)
    assert cut.frames == 12  # frames 0..11: 1.1 s, just past the last key, for the slerp there
    assert warnings == [
        "the motion (30 frames, 2.900 s at 10 fps) is longer than target animation 'Walk' (1.050 s): its "
        "last 18 frames were cut"
    ]
    short = Motion.parse(10.0, {"a": turning(5)})
    assert cut_motion(short, timeline) == (short, [])


def test_the_result_is_sampled_at_the_keys_and_holds_its_last_frame() -> None:
    q = turning(4)
    result = RetargetResult(
        mode="copy", fps=10.0, frames=4, rotations={"a": q}, translations={"b": np.arange(12.0).reshape(4, 3)}
    )
    timeline = Timeline(0, "Walk", np.array([0.0, 0.15, 0.3, 2.0]))
    laid = on_timeline(result, timeline)
    assert laid.frames == 4 and laid.times is timeline.times and result.times is None
    want = np.stack([q[0], quat_slerp(q[1], q[2], 0.5), q[3], q[3]])
    assert np.allclose(laid.rotations["a"], want, atol=1e-12)
    assert np.allclose(laid.translations["b"], [[0, 1, 2], [4.5, 5.5, 6.5], [9, 10, 11], [9, 10, 11]])
