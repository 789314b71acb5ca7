"""Hands posed by their TBS Euler angles (§6.3): FK and the world axis of every angle, for the solvers of
:mod:`service.geometry.refine` and :mod:`service.geometry.semantic`."""

from __future__ import annotations

import numpy as np

from service.geometry.conventions import FloatArray
from service.geometry.hand import FINGER_JOINTS, ROTATED, HandModel
from service.geometry.metrics import euler_to_tbs
from service.geometry.tbs import local_from_tbs

__all__ = ["MOVES", "joint_axes", "pose_from_angles"]

_ROTATED_FJ = ROTATED.reshape(5, 3)  # (finger, joint j) hand indices of the rotated joints

MOVES = np.zeros((21, 15), dtype=bool)
"""``(21, 15)``: hand joint h moves when rotated joint q (:data:`~service.geometry.hand.ROTATED` order) turns:
the joints further along the same finger, tip included."""
for _q, (_f, _j) in enumerate(np.ndindex(5, 3)):
    MOVES[FINGER_JOINTS[_f, _j + 1 :], _q] = True
MOVES.setflags(write=False)


def pose_from_angles(model: HandModel, ang: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Euler angles ``(N, 5, 3, 3)`` → TBS rotations ``(N, 5, 3, 3, 3)``, globals ``(N, 21, 3, 3)`` and
    positions ``(N, 21, 3)``."""
    Q = euler_to_tbs(ang[..., 0], ang[..., 1], ang[..., 2])
    G, p = model.fk(local_from_tbs(Q, model.R, model.M))
    return Q, G, p


def joint_axes(model: HandModel, ang: FloatArray, Q: FloatArray, G: FloatArray) -> FloatArray:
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
    F = G[:, _ROTATED_FJ] @ model.M[_ROTATED_FJ - 1]  # (N, 5, 3, 3, 3)
    axes = F @ np.swapaxes(Q, -1, -2) @ e  # columns = the world axes
    return np.swapaxes(axes, -1, -2).reshape(len(G), 15, 3, 3)
