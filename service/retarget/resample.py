"""Frame-rate policy for the network (spec §5.3).

The ASRN was trained on windows at :data:`NETWORK_FPS`. Under the ``resample`` policy a clip's ASM is
sampled at that rate (linear interpolation of the ASM, which is made of positions), the network runs there,
and its rotations are brought back to the clip's own frames by slerp. Under ``native`` the network sees
every frame of the clip (a shift in temporal smoothness only).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from service.geometry.quat import matrix_to_quat, quat_slerp, quat_to_matrix

Array = NDArray[np.float64]
FramePolicy = Literal["native", "resample"]
FRAME_POLICIES: tuple[FramePolicy, ...] = ("native", "resample")
NETWORK_FPS = 5.0


def network_times(frames: int, fps: float) -> Array:
    """(T',) float64 seconds: the network-rate sample times spanning a clip of ``frames`` at ``fps``."""
    duration = (frames - 1) / fps
    count = int(np.ceil(duration * NETWORK_FPS - 1e-9)) + 1
    return np.linspace(0.0, duration, count) if count > 1 else np.zeros(1)


def to_times(values: Array, fps: float, times: Array) -> Array:
    """Linear interpolation along axis 0: ``values`` (T, ...) at ``t = i / fps`` → (len(times), ...)."""
    src = np.arange(values.shape[0]) / fps
    pos = np.clip(np.searchsorted(src, times, side="right") - 1, 0, max(values.shape[0] - 2, 0))
    if values.shape[0] == 1:
        return np.repeat(values, len(times), axis=0)
    u = ((times - src[pos]) / (src[pos + 1] - src[pos])).reshape((-1,) + (1,) * (values.ndim - 1))
    out: Array = (1.0 - u) * values[pos] + u * values[pos + 1]
    return out


def rotations_to_frames(rot: Array, times: Array, frames: int, fps: float) -> Array:
    """Slerp rotation matrices ``rot`` (T', ..., 3, 3) sampled at ``times`` to the clip's frames.

    Returns (frames, ..., 3, 3) float64.
    """
    q = matrix_to_quat(rot)  # (T', ..., 4) xyzw; quat_slerp takes the shorter arc
    target = np.arange(frames) / fps
    if q.shape[0] == 1:
        return np.repeat(rot[:1], frames, axis=0)
    pos = np.clip(np.searchsorted(times, target, side="right") - 1, 0, q.shape[0] - 2)
    u = np.clip((target - times[pos]) / (times[pos + 1] - times[pos]), 0.0, 1.0)
    u = u.reshape((-1,) + (1,) * (q.ndim - 2))
    out: Array = quat_to_matrix(quat_slerp(q[pos], q[pos + 1], np.broadcast_to(u, q[pos].shape[:-1])))
    return out
