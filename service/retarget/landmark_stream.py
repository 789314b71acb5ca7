"""Tracked landmarks as a live source: the hand built once, from a stream's first frame, then one frame at a
time (what ``/v1/stream`` runs; a clip's source is :func:`service.retarget.landmarks.landmark_source`).

A clip's rest hand takes each bone's median length over the clip; a stream cannot wait for the clip, so its
rest hand is that of its first tracked frame (bone lengths and knuckle positions do not depend on the pose,
so this differs from the clip's by the tracking noise of one frame). Each later frame is posed on it exactly
as a clip's frames are (:func:`~service.retarget.landmarks.hand_local_from_positions`), in its own palm
frame, so placement, turn and scale drop out as they do for clips. There is no smoothing: the clip's filter
looks at the frames after each one, which a live answer does not have yet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from service.geometry.conventions import DegenerateHandError
from service.geometry.hand import ROTATED, HandModel
from service.geometry.quat import matrix_to_quat
from service.retarget.errors import RetargetInputError
from service.retarget.landmarks import (
    LAYOUTS,
    NODE_NAMES,
    POINTS,
    hand_local_from_positions,
    palm_frames,
    synthetic_rest,
    synthetic_rig,
)
from service.retarget.motion import Motion
from service.retarget.rig import Rig

Array = NDArray[np.float64]


def palm_local(layout: str, positions: Array, field: str = "positions") -> Array:
    """One frame's ``(P, 3)`` landmarks (the layout's order, any units and placement) as hand-order
    ``(21, 3)`` positions in their palm frame (hand sizes). :class:`RetargetInputError` for the wrong shape,
    non-finite values or a palm without a frame, naming ``field``."""
    points = POINTS[layout]
    pos = np.asarray(positions, dtype=np.float64)
    if pos.shape != (points, 3):
        raise RetargetInputError(
            f"{field} must be {points} points [x, y, z] for layout {layout!r}; got shape {list(pos.shape)}"
        )
    if not np.all(np.isfinite(pos)):
        raise RetargetInputError(f"{field} holds a NaN or infinite coordinate; skip a frame without tracking")
    hand = pos[LAYOUTS[layout]][None]  # (1, 21, 3)
    F, sigma, degenerate = palm_frames(hand)
    if degenerate[0]:
        raise RetargetInputError(
            f"{field}: the wrist and the index, middle and pinky knuckles span no palm (they coincide or lie "
            "on a line)"
        )
    local: Array = np.einsum("tjc,tcd->tjd", hand - hand[:, :1], F)[0] / sigma[0]
    return local


@dataclass(frozen=True)
class LandmarkStream:
    """A live landmark source: the synthetic rig of the first frame's hand (``rig``, one hand on
    ``side``) and the layout its frames come in."""

    layout: str
    rig: Rig

    @classmethod
    def start(cls, layout: str, side: str, first: Array) -> LandmarkStream:
        """The source of a stream whose first frame is ``first (P, 3)``."""
        if layout not in LAYOUTS:
            raise RetargetInputError(
                f"source.landmarks.layout must be one of {list(LAYOUTS)}, got {layout!r}"
            )
        if side not in ("left", "right"):
            raise RetargetInputError(f"source.landmarks.side must be 'left' or 'right', got {side!r}")
        local = palm_local(layout, first)
        try:
            rest, bend = synthetic_rest(local[None], side)
            model = HandModel.build(rest, bend, side)
        except DegenerateHandError as exc:
            raise RetargetInputError(
                f"positions: cannot build a hand from the first frame ({exc}: its bones have no length)"
            ) from None
        return cls(layout, synthetic_rig(model))

    @property
    def model(self) -> HandModel:
        return next(iter(self.rig.hands.values())).model

    def motion(self, positions: Array, fps: float) -> Motion:
        """One frame ``(P, 3)`` as a one-frame motion of :attr:`rig` (node-local = hand-local rotations)."""
        L = hand_local_from_positions(self.model, palm_local(self.layout, positions)[None])
        rotations = matrix_to_quat(np.ascontiguousarray(np.swapaxes(L[:, ROTATED], 0, 1)))  # (15, 1, 4)
        return Motion(fps=float(fps), rotations={NODE_NAMES[h]: rotations[i] for i, h in enumerate(ROTATED)})
