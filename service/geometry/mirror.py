"""Left ↔ right hands by mirroring (method-spec §10.3, derived and exact).

If a left hand is the mirror image ``P`` (orthogonal, ``det P = −1``) of a right hand and both have
right-handed TBS frames with s dorsal and ``b = s × t``, then ``t_L = P t_R``, ``s_L = P s_R``,
``b_L = −P b_R``; a mirrored motion is ``L_L = P L_R Pᵀ``, the flattening maps as ``R_L = P R_R Pᵀ`` and the
world frames as ``F_L = P F_R S`` with ``S = diag(1, −1, 1)``. Hence

* the left ASM is the right ASM with its bend (y) component negated (:func:`mirror_asm`), and
* ``Q_L = S Q_R S``: twist → −twist, bend unchanged, splay → −splay (:func:`mirror_tbs`).

Both maps are involutions, so the same call converts left → right and right → left. A right-hand network
serves a left hand with: ``mirror_asm`` on its input, :func:`service.geometry.canonical.static_input` (which
mirrors left hands itself), and ``mirror_tbs`` on the decoded output.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.asm import ASM_CHANNELS
from service.geometry.conventions import FloatArray, GeometryError, ShapeError, check_shape

__all__ = [
    "MIRROR_TBS",
    "mirror_asm",
    "mirror_asm_flat",
    "mirror_local",
    "mirror_points",
    "mirror_tbs",
    "reflection",
]

MIRROR_TBS: FloatArray = np.diag([1.0, -1.0, 1.0])
"""``S = diag(1, −1, 1)`` in TBS coordinates (x twist, y bend, z splay)."""
MIRROR_TBS.setflags(write=False)

_BEND_SIGN = np.array([1.0, -1.0, 1.0])


def mirror_asm(D_F: ArrayLike, D_P: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Mirror an ASM between left and right hands: negate the bend component (§10.3).

    Args:
        D_F: ``(..., 20, 20, 3) float64``.
        D_P: ``(..., 20, 9, 3) float64``.

    Returns:
        ``(D_F', D_P')`` with the same shapes, component 1 (bend) negated.
    """
    df = check_shape(D_F, "... 20 20 3", "D_F")
    dp = check_shape(D_P, "... 20 9 3", "D_P")
    return df * _BEND_SIGN, dp * _BEND_SIGN


def mirror_asm_flat(flat: ArrayLike, axis: int = -1) -> FloatArray:
    """Mirror a flat ASM (§5.1 layout, 1740 channels along ``axis``): negate every channel with c = 1.

    Both the D^F block (``(k·20 + m)·3 + c``) and the D^P block (``1200 + (k·9 + n)·3 + c``) have
    ``c = channel mod 3``.

    Args:
        flat: ``(..., 1740, ...)`` float, e.g. ``(T, 1740)`` or the network's ``(B, 1740, T)``.
        axis: the channel axis.

    Returns:
        ``float64`` array of the same shape.
    """
    x = np.asarray(flat, dtype=np.float64)
    if x.ndim == 0 or not -x.ndim <= axis < x.ndim or x.shape[axis] != ASM_CHANNELS:
        raise ShapeError("flat", f"{ASM_CHANNELS} channels on axis {axis}", x.shape)
    ax = axis % x.ndim
    sign = np.tile(_BEND_SIGN, ASM_CHANNELS // 3)
    shape = [1] * x.ndim
    shape[ax] = ASM_CHANNELS
    out: FloatArray = x * sign.reshape(shape)
    return out


def mirror_tbs(Q: ArrayLike) -> FloatArray:
    """Mirror TBS rotations between left and right hands: ``S Q S`` with ``S = diag(1, −1, 1)`` (§10.3).

    Args:
        Q: ``(..., 3, 3) float64`` TBS rotations, e.g. ``(T, 5, 3, 3, 3)``.

    Returns:
        ``(..., 3, 3) float64``: twist and splay angles negated, bend unchanged.
    """
    q = check_shape(Q, "... 3 3", "Q")
    out: FloatArray = q * (_BEND_SIGN[:, None] * _BEND_SIGN[None, :])
    return out


def reflection(normal: ArrayLike) -> FloatArray:
    """The reflection ``P = I − 2 n nᵀ`` across the plane with unit normal ``n`` (``(3,)`` → ``(3, 3)``)."""
    n = check_shape(normal, "3", "normal")
    norm = float(np.linalg.norm(n))
    if norm == 0.0:
        raise GeometryError("the reflection normal must be non-zero")
    n = n / norm
    out: FloatArray = np.eye(3) - 2.0 * np.outer(n, n)
    return out


def mirror_points(points: ArrayLike, P: ArrayLike) -> FloatArray:
    """Mirror points or vectors: ``P p`` for ``points (..., 3)`` and an improper orthogonal ``P (3, 3)``."""
    p = check_shape(points, "... 3", "points")
    m = check_shape(P, "3 3", "P")
    out: FloatArray = p @ m.T
    return out


def mirror_local(local_rot: ArrayLike, P: ArrayLike) -> FloatArray:
    """Mirror rotations by an improper orthogonal map of the armature frame: ``P L Pᵀ``.

    ``P`` is any orthogonal matrix with ``det P = −1`` (a reflection, possibly composed with a rotation); for
    a pure reflection ``Pᵀ = P``. The result is the rotation of the mirrored motion (points map as ``P p``).

    Args:
        local_rot: ``(..., 3, 3) float64`` rotations (e.g. hand-local L ``(T, 21, 3, 3)``).
        P: ``(3, 3)`` improper orthogonal matrix.

    Returns:
        ``(..., 3, 3) float64`` proper rotations of the mirrored motion.
    """
    r = check_shape(local_rot, "... 3 3", "local_rot")
    m = check_shape(P, "3 3", "P")
    out: FloatArray = m @ r @ m.T
    return out
