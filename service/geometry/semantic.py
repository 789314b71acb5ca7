"""Semantic refinement: the target pose whose ASM points the way the source's does (method-spec §9, §4).

The network reconstructs the target's rotations from the source's ASM in one pass; its semantic loss (§6.2)
is what it learned to minimise on average. This pass minimises it for the clip at hand: per frame,
Levenberg–Marquardt on the 45 TBS Euler angles (§6.3), inside the given bounds, of

    Σ_{k, m} ‖û_B(k, m) − û_A(k, m)‖² = Σ 2 (1 − cos)

over every ASM vector (§4.2: 380 finger pairs off the diagonal, 180 palm pairs; ``û`` the unit direction),
so it climbs exactly the cosines that S_finger and S_palm (§7.1) average. It is the code's
``TBSOptimizer`` (§9) with a second-order solver instead of Adam and the limits as hard bounds instead of a
penalty. models/ceiling.py runs it to convergence to measure how high S_finger can go; the service runs a
few iterations from the network's output (``semantic_refinement``, off by default: its cost grows with the
frames, hands and iterations; docs/api.md), with the contact refinement's objective added
(:class:`SemanticRefinement` ``contact_weight``).

Jacobian (analytic; tests/geometry/test_semantic.py checks the normal equations built from it against finite
differences): an angle about the world axis ``w`` at joint ``c`` moves the points downstream by
``w × (p − c)`` and turns the frames of its joint and of those downstream, so
``∂D_{k,m} = (s_m − s_k) F_kᵀ (w × (p_m − c)) / σ`` with ``s_m`` = 1 if point m moves and ``s_k`` = 1 if
frame k turns (a pair that moves rigidly does not change).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from service.geometry.asm import _ANCHOR_MAP, DF_CHANNELS, asm_features
from service.geometry.contact_objective import ContactTerms
from service.geometry.conventions import TOL, BoolArray, FloatArray, IntArray, check_shape, cross
from service.geometry.hand import ROTATED
from service.geometry.kinematics import Hands, joint_axes, pose_from_angles, take
from service.geometry.tbs import local_from_tbs

__all__ = [
    "SemanticRefinement",
    "asm_cost",
    "asm_vectors",
    "interpolate_keys",
    "key_frames",
    "normal_equations",
    "optimise_asm",
    "residuals",
]


@dataclass(frozen=True)
class SemanticRefinement:
    """Settings of the service's semantic pass (:func:`optimise_asm` from the chosen start).

    Attributes:
        iterations: Levenberg–Marquardt iterations. From the better of the network, TBS Copy and direction
            copy (:func:`service.geometry.refine.constrain_hands`) 3 reach what 10 did from the network
            alone on hand-authored poses (docs/api.md has the measurements); the cost is linear in the count.
        key_fps: frames solved per second of clip (:func:`key_frames`), also where the start is chosen; the
            frames between get their corrections interpolated.
        smooth_seconds, same_pose: the corrections' temporal smoothing, as
            :func:`service.geometry.refine.smooth_corrections`; a source joint turning by more than
            ``same_pose`` (radians) in one frame also makes both frames keys.
        contact_weight: weight of the contact refinement's objective added to the ASM's
            (:class:`~service.geometry.contact_objective.ContactTerms`; 0 or without the contact pass: off),
            so that this pass does not open the contacts that the contact pass after it has to close again.
            Chosen on two validation motion sets (5 fps, the contact pass after it): contact F1 0.832 / 0.892
            without, 0.854 / 0.908 with 30, 0.847 / 0.898 with 100; S_finger +0.0004 on both.
    """

    iterations: int = 3
    key_fps: float = 5.0
    smooth_seconds: float = 0.05
    same_pose: float = 0.2
    contact_weight: float = 30.0


def key_frames(src_angles: ArrayLike, fps: float, key_fps: float, same_pose: float) -> IntArray:
    """The frames a refinement solves first or alone, ``(K,)`` sorted: one every ``1 / key_fps`` s (every
    frame of a clip at ``key_fps`` or slower), the last, and both frames around each jump of the source (a
    joint of ``src_angles (T, 5, 3, 3)`` turning by more than ``same_pose`` radians in one frame), so that
    corrections are only interpolated across smooth motion and never between unrelated poses."""
    a = check_shape(src_angles, "T 5 3 3", "src_angles")
    step = max(1, int(fps / key_fps))
    jumps = np.flatnonzero(np.abs(np.diff(a, axis=0)).max(axis=(1, 2, 3), initial=0.0) > same_pose)
    out: IntArray = np.unique(np.r_[np.arange(0, len(a), step), len(a) - 1, jumps, jumps + 1])
    return out


def interpolate_keys(keys: IntArray, values: FloatArray, frames: int) -> FloatArray:
    """Values at the sorted frames ``keys (K,)`` (``values (K, ...)``, the first and last frame among them)
    linearly interpolated to all ``frames``: ``(frames, ...)``."""
    if len(keys) == frames:
        return values
    t = np.arange(frames)
    right = np.clip(np.searchsorted(keys, t), 1, len(keys) - 1)
    left = right - 1
    w = ((t - keys[left]) / (keys[right] - keys[left])).reshape(-1, *[1] * (values.ndim - 1))
    out: FloatArray = (1.0 - w) * values[left] + w * values[right]
    return out


_OFF_DIAGONAL = np.ones((20, 29))
_OFF_DIAGONAL[np.arange(20), np.arange(20)] = 0.0


def _finger_signs() -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``s_m − s_k`` (module docstring) in :func:`normal_equations`' two row sets, for the 9 angles ``i`` of
    finger ``f`` (joint ``i // 3``): ``(f, i, kk, 1, m)`` for the vectors from f's frames ``4f + kk`` to every
    point ``m``, and ``(f, i, k, 1, mm)`` for the vectors from the other fingers' frames ``k`` to f's points
    ``4f + mm`` (0 for f's own frames, which the first set holds). The diagonal ``m = k`` is 0."""
    joint = np.arange(9) // 3
    moves = (np.arange(4)[None, :] > joint[:, None]).astype(np.float64)  # (i, mm): point mm moves
    turns = (np.arange(4)[None, :] >= joint[:, None]).astype(np.float64)  # (i, kk): frame kk turns
    frame_rows = np.zeros((5, 9, 4, 29))
    point_rows = np.zeros((5, 9, 20, 4))
    for f in range(5):
        own = slice(4 * f, 4 * f + 4)
        frame_rows[f] = -turns[:, :, None]  # points of other fingers and the anchors never move with f
        frame_rows[f, :, :, own] = moves[:, None, :] - turns[:, :, None]
        frame_rows[f, :, np.arange(4), 4 * f + np.arange(4)] = 0.0
        point_rows[f] = moves[:, None, :]
        point_rows[f, :, own] = 0.0
    return frame_rows[:, :, :, None].astype(np.float32), point_rows[:, :, :, None].astype(np.float32)


