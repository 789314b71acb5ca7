"""Rigid-transform helpers for the rig readers/writer (xyzw quaternions, column-vector 4×4 matrices).

Quaternion maths comes from :mod:`service.geometry.quat` (the one implementation); this adds TRS ↔ 4×4.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from service.geometry.quat import matrix_to_quat, quat_canonical, quat_to_matrix

__all__ = ["decompose", "sign_continuous", "trs_to_matrix"]

F64 = NDArray[np.float64]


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
    r = quat_canonical(matrix_to_quat(rot_o))  # unit, w ≥ 0
    resid = float(np.max(np.abs(trs_to_matrix(t, r, s) - m))) if np.all(np.isfinite(m)) else float("inf")
    return t, r, s, resid


def sign_continuous(q: F64) -> F64:
    """(T, 4) unit quaternions with signs flipped so consecutive keys have a non-negative dot product."""
    q = np.array(q, dtype=np.float64, copy=True)
    if len(q) < 2:
        return q
    # key i is flipped when an odd number of the original consecutive dots up to it are negative
    step = np.where(np.einsum("ij,ij->i", q[:-1], q[1:]) < 0, -1.0, 1.0)  # (T-1,)
    q[1:] *= np.cumprod(step)[:, None]
    return q
