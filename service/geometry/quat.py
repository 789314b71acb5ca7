"""Quaternions ``(x, y, z, w)``, rotation matrices and the 6D representation (method-spec §0.2).

Every function is batch-agnostic (leading ``...`` dims broadcast where two arguments are taken). Quaternions
are Hamilton, scalar last; this module holds the *only* converters to and from ``(w, x, y, z)``
(:func:`xyzw_to_wxyz`, :func:`wxyz_to_xyzw`). Unit length is assumed unless a docstring says the function
normalises; signs are never canonicalised except by :func:`quat_canonical` (``w ≥ 0``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from service.geometry import native
from service.geometry.conventions import TOL, FloatArray, check_shape

__all__ = [
    "axis_angle_to_quat",
    "matrix_to_quat",
    "matrix_to_sixd",
    "quat_apply",
    "quat_canonical",
    "quat_conj",
    "quat_identity",
    "quat_mul",
    "quat_normalize",
    "quat_slerp",
    "quat_to_axis_angle",
    "quat_to_matrix",
    "sixd_to_matrix",
    "wxyz_to_xyzw",
    "xyzw_to_wxyz",
]


def quat_identity(shape: tuple[int, ...] = ()) -> FloatArray:
    """Identity quaternions.

    Args:
        shape: leading batch shape.

    Returns:
        ``(*shape, 4) float64`` xyzw, all ``(0, 0, 0, 1)``.
    """
    q = np.zeros((*shape, 4), dtype=np.float64)
    q[..., 3] = 1.0
    return q


def xyzw_to_wxyz(q: ArrayLike) -> FloatArray:
    """Reorder ``(..., 4)`` xyzw → wxyz (the only place the other order appears)."""
    a = check_shape(q, "... 4", "q")
    out: FloatArray = np.ascontiguousarray(a[..., [3, 0, 1, 2]])
    return out


def wxyz_to_xyzw(q: ArrayLike) -> FloatArray:
    """Reorder ``(..., 4)`` wxyz → xyzw (the only place the other order appears)."""
    a = check_shape(q, "... 4", "q")
    out: FloatArray = np.ascontiguousarray(a[..., [1, 2, 3, 0]])
    return out


def quat_normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternions ``(..., 4)`` xyzw; a zero quaternion becomes the identity."""
    a = check_shape(q, "... 4", "q")
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    out: FloatArray = a / np.maximum(n, TOL.normalize_eps)
    zero = n[..., 0] < TOL.normalize_eps
    if np.any(zero):
        out[zero] = (0.0, 0.0, 0.0, 1.0)
    return out


def quat_conj(q: ArrayLike) -> FloatArray:
    """Conjugate ``(..., 4)`` xyzw (the inverse of a unit quaternion)."""
    a = check_shape(q, "... 4", "q")
    out: FloatArray = a * np.array([-1.0, -1.0, -1.0, 1.0])
    return out


