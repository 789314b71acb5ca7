"""Hands posed by their TBS Euler angles (§6.3): FK and the world axis of every angle, for the solvers of
:mod:`service.geometry.refine` and :mod:`service.geometry.semantic`; a batch of frames may mix hands
(:class:`HandBatch`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from service.geometry.conventions import FloatArray, IntArray
from service.geometry.hand import FINGER_JOINTS, HAND_PARENTS, ROTATED, HandModel
from service.geometry.metrics import euler_to_tbs
from service.geometry.skeleton import forward_kinematics
from service.geometry.tbs import local_from_tbs

__all__ = ["MOVES", "HandBatch", "Hands", "hands_of", "joint_axes", "pose_from_angles", "take"]

_ROTATED_FJ = ROTATED.reshape(5, 3)  # (finger, joint j) hand indices of the rotated joints

MOVES = np.zeros((21, 15), dtype=bool)
"""``(21, 15)``: hand joint h moves when rotated joint q (:data:`~service.geometry.hand.ROTATED` order) turns:
the joints further along the same finger, tip included."""
for _q, (_f, _j) in enumerate(np.ndindex(5, 3)):
    MOVES[FINGER_JOINTS[_f, _j + 1 :], _q] = True
MOVES.setflags(write=False)


@dataclass(frozen=True, eq=False)
class HandBatch:
    """The hands of ``N`` frames drawn from several :class:`~service.geometry.hand.HandModel` (e.g. a clip's
    two target hands solved in one batch): each field is the frame's hand's, with a leading ``N``.

    Attributes:
        rest_offsets: ``(N, 21, 3)``; M: ``(N, 20, 3, 3)``; R: ``(N, 21, 3, 3)``; sigma: ``(N,)``.
    """

    rest_offsets: FloatArray
    M: FloatArray
    R: FloatArray
    sigma: FloatArray

    def fk(self, local_rot: FloatArray) -> tuple[FloatArray, FloatArray]:
        """:meth:`HandModel.fk <service.geometry.hand.HandModel.fk>` of ``(N, 21, 3, 3)``, frame by frame."""
        return forward_kinematics(HAND_PARENTS, self.rest_offsets, local_rot)

    def take(self, idx: IntArray) -> HandBatch:
        return HandBatch(self.rest_offsets[idx], self.M[idx], self.R[idx], self.sigma[idx])


Hands = HandModel | HandBatch
"""One hand for every frame, or each frame's own."""


def hands_of(models: Sequence[HandModel], which: IntArray) -> Hands:
    """``models[which[i]]`` for frame ``i`` (``which (N,)``): that model itself when there is only one."""
    if np.all(which == which[0]):
        return models[int(which[0])]
    return HandBatch(
        np.stack([m.rest_offsets for m in models])[which],
        np.stack([m.M for m in models])[which],
        np.stack([m.R for m in models])[which],
        np.array([m.sigma for m in models])[which],
    )


def take(hands: Hands, idx: IntArray) -> Hands:
    """The hands of frames ``idx``."""
    return hands if isinstance(hands, HandModel) else hands.take(idx)


def pose_from_angles(model: Hands, ang: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Euler angles ``(N, 5, 3, 3)`` → TBS rotations ``(N, 5, 3, 3, 3)``, globals ``(N, 21, 3, 3)`` and
    positions ``(N, 21, 3)``."""
    Q = euler_to_tbs(ang[..., 0], ang[..., 1], ang[..., 2])
    G, p = model.fk(local_from_tbs(Q, model.R, model.M))
    return Q, G, p


def joint_axes(model: Hands, ang: FloatArray, Q: FloatArray, G: FloatArray) -> FloatArray:
    """World rotation axes of the 45 Euler angles: ``(N, 15, 3 component, 3 xyz)``.

    Joint k's components rotate about ``F_k Q_kᵀ e`` with ``e`` = x, Rx(a)·y and Rx(a)·Ry(b)·z
    (``Q = Rx(a) Ry(b) Rz(c)``, §0.2), ``F_k = G_h M_k`` (§3); a point downstream moves by ``w × (p − p_k)``.
    """
    a, b = ang[..., 0], ang[..., 1]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    e = np.zeros((*ang.shape[:-1], 3, 3))  # (N, 5, 3, xyz, component): e as columns
    e[..., 0, 0] = 1.0
    e[..., 1, 1], e[..., 2, 1] = ca, sa
    e[..., 0, 2], e[..., 1, 2], e[..., 2, 2] = sb, -sa * cb, ca * cb
    F = G[:, _ROTATED_FJ] @ model.M[..., _ROTATED_FJ - 1, :, :]  # (N, 5, 3, 3, 3)
    axes = F @ np.swapaxes(Q, -1, -2) @ e  # columns = the world axes
    return np.swapaxes(axes, -1, -2).reshape(len(G), 15, 3, 3)
