"""Semantic refinement: the target pose whose ASM points the way the source's does (method-spec §9, §4).

The network reconstructs the target's rotations from the source's ASM in one pass; its semantic loss (§6.2)
is what it learned to minimise on average. This pass minimises it for the clip at hand: per frame,
Levenberg–Marquardt on the 45 TBS Euler angles (§6.3), inside the given bounds, of

    Σ_{k, m} ‖û_B(k, m) − û_A(k, m)‖² = Σ 2 (1 − cos)

over every ASM vector (§4.2: 380 finger pairs off the diagonal, 180 palm pairs; ``û`` the unit direction),
so it climbs exactly the cosines that S_finger and S_palm (§7.1) average. It is the code's
``TBSOptimizer`` (§9) with a second-order solver instead of Adam and the limits as hard bounds instead of a
penalty. models/ceiling.py runs it to convergence to measure how high S_finger can go; the service runs a
few iterations from the network's output (``semantic_refinement``, off by default: ≈ 1 ms per frame, hand
and iteration).

Jacobian (analytic; tests/geometry/test_semantic.py checks the normal equations built from it against finite
differences): an angle about the world axis ``w`` at joint ``c`` moves the points downstream by
``w × (p − c)`` and turns the frames of its joint and of those downstream, so
``∂D_{k,m} = (s_m − s_k) F_kᵀ (w × (p_m − c)) / σ`` with ``s_m`` = 1 if point m moves and ``s_k`` = 1 if
frame k turns (a pair that moves rigidly does not change).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.asm import _ANCHOR_MAP, DF_CHANNELS, asm_features
from service.geometry.conventions import TOL, BoolArray, FloatArray, check_shape
from service.geometry.hand import ROTATED, HandModel
from service.geometry.kinematics import MOVES, joint_axes, pose_from_angles

__all__ = ["SemanticRefinement", "asm_vectors", "normal_equations", "optimise_asm", "residuals"]


@dataclass(frozen=True)
class SemanticRefinement:
    """Settings of the service's semantic pass (:func:`optimise_asm` from the network's output).

    Attributes:
        iterations: Levenberg–Marquardt iterations (chosen on the validation rigs: S_finger 0.9793 / 0.9803 /
            0.9813 / 0.9824 after 3 / 5 / 8 / 12, at a cost linear in the count).
        smooth_seconds, same_pose: the corrections' temporal smoothing, as
            :func:`service.geometry.refine.smooth_corrections`.
    """

    iterations: int = 5
    smooth_seconds: float = 0.05
    same_pose: float = 0.2


# s_m − s_k for ASM frame k (0..19), point m (20 joints, 9 anchors), rotated joint q (0..14)
_MOVES = np.vstack([MOVES[1:], np.zeros((9, 15), dtype=bool)]).astype(np.float64)  # the anchors never move
_ROTATES = _MOVES[:20].copy()  # frame k turns with q: k's joint is q's or downstream of it
_ROTATES[ROTATED - 1, np.arange(15)] = 1.0
_OFF_DIAGONAL = np.ones((20, 29))
_OFF_DIAGONAL[np.arange(20), np.arange(20)] = 0.0
_SIGN_QMK = np.repeat(
    np.transpose((_MOVES[None] - _ROTATES[:, None]) * _OFF_DIAGONAL[..., None], (2, 1, 0)), 3, axis=0
)[..., None].astype(np.float32)
"""``(45, 29, 20, 1)``: ``s_m − s_k`` in :func:`normal_equations`' ``(q, m, k)`` order (q = the 45 angles),
0 on the diagonal."""


def asm_vectors(flat: ArrayLike) -> FloatArray:
    """``(N, 1740)`` ASM (§5.1 layout) → ``(N, 20, 29, 3)``: frame k, point m (20 joints, then 9 anchors)."""
    f = check_shape(flat, "N 1740", "flat")
    n = len(f)
    out: FloatArray = np.concatenate(
        [f[:, :DF_CHANNELS].reshape(n, 20, 20, 3), f[:, DF_CHANNELS:].reshape(n, 20, 9, 3)], axis=2
    )
    return out


def _unit(D: FloatArray) -> tuple[FloatArray, FloatArray]:
    norm = np.linalg.norm(D, axis=-1, keepdims=True)
    return D / np.maximum(norm, TOL.normalize_eps), norm


Pose = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
"""``(Q, G, p, û_B, ‖D_B‖)`` of a batch of angles."""


def residuals(model: HandModel, ang: FloatArray, u_src: FloatArray) -> tuple[FloatArray, Pose]:
    """``(N, 20, 29, 3)`` residuals ``û_B − û_A`` (0 on the diagonal) of angles ``(N, 5, 3, 3)`` and the pose
    they were computed at; ``u_src (N, 20, 29, 3)`` the source's unit ASM vectors."""
    Q, G, p = pose_from_angles(model, ang)
    u, norm = _unit(asm_vectors(asm_features(G, p, model.M)))
    return (u - u_src) * _OFF_DIAGONAL[..., None], (Q, G, p, u, norm)