def quat_mul(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product ``a ⊗ b`` (apply ``b`` first, then ``a``).

    Args:
        a: ``(..., 4)`` xyzw.
        b: ``(..., 4)`` xyzw, broadcast against ``a``.

    Returns:
        ``(..., 4) float64`` xyzw, not normalised.
    """
    p = check_shape(a, "... 4", "a")
    q = check_shape(b, "... 4", "b")
    x1, y1, z1, w1 = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    x2, y2, z2, w2 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def quat_apply(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors: ``q v q*``.

    Args:
        q: ``(..., 4)`` xyzw, unit.
        v: ``(..., 3)``, broadcast against ``q``.

    Returns:
        ``(..., 3) float64``.
    """
    qa = check_shape(q, "... 4", "q")
    va = check_shape(v, "... 3", "v")
    u = qa[..., :3]
    w = qa[..., 3:]
    t = 2.0 * np.cross(u, va)
    out: FloatArray = va + w * t + np.cross(u, t)
    return out


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrices of quaternions (normalises its input), in the compiled kernel.

    With ``s = 2 / max(|q|², ε)``: ``[[1 − s(y² + z²), s(xy − wz), s(xz + wy)], [s(xy + wz), 1 − s(x² + z²),
    s(yz − wx)], [s(xz − wy), s(yz + wx), 1 − s(x² + y²)]]`` (≈ 10 × numpy's array form, which
    ``tests/geometry/test_quat.py`` keeps and checks bit for bit against this).

    Args:
        q: ``(..., 4)`` xyzw, any non-zero norm.

    Returns:
        ``(..., 3, 3) float64``, acting on column vectors.
    """
    a = check_shape(q, "... 4", "q")
    return native.quat_to_matrix(a.reshape(-1, 4)).reshape((*a.shape[:-1], 3, 3))


def matrix_to_quat(m: ArrayLike) -> FloatArray:
    """Quaternions of rotation matrices (numerically robust branch selection), in the compiled kernel.

    With ``4w² = 1 + m00 + m11 + m22``, ``4x² = 1 + m00 − m11 − m22``, ``4y² = 1 − m00 + m11 − m22``,
    ``4z² = 1 − m00 − m11 + m22`` (each floored at 0), the largest (the first on ties), ``4c²``, picks the
    branch: ``4c²`` for that component and the off-diagonal sums and differences for the others, divided by
    ``4|c|`` (at least ε), then normalised. (≈ 10 × numpy's array form of the same branches, which
    ``tests/geometry/test_quat.py`` keeps and checks bit for bit against this.)

    Args:
        m: ``(..., 3, 3)`` rotation matrices.

    Returns:
        ``(..., 4) float64`` xyzw, unit; the sign is unspecified (use :func:`quat_canonical`).
    """
    a = check_shape(m, "... 3 3", "m")
    return native.matrix_to_quat(a.reshape(-1, 3, 3)).reshape((*a.shape[:-2], 4))


def quat_canonical(q: ArrayLike) -> FloatArray:
    """The representative with ``w ≥ 0`` (pytorch3d's standardisation, §0.2). ``(..., 4)`` xyzw."""
    a = check_shape(q, "... 4", "q")
    out: FloatArray = np.where(a[..., 3:] < 0.0, -a, a)
    return out


def axis_angle_to_quat(axis: ArrayLike, angle: ArrayLike | None = None) -> FloatArray:
    """Quaternions from an axis and an angle, or from a rotation vector.

    Args:
        axis: ``(..., 3)``; normalised here. With ``angle=None`` it is a rotation vector (axis × angle).
        angle: ``(...)`` radians, broadcast against ``axis[..., 0]``; optional.

    Returns:
        ``(..., 4) float64`` xyzw, unit. A zero rotation vector gives the identity.
    """
    a = check_shape(axis, "... 3", "axis")
    n = np.linalg.norm(a, axis=-1)
    theta: FloatArray = n if angle is None else np.asarray(angle, dtype=np.float64)
    unit = a / np.maximum(n, TOL.normalize_eps)[..., None]
    half = 0.5 * theta
    xyz = unit * np.sin(half)[..., None]
    w = np.cos(half)[..., None]
    xyz, w = np.broadcast_arrays(xyz, w)
    return np.concatenate([xyz, w[..., :1]], axis=-1)


def quat_to_axis_angle(q: ArrayLike) -> FloatArray:
    """Rotation vectors (axis × angle, angle in [0, π]) of quaternions ``(..., 4)`` xyzw → ``(..., 3)``."""
    a = quat_canonical(quat_normalize(q))
    s = np.linalg.norm(a[..., :3], axis=-1)
    angle = 2.0 * np.arctan2(s, a[..., 3])
    scale = np.where(s < TOL.normalize_eps, 2.0, angle / np.maximum(s, TOL.normalize_eps))
    out: FloatArray = a[..., :3] * scale[..., None]
    return out


def quat_slerp(q0: ArrayLike, q1: ArrayLike, t: ArrayLike) -> FloatArray:
    """Spherical linear interpolation along the shorter arc.

    Args:
        q0: ``(..., 4)`` xyzw, unit.
        q1: ``(..., 4)`` xyzw, unit.
        t: ``(...)`` fraction in [0, 1], broadcast against the quaternions' batch dims.

    Returns:
        ``(..., 4) float64`` xyzw, unit.
    """
    a = check_shape(q0, "... 4", "q0")
    b = check_shape(q1, "... 4", "q1")
    tt = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0.0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    near = sin_t < 1e-6
    safe = np.where(near, 1.0, sin_t)
    w0 = np.where(near, 1.0 - tt, np.sin((1.0 - tt) * theta) / safe)
    w1 = np.where(near, tt, np.sin(tt * theta) / safe)
    q = w0 * a + w1 * b
    out: FloatArray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


def sixd_to_matrix(d6: ArrayLike) -> FloatArray:
    """Decode the 6D representation (pytorch3d, §0.2): rows b1, b2, b3 with Gram–Schmidt.

    Args:
        d6: ``(..., 6)`` = first two rows ``[a1 ; a2]`` of a matrix.

    Returns:
        ``(..., 3, 3) float64`` rotation matrices with rows ``b1 = n(a1)``, ``b2 = n(a2 − (b1·a2) b1)``,
        ``b3 = b1 × b2``.
    """
    a = check_shape(d6, "... 6", "d6")
    a1, a2 = a[..., :3], a[..., 3:]
    b1 = a1 / np.maximum(np.linalg.norm(a1, axis=-1, keepdims=True), TOL.normalize_eps)
    b2 = a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1
    b2 = b2 / np.maximum(np.linalg.norm(b2, axis=-1, keepdims=True), TOL.normalize_eps)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-2)


def matrix_to_sixd(m: ArrayLike) -> FloatArray:
    """Encode ``(..., 3, 3)`` matrices as 6D ``(..., 6)``: the first two rows, row-major (§0.2)."""
    a = check_shape(m, "... 3 3", "m")
    return a[..., :2, :].reshape((*a.shape[:-2], 6)).copy()
