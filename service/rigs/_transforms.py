"""Rigid-transform helpers for the rig readers/writer (xyzw quaternions, column-vector 4×4 matrices).

Kept private to :mod:`service.rigs` so the readers do not depend on the geometry core's internals.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def quat_to_matrix(q: F64) -> F64:
    """(..., 4) xyzw → (..., 3, 3); the quaternion is normalised first."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    q = q / np.where(n > 0, n, 1.0)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.zeros((*q.shape[:-1], 3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(m: F64) -> F64:
    """(3, 3) proper rotation → (4,) unit xyzw with w ≥ 0 (Shepperd's method)."""
    m = np.asarray(m, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = np.array([0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s])
    elif m[1, 1] > m[2, 2]:
        s = np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = np.array([(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s])
    else:
        s = np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = np.array([(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s])
    q = q / np.linalg.norm(q)
    out: F64 = -q if q[3] < 0 else q
    return out


def trs_to_matrix(t: F64, r: F64, s: F64) -> F64:
    """Batched (..., 3), (..., 4) xyzw, (..., 3) → (..., 4, 4) = T · R · S."""
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros((*t.shape[:-1], 4, 4))
    out[..., :3, :3] = quat_to_matrix(r) * np.asarray(s, dtype=np.float64)[..., None, :]
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def decompose(m: F64) -> tuple[F64, F64, F64, float]:
    """4×4 affine → (t (3,), r (4,) xyzw, s (3,), shear residual).

    Scale is taken from column norms; a negative determinant flips the x scale. The residual is the largest
    deviation of ``T·R·S`` from ``m`` (non-zero when the matrix has shear, which TRS cannot hold).
    """
    m = np.asarray(m, dtype=np.float64)
    t = m[:3, 3].copy()
    a = m[:3, :3]
    s = np.linalg.norm(a, axis=0)
    if np.linalg.det(a) < 0:
        s[0] = -s[0]
    safe = np.where(np.abs(s) > 1e-12, s, 1.0)
    rot = a / safe[None, :]
    # re-orthonormalise (polar) to absorb rounding and small shear
    u, _, vt = np.linalg.svd(rot)
    rot_o = u @ vt
    if np.linalg.det(rot_o) < 0:
        u[:, -1] = -u[:, -1]
        rot_o = u @ vt
    r = matrix_to_quat(rot_o)
    resid = float(np.max(np.abs(trs_to_matrix(t, r, s) - m))) if np.all(np.isfinite(m)) else float("inf")
    return t, r, s, resid


def quat_mul(a: F64, b: F64) -> F64:
    """Hamilton product of xyzw quaternions, broadcasting."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def sign_continuous(q: F64) -> F64:
    """(T, 4) unit quaternions with signs flipped so consecutive keys have a non-negative dot product."""
    q = np.array(q, dtype=np.float64, copy=True)
    if len(q) < 2:
        return q
    # key i is flipped when an odd number of the original consecutive dots up to it are negative
    step = np.where(np.einsum("ij,ij->i", q[:-1], q[1:]) < 0, -1.0, 1.0)  # (T-1,)
    q[1:] *= np.cumprod(step)[:, None]
    return q
