"""The anatomy-based semantic matrix, ASM (method-spec §4), its flat network layout (§5.1) and the
semantic weights (§4.3).

For every frame and finger joint k (world TBS frame ``F_k = G_h(k) M_k``, position ``p_k``):

* ``D^F_{k,m} = F_kᵀ (p_m − p_k) / σ`` for the 20 finger joints m  → ``(..., 20, 20, 3)``;
* ``D^P_{k,n} = F_kᵀ (a_n − p_k) / σ`` for the 9 palm anchors n   → ``(..., 20, 9, 3)``;

with ``σ = ‖p_Middle1 − p_wrist‖`` of the same frame. Components are (twist, bend, splay) of frame k. The
diagonal ``D^F_{k,k}`` is exactly 0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from service.geometry import native
from service.geometry.conventions import TOL, DegenerateHandError, FloatArray, ShapeError, check_shape
from service.geometry.hand import FINGER_ROOTS, MIDDLE1, WRIST, HandModel

__all__ = [
    "ASM_CHANNELS",
    "DF_CHANNELS",
    "DP_CHANNELS",
    "LAMBDA_UNWEIGHTED",
    "asm",
    "asm_features",
    "asm_flat",
    "asm_from_local",
    "asm_unflat",
    "hand_features",
    "hand_size",
    "palm_anchors",
    "semantic_weights",
]

DF_CHANNELS = 1200
"""20 × 20 × 3 finger-term channels, channel ``(k·20 + m)·3 + c`` (§5.1)."""
DP_CHANNELS = 540
"""20 × 9 × 3 palm-term channels, channel ``1200 + (k·9 + n)·3 + c`` (§5.1)."""
ASM_CHANNELS = DF_CHANNELS + DP_CHANNELS

LAMBDA_UNWEIGHTED = 0.05
"""``lambda_rf_unweighted``, the constant added to the softmin weights (§4.3)."""

# Palm anchors (§4.1) as a (9, 21) linear map of the 21 joint positions.
_ANCHOR_MAP = np.zeros((9, 21), dtype=np.float64)
for _f in range(4):
    _r = int(FINGER_ROOTS[_f])
    _ANCHOR_MAP[_f, WRIST], _ANCHOR_MAP[_f, _r] = 2.0 / 3.0, 1.0 / 3.0
    _ANCHOR_MAP[4 + _f, WRIST], _ANCHOR_MAP[4 + _f, _r] = 1.0 / 3.0, 2.0 / 3.0
_ANCHOR_MAP[8, WRIST] = _ANCHOR_MAP[8, int(FINGER_ROOTS[4])] = 0.5
_ANCHOR_MAP.setflags(write=False)
_DIAG = np.arange(20)


def palm_anchors(pos: ArrayLike) -> FloatArray:
    """The 9 palm anchors (§4.1) from posed joints.

    Anchors 0..3 (middle, ring, pinky, index) are ``(2/3) p_w + (1/3) p_{f,0}``, 4..7 are
    ``(1/3) p_w + (2/3) p_{f,0}``, 8 is ``(p_w + p_Thumb1) / 2``.

    Args:
        pos: ``(..., 21, 3) float64`` joint positions in hand order (any units).

    Returns:
        ``(..., 9, 3) float64`` in the same units.
    """
    p = check_shape(pos, "... 21 3", "pos")
    out: FloatArray = _ANCHOR_MAP @ p  # (..., 9, 3)
    return out


def hand_size(pos: ArrayLike) -> FloatArray:
    """Per-frame hand size ``σ = ‖p_Middle1 − p_wrist‖`` (§4.2).

    Args:
        pos: ``(..., 21, 3) float64``.

    Returns:
        ``(...) float64`` in the units of ``pos``.
    """
    p = check_shape(pos, "... 21 3", "pos")
    out: FloatArray = np.linalg.norm(p[..., MIDDLE1, :] - p[..., WRIST, :], axis=-1)
    return out


def _asm_buffer(global_rot: ArrayLike, pos: ArrayLike, M: ArrayLike) -> FloatArray:
    """The ASM computed straight into one ``(..., 1740)`` buffer in the §5.1 layout (see :func:`asm`)."""
    g = check_shape(global_rot, "... 21 3 3", "global_rot")
    p = check_shape(pos, "... 21 3", "pos")
    m = check_shape(M, "... 20 3 3", "M")
    try:
        batch = np.broadcast_shapes(g.shape[:-3], p.shape[:-2], m.shape[:-3])
    except ValueError as exc:
        raise ShapeError("global_rot/pos/M", "broadcastable leading dims", g.shape) from exc
    p = p - p[..., WRIST : WRIST + 1, :]  # wrist-relative: no cancellation under large translations
    sigma = np.linalg.norm(p[..., MIDDLE1, :], axis=-1)  # (...)
    if np.any(sigma < TOL.normalize_eps):
        raise DegenerateHandError("hand size σ = ‖p_Middle1 − p_wrist‖ is zero")
    p = p / sigma[..., None, None]  # (..., 21, 3) in units of σ
    frames = np.broadcast_to(g[..., 1:, :, :] @ m, (*batch, 20, 3, 3))  # F_k, columns t, b, s
    p = np.broadcast_to(p, (*batch, 21, 3))
    pk = p[..., 1:, :]  # (..., 20, 3)
    # Affine form: [x, 1] @ [[F_k], [−p_kᵀ F_k]] = (x − p_k)ᵀ F_k = (F_kᵀ (x − p_k))ᵀ, one matmul per block.
    aff = np.concatenate([frames, -(pk[..., :, None, :] @ frames)], axis=-2)  # (..., 20, 4, 3)
    ones = np.ones((*batch, 29, 1), dtype=np.float64)
    pts = np.concatenate([np.concatenate([pk, _ANCHOR_MAP @ p], axis=-2), ones], axis=-1)  # (..., 29, 4)
    flat = np.zeros((*batch, ASM_CHANNELS), dtype=np.float64)
    d_f, d_p = _views(flat)
    np.matmul(pts[..., None, :20, :], aff, out=d_f)  # (..., 20, 20, 3)
    np.matmul(pts[..., None, 20:, :], aff, out=d_p)  # (..., 20, 9, 3)
    d_f[..., _DIAG, _DIAG, :] = 0.0  # exactly: p_k − p_k = 0
    return flat


def _views(flat: FloatArray) -> tuple[FloatArray, FloatArray]:
    lead = flat.shape[:-1]
    return flat[..., :DF_CHANNELS].reshape((*lead, 20, 20, 3)), flat[..., DF_CHANNELS:].reshape(
        (*lead, 20, 9, 3)
    )


def asm(global_rot: ArrayLike, pos: ArrayLike, M: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The ASM (§4.2) of posed hands.

    Args:
        global_rot: ``(..., 21, 3, 3) float64`` global joint rotations (FK, §3).
        pos: ``(..., 21, 3) float64`` joint positions (rig units; any origin, any global rotation).
        M: ``(20, 3, 3)`` or ``(..., 20, 3, 3) float64`` rest TBS frames (§2.6), broadcast.

    Returns:
        ``(D_F (..., 20, 20, 3), D_P (..., 20, 9, 3))`` float64, in units of σ (dimensionless), components
        (twist, bend, splay) of frame k; ``D_F[..., k, k, :]`` is exactly 0. Both are views of one
        :func:`asm_features` buffer (not C-contiguous when there are leading dims).

    Raises:
        ShapeError: inconsistent shapes.
        DegenerateHandError: σ = 0 in some frame.
    """
    return _views(_asm_buffer(global_rot, pos, M))