_FRAME_ROW_SIGNS, _POINT_ROW_SIGNS = _finger_signs()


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


def residuals(model: Hands, ang: FloatArray, u_src: FloatArray) -> tuple[FloatArray, Pose]:
    """``(N, 20, 29, 3)`` residuals ``û_B − û_A`` (0 on the diagonal) of angles ``(N, 5, 3, 3)`` and the pose
    they were computed at; ``u_src (N, 20, 29, 3)`` the source's unit ASM vectors."""
    Q, G, p = pose_from_angles(model, ang)
    u, norm = _unit(asm_vectors(asm_features(G, p, model.M)))
    return (u - u_src) * _OFF_DIAGONAL[..., None], (Q, G, p, u, norm)


def normal_equations(
    model: Hands, ang: FloatArray, pose: Pose, r: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``JᵀJ (N, 45, 45)`` and ``Jᵀr (N, 45, 1)`` of the residuals ``r (N, 20, 29, 3)`` at ``pose``, without
    forming the projected Jacobian ``J = ∂û/∂θ``.

    With ``dD = ∂D/∂θ`` (module docstring) and ``a = û·dD``, ``∂û = (dD − û a) / |D|``, so over each vector's
    three components ``∂û·∂û' = (dD·dD' − a a') / |D|²`` and ``∂û·r = (dD·r − a (û·r)) / |D|``.

    ``J`` is block-sparse by finger: vector ``(k, m)`` moves only with the angles of k's finger and of m's
    (the anchors never move). So, per finger ``f`` and its 9 angles, two row sets: the vectors from f's 4
    frames to all 29 points ("frame rows") and those from the other fingers' frames to f's 4 points ("point
    rows"). JᵀJ's block (f, f) sums both sets' products; block (f, g) pairs f's frame rows towards g's points
    with g's point rows from f's frames, plus the transpose of (g, f): ≈ 1/9 of the dense products. They run
    in float32 (they only steer the step; the costs that accept it are float64)."""
    Q, G, p, u, norm = pose
    n = len(ang)
    f32 = np.float32
    axes = joint_axes(model, ang, Q, G).reshape(n, 5, 9, 3, 1).astype(f32)  # world axis of every angle
    pn = (p - p[:, :1]) / np.reshape(model.sigma, (-1, 1, 1))  # wrist-relative, σ units (as the ASM)
    pts = np.concatenate([pn[:, 1:], np.einsum("ah,nhx->nax", _ANCHOR_MAP, pn)], axis=1)  # (N, 29, 3)
    pts = np.swapaxes(pts, 1, 2).astype(f32)  # (N, xyz, 29)
    pivot = np.repeat(pn[:, ROTATED], 3, axis=1).reshape(n, 5, 9, 3, 1).astype(f32)
    own_pts = pts[:, :, :20].reshape(n, 3, 5, 4).transpose(0, 2, 1, 3)[:, :, None]  # (N, 5, 1, xyz, 4)
    moved = cross(axes, pts[:, None, None] - pivot, axis=-2)  # (N, f, i, xyz, 29): w × (p_m − c)
    moved_own = cross(axes, own_pts - pivot, axis=-2)  # (N, f, i, xyz, 4): the same for f's own points
    frames_t = np.swapaxes(G[:, 1:] @ model.M, -1, -2).astype(f32)  # (N, 20, c, xyz): F_kᵀ
    inv = (1.0 / np.maximum(norm[..., 0], TOL.normalize_eps)).astype(f32)  # (N, 20 k, 29 m)
    # dD / |D| = (s_m − s_k) F_kᵀ (w × (p_m − c)) / |D|, the two row sets
    d_fr = (frames_t.reshape(n, 5, 1, 12, 3) @ moved).reshape(n, 5, 9, 4, 3, 29)  # (N, f, i, kk, c, m)
    d_fr *= _FRAME_ROW_SIGNS * inv.reshape(n, 5, 1, 4, 1, 29)
    d_pt = (frames_t.reshape(n, 1, 1, 60, 3) @ moved_own).reshape(n, 5, 9, 20, 3, 4)  # (N, f, i, k, c, mm)
    d_pt *= _POINT_ROW_SIGNS * inv[:, :, :20].reshape(n, 20, 5, 4).transpose(0, 2, 1, 3)[:, :, None, :, None]
    # a / |D| = û · dD / |D|, û in the same row orders
    uf = u.astype(f32)
    u_fr = uf.reshape(n, 5, 4, 29, 3).transpose(0, 1, 2, 4, 3)[:, :, None]  # (N, f, 1, kk, c, m)
    u_pt = uf[:, :, :20].reshape(n, 20, 5, 4, 3).transpose(0, 2, 1, 4, 3)[:, :, None]  # (N, f, 1, k, c, mm)
    a_fr = np.einsum("nfikcm,nfzkcm->nfikm", d_fr, u_fr)  # (N, f, i, kk, m)
    a_pt = np.einsum("nfikcm,nfzkcm->nfikm", d_pt, u_pt)  # (N, f, i, k, mm)
    rows = (d_fr.reshape(n, 5, 9, 348), d_pt.reshape(n, 5, 9, 240))
    a_rows = (a_fr.reshape(n, 5, 9, 116), a_pt.reshape(n, 5, 9, 80))
    diagonal = sum(x @ _t(x) for x in rows) - sum(x @ _t(x) for x in a_rows)  # (N, f, 9, 9)
    # block (f, g): f's frame rows towards g's points · g's point rows from f's frames, in (kk, c, mm) order
    towards = d_fr[..., :20].reshape(n, 5, 9, 4, 3, 5, 4).transpose(0, 1, 5, 2, 3, 4, 6)
    back = d_pt.reshape(n, 5, 9, 5, 4, 3, 4).transpose(0, 3, 1, 2, 4, 5, 6)  # (N, f, g, 9, kk, c, mm) both
    a_towards = a_fr[..., :20].reshape(n, 5, 9, 4, 5, 4).transpose(0, 1, 4, 2, 3, 5)
    a_back = a_pt.reshape(n, 5, 9, 5, 4, 4).transpose(0, 3, 1, 2, 4, 5)  # (N, f, g, 9, kk, mm) both
    between = _flat(towards) @ _t(_flat(back)) - _flat(a_towards) @ _t(_flat(a_back))  # (N, f, g, 9, 9)
    blocks = between + np.swapaxes(_t(between), 1, 2)
    blocks[:, np.arange(5), np.arange(5)] += diagonal
    JtJ = blocks.transpose(0, 1, 3, 2, 4).reshape(n, 45, 45)
    rf = r.astype(f32)
    ur = np.einsum("nkmc,nkmc->nkm", uf, rf)  # û·r per vector, (N, 20, 29)
    r_fr = rf.reshape(n, 5, 4, 29, 3).transpose(0, 1, 2, 4, 3).reshape(n, 5, 348, 1)
    r_pt = rf[:, :, :20].reshape(n, 20, 5, 4, 3).transpose(0, 2, 1, 4, 3).reshape(n, 5, 240, 1)
    ur_pt = ur[:, :, :20].reshape(n, 20, 5, 4).transpose(0, 2, 1, 3).reshape(n, 5, 80, 1)
    Jtr = rows[0] @ r_fr + rows[1] @ r_pt - a_rows[0] @ ur.reshape(n, 5, 116, 1) - a_rows[1] @ ur_pt
    return JtJ.astype(np.float64), Jtr.reshape(n, 45, 1).astype(np.float64)


def _t(x: NDArray[np.float32]) -> NDArray[np.float32]:
    return np.swapaxes(x, -1, -2)


def _flat(x: NDArray[np.float32]) -> NDArray[np.float32]:
    """``(N, f, g, 9, ...)`` → ``(N, f, g, 9, rows)``."""
    return x.reshape(*x.shape[:4], -1)


def asm_cost(model: Hands, Q: ArrayLike, src_asm: ArrayLike) -> FloatArray:
    """The semantic pass's cost ``Σ ‖û_B − û_A‖²`` of each frame of TBS rotations ``Q (T, 5, 3, 3, 3)`` posed
    on ``model`` against the source's flat ASM ``(T, 1740)`` (on the target's side): ``(T,) float64``."""
    q = check_shape(Q, "T 5 3 3 3", "Q")
    src = check_shape(src_asm, "T 1740", "src_asm")
    G, p = model.fk(local_from_tbs(q, model.R, model.M))
    u = _unit(asm_vectors(asm_features(G, p, model.M)))[0]
    r = (u - _unit(asm_vectors(src))[0]) * _OFF_DIAGONAL[..., None]
    out: FloatArray = np.sum(r**2, axis=(1, 2, 3))
    return out


def optimise_asm(
    model: Hands,
    angles: ArrayLike,
    src_asm: ArrayLike,
    bounds: tuple[ArrayLike, ArrayLike],
    iterations: int,
    chunk: int = 16,
    contacts: ContactTerms | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Maximise the ASM cosines against the source, frame by frame, inside ``bounds`` (module docstring).

    Args:
        model: the target hand, or each frame's (:class:`~service.geometry.kinematics.HandBatch`).
        angles: ``(T, 5, 3, 3) float64`` starting TBS Euler angles (radians), inside ``bounds``.
        src_asm: ``(T, 1740)`` the source's flat ASM (§5.1 layout; on the target's side: mirrored with
            :func:`service.geometry.mirror.mirror_asm_flat` when the sides differ).
        bounds: ``(low, high)``, each ``(5, 3, 3)`` or ``(T, 5, 3, 3)`` radians.
        iterations: Levenberg–Marquardt iterations (damping ×10 after a rejected step, ÷3 after an
            accepted one).
        chunk: frames solved together (the cost per frame and iteration is flat from 16 to 128 frames and
            higher below).
        contacts: the contact objective of these ``T`` frames, added to the ASM's (:class:`ContactTerms`).

    Returns:
        ``(T, 5, 3, 3)`` angles and ``(T,)`` their costs ``Σ ‖û_B − û_A‖²`` (plus the contact terms').
    """
    ang = check_shape(angles, "T 5 3 3", "angles").copy()
    src = check_shape(src_asm, "T 1740", "src_asm")
    low = np.broadcast_to(np.asarray(bounds[0], dtype=np.float64), ang.shape)
    high = np.broadcast_to(np.asarray(bounds[1], dtype=np.float64), ang.shape)
    cost = np.zeros(len(ang))
    u_src = _unit(asm_vectors(src))[0]
    for s in range(0, len(ang), chunk):
        sl = slice(s, s + chunk)
        frames = take(model, np.arange(len(ang))[sl])
        terms = None if contacts is None else contacts.take(sl)
        ang[sl], cost[sl] = _solve(frames, ang[sl], u_src[sl], low[sl], high[sl], iterations, terms)
    return ang, cost


def _solve(
    model: Hands,
    ang: FloatArray,
    u_src: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    iterations: int,
    contacts: ContactTerms | None,
) -> tuple[FloatArray, FloatArray]:
    def cost_of(r: FloatArray, pose: Pose) -> FloatArray:
        out: FloatArray = np.sum(r**2, axis=(1, 2, 3))
        return out if contacts is None else out + contacts.cost(model, pose[2])

    n = len(ang)
    lam = np.full(n, 1e-2)
    r, pose = residuals(model, ang, u_src)
    cost = cost_of(r, pose)
    for _ in range(iterations):
        JtJ, g = normal_equations(model, ang, pose, r)
        if contacts is not None:
            JtJ_c, g_c = contacts.normal_equations(model, ang, *pose[:3])
            JtJ, g = JtJ + JtJ_c, g + g_c
        cand = np.clip(
            ang - np.linalg.solve(JtJ + lam[:, None, None] * np.eye(45), g).reshape(ang.shape), lo, hi
        )
        rc, pose_c = residuals(model, cand, u_src)
        cost_c = cost_of(rc, pose_c)
        better = cost_c < cost
        ang[better], r[better], cost[better] = cand[better], rc[better], cost_c[better]
        q, G, p, u, norm = (np.where(_lead(better, x), xc, x) for x, xc in zip(pose, pose_c, strict=True))
        pose = (q, G, p, u, norm)
        lam = np.where(better, lam / 3.0, lam * 10.0)
    return ang, cost


def _lead(mask: BoolArray, x: FloatArray) -> BoolArray:
    """``(N,)`` mask shaped to broadcast against ``x (N, ...)``."""
    return mask.reshape(-1, *[1] * (x.ndim - 1))
