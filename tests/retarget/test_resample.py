import numpy as np

from service.geometry.quat import axis_angle_to_quat, quat_to_matrix
from service.retarget.resample import NETWORK_FPS, network_times, rotations_to_frames, to_times


def test_network_times_span_the_clip_at_the_network_rate() -> None:
    times = network_times(31, 30.0)  # one second
    assert times[0] == 0.0 and times[-1] == 1.0
    assert np.allclose(np.diff(times), 1.0 / NETWORK_FPS)
    assert network_times(1, 30.0).tolist() == [0.0]


def test_linear_values_survive_resampling() -> None:
    values = np.linspace(0.0, 3.0, 46)[:, None] * np.ones((1, 4))  # (T, 4), linear in time
    times = network_times(46, 30.0)
    np.testing.assert_allclose(to_times(values, 30.0, times), times[:, None] * 2.0 * np.ones((1, 4)))


def test_uniform_rotation_survives_down_and_up_sampling() -> None:
    frames, fps = 61, 30.0
    angle = np.arange(frames) / fps * 1.5  # rad, constant angular velocity about one axis
    rot = quat_to_matrix(axis_angle_to_quat(np.array([0.0, 0.6, 0.8]) * angle[:, None]))
    times = network_times(frames, fps)
    coarse = rot[np.round(times * fps).astype(int)]
    back = rotations_to_frames(coarse, times, frames, fps)
    np.testing.assert_allclose(back, rot, atol=1e-9)
