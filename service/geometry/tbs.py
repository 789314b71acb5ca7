"""Twist–bend–splay frames (method-spec §2): palm axes, rest TBS frames M, the flattening R and the
conversions between hand-local rotations L and TBS rotations Q_tbs.

* ``M_k`` (§2.1, §2.2 step 10, §2.6): columns (t, b, s) in the armature frame; t along the bone towards the
  child (tips copy the DIP), b the annotated bend axis orthogonalised per joint, s = t × b.
* ``R_h`` (§2.8): the flattening rotations; ``L = R`` is the reference pose ``Q_tbs = I`` (straight, parallel
  long fingers in the palm plane).
* §2.7: ``Q_k = M_kᵀ R_hᵀ L_h M_k`` and ``L_h = R_h M_k Q_k M_kᵀ`` for the 15 rotated joints (h = k + 1).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.conventions import TOL, DegenerateHandError, FloatArray, Side, check_shape
from service.geometry.layout import (
    FINGER_JOINTS,
    HAND_PARENTS,
    K_OF_ROTATED,
    MIDDLE1,
    N_HAND,
    ROTATED,
    WRIST,
    check_side,
)
from service.geometry.skeleton import forward_kinematics

__all__ = [
    "flattening",
    "local_from_tbs",
    "minimal_rotation",
    "palm_forward",
    "palm_normal",
    "tbs_frames",
    "tbs_from_local",
    "tbs_world_frames",
]

_INDEX1 = int(FINGER_JOINTS[3, 0])
_PINKY1 = int(FINGER_JOINTS[2, 0])


def _unit_or_raise(v: FloatArray, what: str) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < TOL.degenerate):
        raise DegenerateHandError(f"{what} is degenerate (norm {float(np.min(n)):.3g})")
    out: FloatArray = v / n
    return out


def palm_normal(rest_pos: ArrayLike, side: str) -> FloatArray:
    """Dorsal palm normal (§2.8 step 2).

    ``n = normalise((p_Index1 − p_wrist) × (p_Pinky1 − p_wrist))``, negated for the right hand, so that it
    points to the back of the hand for both sides (+Y for a Y-up, palm-down T-pose).

    Args:
        rest_pos: ``(..., 21, 3) float64`` joint positions in hand order (rig units).
        side: ``"left"`` or ``"right"``.

    Returns:
        ``(..., 3) float64`` unit vectors.

    Raises:
        DegenerateHandError: wrist, Index1 and Pinky1 are collinear.
    """
    s: Side = check_side(side)
    p = check_shape(rest_pos, "... 21 3", "rest_pos")
    n = np.cross(p[..., _INDEX1, :] - p[..., WRIST, :], p[..., _PINKY1, :] - p[..., WRIST, :])
    n = _unit_or_raise(n, "palm normal (wrist, Index1, Pinky1 collinear)")
    out: FloatArray = -n if s == "right" else n
    return out


def palm_forward(rest_pos: ArrayLike, side: str) -> FloatArray:
    """Palm forward direction ``u = normalise(proj_n(p_Middle1 − p_wrist))`` (§2.8 step 3).

    Args:
        rest_pos: ``(..., 21, 3) float64`` joint positions in hand order.
        side: ``"left"`` or ``"right"``.

    Returns:
        ``(..., 3) float64`` unit vectors, orthogonal to :func:`palm_normal`.
    """
    p = check_shape(rest_pos, "... 21 3", "rest_pos")
    n = palm_normal(p, side)
    v = p[..., MIDDLE1, :] - p[..., WRIST, :]
    v = v - np.sum(v * n, axis=-1, keepdims=True) * n
    return _unit_or_raise(v, "palm forward direction (middle MCP along the palm normal)")


def tbs_frames(rest_pos: ArrayLike, bend: ArrayLike) -> FloatArray:
    """Rest TBS frames of the 20 finger joints (§2.2 step 10, §2.6).

    For each finger, ``t_j = normalise(x_{j+1} − x_j)`` (j = 0..2), ``t_3 = t_2``;
    ``b_j = normalise(b − (b·t_j) t_j)``; ``s_j = t_j × b_j``. No sign rule is applied to ``b``.

    Args:
        rest_pos: ``(..., 21, 3) float64`` rest positions in hand order (armature frame, rig units).
        bend: ``(..., 5, 3) float64`` one bend axis per finger (any length), broadcast against ``rest_pos``.

    Returns:
        ``M : (..., 20, 3, 3) float64``, columns (t, b, s), index k = 4f + j.

    Raises:
        DegenerateHandError: a zero-length bone or a bend axis parallel to a bone.
    """
    p = check_shape(rest_pos, "... 21 3", "rest_pos")
    b = check_shape(bend, "... 5 3", "bend")
    x = p[..., FINGER_JOINTS, :]  # (..., 5, 4, 3)
    t = _unit_or_raise(x[..., 1:, :] - x[..., :-1, :], "finger bone")  # (..., 5, 3, 3)
    t = np.concatenate([t, t[..., 2:3, :]], axis=-2)  # (..., 5, 4, 3)
    b = _unit_or_raise(b, "bend axis")[..., None, :]  # (..., 5, 1, 3)
    bj = b - np.sum(b * t, axis=-1, keepdims=True) * t  # (..., 5, 4, 3)
    nb = np.linalg.norm(bj, axis=-1, keepdims=True)
    if np.any(nb < 1e-6):
        raise DegenerateHandError("a bend axis is parallel to its finger's bone")
    bj = bj / nb
    s = np.cross(t, bj)
    m = np.stack([t, bj, s], axis=-1)  # (..., 5, 4, 3, 3) columns t, b, s
    return m.reshape((*m.shape[:-4], 20, 3, 3))


def _rodrigues(axis: FloatArray, angle: float) -> FloatArray:
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out: FloatArray = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)
    return out


def minimal_rotation(a: ArrayLike, b: ArrayLike, fallback_axis: ArrayLike | None = None) -> FloatArray:
    """The minimal rotation taking unit ``a`` to unit ``b`` (§2.8, with its two gotchas fixed).

    The angle is ``atan2(‖a × b‖, a·b)`` (not ``asin``), and when ``‖a × b‖ < TOL.nan_guard`` the result is
    the identity (parallel) or, for antiparallel vectors, a half turn about ``fallback_axis`` (identity if
    none is given).

    Args:
        a: ``(3,) float64`` unit vector.
        b: ``(3,) float64`` unit vector.
        fallback_axis: ``(3,)`` unit axis ⟂ a for the antiparallel case.

    Returns:
        ``(3, 3) float64`` rotation with ``R a = b``.
    """
    av = check_shape(a, "3", "a")
    bv = check_shape(b, "3", "b")
    c = np.cross(av, bv)
    sn = float(np.linalg.norm(c))
    cs = float(av @ bv)
    if sn < TOL.nan_guard:
        if cs > 0.0 or fallback_axis is None:
            return np.eye(3)
        ax = check_shape(fallback_axis, "3", "fallback_axis")
        return _rodrigues(ax / np.linalg.norm(ax), np.pi)
    return _rodrigues(c / sn, float(np.arctan2(sn, cs)))


def flattening(rest_offsets: ArrayLike, side: str) -> FloatArray:
    """The flattening rotations R (§2.8, ``BaseArmature.build_finger_frame``).

    Processing each finger in hand order and its joints j = 0, 1, 2: with ``d`` the current bone direction
    (FK with the current R), ``d' = normalise(proj_n(d))``, ``Δ = rot(d → d')``, and for the long fingers
    ``Δ ← rot(d' → u) ∘ Δ``; then ``R_h = G_hᵀ Δ G_h``. Gotchas fixed as §2.8 recommends: atan2, and the
    identity below ``‖d × d'‖ < 1e-8`` (planar procedural rigs). A bone exactly along ``n`` has no in-plane
    direction: a long finger is then rotated straight onto ``u`` and a thumb bone is left unchanged.

    Args:
        rest_offsets: ``(21, 3) float64`` hand-order rest offsets (armature frame, ``o_0`` ignored).
        side: ``"left"`` or ``"right"`` (palm-normal sign).

    Returns:
        ``R : (21, 3, 3) float64``; identity for the wrist and the tips.
    """
    s = check_side(side)
    off = check_shape(rest_offsets, "21 3", "rest_offsets").copy()
    off[WRIST] = 0.0
    eye = np.broadcast_to(np.eye(3), (N_HAND, 3, 3))
    rest = forward_kinematics(HAND_PARENTS, off, eye)[1]
    n = palm_normal(rest, s)
    u = palm_forward(rest, s)
    r = np.tile(np.eye(3), (N_HAND, 1, 1))
    for f in range(5):
        long_finger = f <= 3
        for j in range(3):
            h = int(FINGER_JOINTS[f, j])
            g, p = forward_kinematics(HAND_PARENTS, off, r)
            d = p[h + 1] - p[h]
            d = d / np.linalg.norm(d)
            dp = d - (d @ n) * n
            ndp = float(np.linalg.norm(dp))
            if ndp < TOL.nan_guard:
                if not long_finger:
                    continue
                delta = minimal_rotation(d, u)
            else:
                dp = dp / ndp
                delta = minimal_rotation(d, dp)
                if long_finger:
                    delta = minimal_rotation(dp, u, fallback_axis=n) @ delta
            gh = g[h]  # equals the parent's global rotation (R_h is still I)
            r[h] = gh.T @ delta @ gh
    return r


def _rotated_frames(r: FloatArray, m: FloatArray) -> tuple[FloatArray, FloatArray]:
    mk = m[..., K_OF_ROTATED, :, :]  # (..., 15, 3, 3)
    a = r[..., ROTATED, :, :] @ mk  # (..., 15, 3, 3) = R_h M_k
    return a, mk


def _sandwich(x: FloatArray, y: FloatArray, z: FloatArray) -> FloatArray:
    """``x @ y @ z`` for ``(..., 15, 3, 3)`` stacks, broadcast.

    When ``x`` and ``z`` are one rig's constants ``(15, 3, 3)``, the map ``y ↦ x y z`` is linear in
    ``vec(y)``: ``vec(x y z) = (x ⊗ zᵀ) vec(y)`` (row-major), so the whole batch is 15 BLAS products
    ``(N, 9) @ (9, 9)``.
    """
    if x.ndim != 3 or z.ndim != 3:
        out: FloatArray = x @ y @ z
        return out
    lead = y.shape[:-3]
    n = int(np.prod(lead, dtype=np.int64))
    kron = np.einsum("kij,klm->kjlim", x, z).reshape(15, 9, 9)  # vec_in (j,l) → vec_out (i,m)
    yv = y.reshape(n, 15, 9).transpose(1, 0, 2)  # (15, N, 9)
    res: FloatArray = (yv @ kron).transpose(1, 0, 2).reshape((*lead, 15, 3, 3))  # (..., 15, 3, 3)
    return res


def tbs_from_local(local_rot: ArrayLike, R: ArrayLike, M: ArrayLike) -> FloatArray:
    """Hand-local rotations → TBS rotations (§2.7): ``Q_k = (R_h M_k)ᵀ L_h M_k`` for the 15 rotated joints.

    Args:
        local_rot: ``(..., 21, 3, 3) float64`` hand-local rotations L (wrist and tips are ignored).
        R: ``(21, 3, 3)`` or ``(..., 21, 3, 3) float64`` flattening (§2.8), broadcast.
        M: ``(20, 3, 3)`` or ``(..., 20, 3, 3) float64`` rest TBS frames (§2.6), broadcast.

    Returns:
        ``Q : (..., 5, 3, 3, 3) float64`` indexed (finger, joint j = 0..2, 3, 3), in TBS coordinates
        (x twist, y bend, z splay).
    """
    lr = check_shape(local_rot, "... 21 3 3", "local_rot")
    r = check_shape(R, "... 21 3 3", "R")
    m = check_shape(M, "... 20 3 3", "M")
    a, mk = _rotated_frames(r, m)
    q = _sandwich(np.swapaxes(a, -1, -2), lr[..., ROTATED, :, :], mk)  # (..., 15, 3, 3)
    return q.reshape((*q.shape[:-3], 5, 3, 3, 3))


def local_from_tbs(Q: ArrayLike, R: ArrayLike, M: ArrayLike) -> FloatArray:
    """TBS rotations → hand-local rotations (§2.7): ``L_h = R_h M_k Q_k M_kᵀ``; wrist and tips identity.

    Args:
        Q: ``(..., 5, 3, 3, 3) float64`` TBS rotations (finger, joint j = 0..2).
        R: ``(21, 3, 3)`` or ``(..., 21, 3, 3) float64`` flattening (§2.8), broadcast.
        M: ``(20, 3, 3)`` or ``(..., 20, 3, 3) float64`` rest TBS frames (§2.6), broadcast.

    Returns:
        ``L : (..., 21, 3, 3) float64`` hand-local rotations.
    """
    q = check_shape(Q, "... 5 3 3 3", "Q")
    r = check_shape(R, "... 21 3 3", "R")
    m = check_shape(M, "... 20 3 3", "M")
    a, mk = _rotated_frames(r, m)
    q15 = q.reshape((*q.shape[:-4], 15, 3, 3))
    lk = _sandwich(a, q15, np.swapaxes(mk, -1, -2))  # (..., 15, 3, 3)
    out = np.zeros((*lk.shape[:-3], N_HAND, 3, 3), dtype=np.float64)
    out[..., :, 0, 0] = out[..., :, 1, 1] = out[..., :, 2, 2] = 1.0
    out[..., ROTATED, :, :] = lk
    return out


def tbs_world_frames(global_rot: ArrayLike, M: ArrayLike) -> FloatArray:
    """World TBS frames of the 20 finger joints, ``F_k = G_h(k) M_k`` (§3).

    Args:
        global_rot: ``(..., 21, 3, 3) float64`` global rotations from FK.
        M: ``(20, 3, 3)`` or ``(..., 20, 3, 3) float64``, broadcast.

    Returns:
        ``F : (..., 20, 3, 3) float64``, columns (t, b, s) in the world frame.
    """
    g = check_shape(global_rot, "... 21 3 3", "global_rot")
    m = check_shape(M, "... 20 3 3", "M")
    out: FloatArray = g[..., 1:, :, :] @ m
    return out