def asm_features(global_rot: ArrayLike, pos: ArrayLike, M: ArrayLike) -> FloatArray:
    """The ASM (§4.2) directly in the network's flat layout (§5.1), without the copy of :func:`asm_flat`.

    Args:
        global_rot: ``(..., 21, 3, 3) float64`` global joint rotations (FK, §3).
        pos: ``(..., 21, 3) float64`` joint positions.
        M: ``(20, 3, 3)`` or ``(..., 20, 3, 3) float64``.

    Returns:
        ``(..., 1740) float64`` equal to ``asm_flat(*asm(global_rot, pos, M))``.
    """
    return _asm_buffer(global_rot, pos, M)


def hand_features(local_rot: ArrayLike, model: HandModel) -> tuple[FloatArray, FloatArray]:
    """FK (§3) of hand-local rotations on ``model`` and their flat ASM (§4.2 in the §5.1 layout), frame by
    frame in the compiled kernel (:mod:`service.geometry.native`): the values of ``model.fk`` and
    :func:`asm_features` (to ≈ 1e-15, tested), without numpy's per-call overhead (≈ 3.5 × faster at 30 and
    at 300 frames; CHANGELOG.md).

    Args:
        local_rot: ``(..., 21, 3, 3) float64`` hand-local rotations.
        model: the hand.

    Returns:
        ``(pos (..., 21, 3) float64`` positions in rig units, ``flat (..., 1740) float64)``.

    Raises:
        ShapeError: ``local_rot`` is not ``(..., 21, 3, 3)``.
        DegenerateHandError: σ = 0 in some frame.
    """
    L = check_shape(local_rot, "... 21 3 3", "local_rot")
    lead = L.shape[:-3]
    pos, flat, status = native.hand_features(L.reshape(-1, 21, 3, 3), model.rest_offsets, model.M)
    if status:
        raise DegenerateHandError("hand size σ = ‖p_Middle1 − p_wrist‖ is zero")
    return pos.reshape((*lead, 21, 3)), flat.reshape((*lead, ASM_CHANNELS))