def normal_equations(
    model: HandModel, ang: FloatArray, pose: Pose, r: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``JᵀJ (N, 45, 45)`` and ``Jᵀr (N, 45, 1)`` of the residuals ``r (N, 20, 29, 3)`` at ``pose``, without
    forming the projected Jacobian ``J = ∂û/∂θ``.

    With ``dD = ∂D/∂θ`` (module docstring) and ``a = û·dD``, ``∂û = (dD − û a) / |D|``, so over each vector's
    three components ``∂û·∂û' = (dD·dD' − a a') / |D|²`` and ``∂û·r = (dD·r − a (û·r)) / |D|``: two matrix
    products. ``a`` is ``s (F_k û)ᵀ (w × (p_m − c))``, ``F_k û`` the world direction from joint k to point
    m. The products run in float32 (they only steer the step; the costs that accept it are float64)."""
    Q, G, p, u, norm = pose
    n = len(ang)
    axes = joint_axes(model, ang, Q, G).reshape(n, 45, 3)  # world axis of every Euler angle
    pn = (p - p[:, :1]) / model.sigma  # wrist-relative, σ units (as the ASM)
    pts = np.concatenate([pn[:, 1:], np.einsum("ah,nhx->nax", _ANCHOR_MAP, pn)], axis=1)  # (N, 29, 3)
    pivot = np.repeat(pn[:, ROTATED], 3, axis=1)  # (N, 45, 3)
    moved = np.cross(axes[:, :, None, :], pts[:, None, :, :] - pivot[:, :, None, :])  # (N, 45, 29, 3)
    frames = G[:, 1:] @ model.M  # (N, 20, 3, 3): F_k, columns t, b, s
    inv = 1.0 / np.maximum(np.swapaxes(norm, 1, 2), TOL.normalize_eps)  # (N, 29, 20, 1)
    # dD / |D| in (q, m, k, c) order: F_kᵀ (w × (p_m − c)), one batched product per frame
    frames32 = np.swapaxes(frames, 1, 2).reshape(n, 3, 60).astype(np.float32)  # F_k as (x, (k, c))
    dD = (moved.astype(np.float32).reshape(n, 45 * 29, 3) @ frames32).reshape(n, 45, 29, 20, 3)
    dD *= _SIGN_QMK
    dD *= inv.astype(np.float32)[:, None]
    # a / |D|: the world direction k → m against w × (p_m − c), per point m a (45, 3) × (3, 20) product
    world_mk = (frames[:, None] @ np.swapaxes(u, 1, 2)[..., None])[..., 0]  # (N, 29, 20, 3): F_k û
    a = np.swapaxes(moved, 1, 2) @ np.swapaxes(world_mk, 2, 3)  # (N, 29, 45, 20)
    a = np.swapaxes(a, 1, 2) * _SIGN_QMK[..., 0] * inv[..., 0][:, None]  # (N, 45, 29, 20)
    flat_d, flat_a = dD.reshape(n, 45, 1740), a.astype(np.float32).reshape(n, 45, 580)
    JtJ = flat_d @ np.swapaxes(flat_d, 1, 2) - flat_a @ np.swapaxes(flat_a, 1, 2)
    r_mk = np.swapaxes(r, 1, 2)  # (N, 29, 20, 3)
    ur = np.einsum("nkmc,nkmc->nmk", u, r)  # û·r per vector, (N, 29, 20)
    Jtr = flat_d @ r_mk.reshape(n, 1740, 1).astype(np.float32) - flat_a @ ur.reshape(n, 580, 1).astype(
        np.float32
    )
    return JtJ.astype(np.float64), Jtr.astype(np.float64)


def optimise_asm(
    model: HandModel,
    angles: ArrayLike,
    src_asm: ArrayLike,
    bounds: tuple[ArrayLike, ArrayLike],
    iterations: int,
    chunk: int = 16,
) -> tuple[FloatArray, FloatArray]:
    """Maximise the ASM cosines against the source, frame by frame, inside ``bounds`` (module docstring).

    Args:
        model: the target hand.
        angles: ``(T, 5, 3, 3) float64`` starting TBS Euler angles (radians), inside ``bounds``.
        src_asm: ``(T, 1740)`` the source's flat ASM (§5.1 layout; on the target's side: mirrored with
            :func:`service.geometry.mirror.mirror_asm_flat` when the sides differ).
        bounds: ``(low, high)``, each ``(5, 3, 3)`` or ``(T, 5, 3, 3)`` radians.
        iterations: Levenberg–Marquardt iterations (damping ×10 after a rejected step, ÷3 after an
            accepted one).
        chunk: frames solved together (the float32 ``dD`` is ≈ 0.3 MB per frame; 4 and 16 frames measured
            the same speed, 64 a third slower).

    Returns:
        ``(T, 5, 3, 3)`` angles and ``(T,)`` their costs ``Σ ‖û_B − û_A‖²``.
    """
    ang = check_shape(angles, "T 5 3 3", "angles").copy()
    src = check_shape(src_asm, "T 1740", "src_asm")
    low = np.broadcast_to(np.asarray(bounds[0], dtype=np.float64), ang.shape)
    high = np.broadcast_to(np.asarray(bounds[1], dtype=np.float64), ang.shape)
    cost = np.zeros(len(ang))
    u_src = _unit(asm_vectors(src))[0]
    for s in range(0, len(ang), chunk):
        sl = slice(s, s + chunk)
        ang[sl], cost[sl] = _solve(model, ang[sl], u_src[sl], low[sl], high[sl], iterations)
    return ang, cost


def _solve(
    model: HandModel, ang: FloatArray, u_src: FloatArray, lo: FloatArray, hi: FloatArray, iterations: int
) -> tuple[FloatArray, FloatArray]:
    n = len(ang)
    lam = np.full(n, 1e-2)
    r, pose = residuals(model, ang, u_src)
    cost = np.sum(r**2, axis=(1, 2, 3))
    for _ in range(iterations):
        JtJ, g = normal_equations(model, ang, pose, r)
        cand = np.clip(
            ang - np.linalg.solve(JtJ + lam[:, None, None] * np.eye(45), g).reshape(ang.shape), lo, hi
        )
        rc, pose_c = residuals(model, cand, u_src)
        cost_c = np.sum(rc**2, axis=(1, 2, 3))
        better = cost_c < cost
        ang[better], r[better], cost[better] = cand[better], rc[better], cost_c[better]
        q, G, p, u, norm = (np.where(_lead(better, x), xc, x) for x, xc in zip(pose, pose_c, strict=True))
        pose = (q, G, p, u, norm)
        lam = np.where(better, lam / 3.0, lam * 10.0)
    return ang, cost


def _lead(mask: BoolArray, x: FloatArray) -> BoolArray:
    """``(N,)`` mask shaped to broadcast against ``x (N, ...)``."""
    return mask.reshape(-1, *[1] * (x.ndim - 1))