def asm_from_local(local_rot: ArrayLike, model: HandModel) -> tuple[FloatArray, FloatArray]:
    """FK (§3) of hand-local rotations on ``model`` then :func:`asm`.

    Args:
        local_rot: ``(..., 21, 3, 3) float64`` hand-local rotations (wrist identity, §0.2).
        model: the hand.

    Returns:
        ``(D_F (..., 20, 20, 3), D_P (..., 20, 9, 3))`` float64.
    """
    g, p = model.fk(local_rot)
    return asm(g, p, model.M)


def asm_flat(D_F: ArrayLike, D_P: ArrayLike) -> FloatArray:
    """Flatten the ASM into the network's 1740 channels (§5.1).

    Channel ``(k·20 + m)·3 + c`` for ``D_F`` and ``1200 + (k·9 + n)·3 + c`` for ``D_P``.

    Args:
        D_F: ``(..., 20, 20, 3) float64``.
        D_P: ``(..., 20, 9, 3) float64``.

    Returns:
        ``(..., 1740) float64`` (transpose to ``(B, 1740, T)`` for the network).
    """
    df = check_shape(D_F, "... 20 20 3", "D_F")
    dp = check_shape(D_P, "... 20 9 3", "D_P")
    if df.shape[:-3] != dp.shape[:-3]:
        raise ShapeError("D_P", f"{' '.join(map(str, df.shape[:-3]))} 20 9 3", dp.shape)
    return np.concatenate(
        [df.reshape((*df.shape[:-3], DF_CHANNELS)), dp.reshape((*dp.shape[:-3], DP_CHANNELS))], axis=-1
    )


def asm_unflat(flat: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`asm_flat`: ``(..., 1740)`` → ``(D_F (..., 20, 20, 3), D_P (..., 20, 9, 3))``."""
    x = check_shape(flat, f"... {ASM_CHANNELS}", "flat")
    lead = x.shape[:-1]
    return (
        x[..., :DF_CHANNELS].reshape((*lead, 20, 20, 3)).copy(),
        x[..., DF_CHANNELS:].reshape((*lead, 20, 9, 3)).copy(),
    )


def semantic_weights(D_F: ArrayLike, lambda_unweighted: float = LAMBDA_UNWEIGHTED) -> FloatArray:
    """Distance weights of the finger term (§4.3): ``w_{k,m} = softmin_m(‖D^F_{k,m}‖) + 0.05``.

    Computed from the *source* ASM; the self-term m = k (distance 0) stays in the softmin denominator.

    Args:
        D_F: ``(..., 20, 20, 3) float64`` σ-normalised finger ASM.
        lambda_unweighted: the additive constant (``lambda_rf_unweighted``, 0.05 in the code).

    Returns:
        ``(..., 20, 20) float64``; each row sums to ``1 + 20·lambda_unweighted``.
    """
    df = check_shape(D_F, "... 20 20 3", "D_F")
    d = np.linalg.norm(df, axis=-1)  # (..., 20, 20)
    z = -(d - np.min(d, axis=-1, keepdims=True))
    e = np.exp(z)
    out: FloatArray = e / np.sum(e, axis=-1, keepdims=True) + lambda_unweighted
    return out
