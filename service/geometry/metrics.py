"""Evaluation metrics (method-spec §7) and the anatomical Euler decomposition and limits (§6.3).

* :func:`s_finger` / :func:`s_palm` — mean cosine similarity of ASM vectors, unweighted (§7.1). The code
  counts the 20 zero diagonal entries of D^F as cosine 0 (ceiling 380/400 = 0.95); both that value and the
  off-diagonal mean are returned.
* :func:`mse_positions` — §7.2, mean over all 21 joints (wrist included) of the squared position error.
* :func:`tbs_euler` — Euler XYZ ``Q = Rx(twist) Ry(bend) Rz(splay)`` (§0.2, §6.3), correct asin clamp by
  default, ``compat_asin_bug=True`` reproduces the released clamp (bend saturates at 0.690 rad).
* :func:`limit_excess`, :func:`anatomical_loss`, :func:`limit_violations`, :func:`violation_rate` — the §6.3
  limits with anatomical per-joint bend maxima (:data:`ANATOMICAL_LIMITS`), configurable through
  :class:`AnatomicalLimits`, judged in whichever of the two Euler solutions lies nearer them
  (:func:`limit_angles`), so that a fist flexed past 90° reads as a flexion, not as a twist.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from service.geometry import native
from service.geometry.conventions import TOL, BoolArray, FloatArray, ShapeError, check_shape

__all__ = [
    "ANATOMICAL_LIMITS",
    "CODE_LIMITS",
    "COMPAT_ASIN_HIGH",
    "COMPAT_ASIN_LOW",
    "PLAUSIBLE_LIMITS",
    "AnatomicalLimits",
    "anatomical_loss",
    "clamp_to_limits",
    "cosine_similarity",
    "euler_to_tbs",
    "limit_angles",
    "limit_bounds",
    "limit_excess",
    "limit_violations",
    "mse_positions",
    "s_finger",
    "s_palm",
    "tbs_euler",
    "violation_rate",
]

COMPAT_ASIN_LOW = -np.pi / 2 + 1e-7
"""Lower bound of the released code's asin clamp (should have been −1 + ε), §6.3."""
COMPAT_ASIN_HIGH = 2 / np.pi - 1e-7
"""Upper bound of the released code's asin clamp (should have been 1 − ε): bend ≤ asin(0.6366) = 0.690 rad."""


def cosine_similarity(a: ArrayLike, b: ArrayLike, eps: float = TOL.normalize_eps) -> FloatArray:
    """Cosine of vectors along the last axis; a zero vector normalises to zero, so its cosine is 0 (§4.2).

    Args:
        a: ``(..., D) float64``.
        b: ``(..., D) float64``, broadcast against ``a``.
        eps: norm floor (1e-12, as the code's ``F.normalize``).

    Returns:
        ``(...) float64`` in [−1, 1].
    """
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    xn = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), eps)
    yn = y / np.maximum(np.linalg.norm(y, axis=-1, keepdims=True), eps)
    out: FloatArray = np.sum(xn * yn, axis=-1)
    return out


def s_finger(D_F_a: ArrayLike, D_F_b: ArrayLike) -> tuple[float, float]:
    """S_finger (§7.1): mean cosine over all frames and (k, m), unweighted.

    Args:
        D_F_a: ``(..., 20, 20, 3) float64`` source finger ASM.
        D_F_b: ``(..., 20, 20, 3) float64`` reconstructed target finger ASM (same shape).

    Returns:
        ``(code, offdiag)``: ``code`` counts the 20 zero diagonal entries as 0 (≤ 0.95, the paper's
        numbers); ``offdiag`` is the mean over the 380 entries with k ≠ m (``code × 400/380`` when the
        diagonals are zero).
    """
    a = check_shape(D_F_a, "... 20 20 3", "D_F_a")
    b = check_shape(D_F_b, "... 20 20 3", "D_F_b")
    if a.shape != b.shape:
        raise ShapeError("D_F_b", " ".join(map(str, a.shape)), b.shape)
    c = cosine_similarity(a, b)  # (..., 20, 20)
    off = ~np.eye(20, dtype=bool)
    return float(np.mean(c)), float(np.mean(c[..., off]))


def s_palm(D_P_a: ArrayLike, D_P_b: ArrayLike) -> float:
    """S_palm (§7.1): mean cosine over all frames and (k, n) of the palm ASM, unweighted.

    Args:
        D_P_a: ``(..., 20, 9, 3) float64`` source.
        D_P_b: ``(..., 20, 9, 3) float64`` target (same shape).

    Returns:
        the mean cosine, in [−1, 1].
    """
    a = check_shape(D_P_a, "... 20 9 3", "D_P_a")
    b = check_shape(D_P_b, "... 20 9 3", "D_P_b")
    if a.shape != b.shape:
        raise ShapeError("D_P_b", " ".join(map(str, a.shape)), b.shape)
    return float(np.mean(cosine_similarity(a, b)))


def mse_positions(pred: ArrayLike, gt: ArrayLike) -> float:
    """MSE on joint positions (§7.2): ``Σ ‖p̂_h − p_h‖² / (N·T·21)``.

    Args:
        pred: ``(..., 21, 3) float64`` predicted positions, rig units (unnormalised).
        gt: ``(..., 21, 3) float64`` ground truth, same shape.

    Returns:
        mean squared distance per joint, in rig units².
    """
    p = check_shape(pred, "... 21 3", "pred")
    g = check_shape(gt, "... 21 3", "gt")
    if p.shape != g.shape:
        raise ShapeError("gt", " ".join(map(str, p.shape)), g.shape)
    return float(np.mean(np.sum((p - g) ** 2, axis=-1)))


def tbs_euler(Q: ArrayLike, compat_asin_bug: bool = False) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Euler XYZ decomposition ``Q = Rx(twist) · Ry(bend) · Rz(splay)`` (§0.2, §6.3).

    ``twist = atan2(−Q12, Q22)``, ``bend = asin(Q02)``, ``splay = atan2(−Q01, Q00)``.

    Args:
        Q: ``(..., 3, 3) float64`` TBS rotations.
        compat_asin_bug: clamp ``Q02`` to ``[−π/2 + 1e-7, 2/π − 1e-7]`` as the released code does (bend then
            saturates at 0.690 rad = 39.5°; a value below −1 gives NaN). Default: clamp to [−1, 1].

    Returns:
        ``(twist, bend, splay)``, each ``(...) float64`` radians.
    """
    q = check_shape(Q, "... 3 3", "Q")
    twist = np.arctan2(-q[..., 1, 2], q[..., 2, 2])
    splay = np.arctan2(-q[..., 0, 1], q[..., 0, 0])
    if compat_asin_bug:
        with np.errstate(invalid="ignore"):
            bend = np.arcsin(np.clip(q[..., 0, 2], COMPAT_ASIN_LOW, COMPAT_ASIN_HIGH))
    else:
        bend = np.arcsin(np.clip(q[..., 0, 2], -1.0, 1.0))
    return twist, bend, splay


@dataclass(frozen=True)
class AnatomicalLimits:
    """Allowed TBS Euler ranges per joint class, radians (§6.3; defaults = the code, §10.1 #8).

    Joint classes: MCP = j 0 of the long fingers (f 0..3), thumb CMC = j 0 of the thumb (f 4), distal =
    j 1, 2 of every finger (thumb MCP and IP included). Twist is allowed in ``[−twist_max, twist_max]`` for
    all 15 joints (the code penalises any twist: 0).

    Flexion: ``bend_max`` for every joint (the code: π/2), unless the long fingers' MCP, PIP or DIP have
    their own maximum (``mcp_bend_max``, ``pip_bend_max``, ``dip_bend_max``; ``None``: ``bend_max``). Real
    fingers flex past π/2 (§6.3: MCP about 90–100°, PIP 100–115°, DIP 80–90°), see :data:`ANATOMICAL_LIMITS`.

    The paper's eq. (5) is stricter: ``mcp_splay_max = π/18`` and every bend minimum 0.
    """

    twist_max: float = 0.0
    distal_splay_max: float = 0.0
    mcp_splay_max: float = np.pi / 6
    thumb_cmc_splay_max: float = np.pi / 3
    distal_bend_min: float = 0.0
    mcp_bend_min: float = -np.pi / 18
    thumb_cmc_bend_min: float = -np.pi / 3
    bend_max: float = np.pi / 2
    mcp_bend_max: float | None = None
    pip_bend_max: float | None = None
    dip_bend_max: float | None = None

    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """``(low, high)``, each ``(5, 3, 3) float64`` indexed (finger, joint, component twist/bend/splay)."""
        high = np.zeros((5, 3, 3))
        low = np.zeros((5, 3, 3))
        high[..., 0], low[..., 0] = self.twist_max, -self.twist_max
        high[..., 1] = self.bend_max
        for j, own in enumerate((self.mcp_bend_max, self.pip_bend_max, self.dip_bend_max)):
            if own is not None:
                high[:4, j, 1] = own
        low[:, 1:, 1] = self.distal_bend_min
        low[:4, 0, 1] = self.mcp_bend_min
        low[4, 0, 1] = self.thumb_cmc_bend_min
        high[:, 1:, 2], low[:, 1:, 2] = self.distal_splay_max, -self.distal_splay_max
        high[:4, 0, 2], low[:4, 0, 2] = self.mcp_splay_max, -self.mcp_splay_max
        high[4, 0, 2], low[4, 0, 2] = self.thumb_cmc_splay_max, -self.thumb_cmc_splay_max
        return low, high


CODE_LIMITS = AnatomicalLimits()
"""The limits of the released code (§6.3): every bend at most π/2."""

ANATOMICAL_LIMITS = AnatomicalLimits(
    mcp_bend_max=float(np.deg2rad(100.0)),
    pip_bend_max=float(np.deg2rad(115.0)),
    dip_bend_max=float(np.deg2rad(90.0)),
)
"""The code limits with the long fingers' flexion maxima from anatomy (§6.3: MCP 90–100°, PIP 100–115°, DIP
80–90°, the upper ends): what the violation metric and the anatomical loss use by default. The thumb keeps
π/2 (CMC, MCP and IP flex less than that)."""

PLAUSIBLE_LIMITS = AnatomicalLimits(
    twist_max=float(np.deg2rad(4.0)),
    distal_splay_max=float(np.deg2rad(2.0)),
    bend_max=float(np.pi / 2 - 1e-3),  # a hair short of the gimbal lock, where twist and splay are one angle
)
"""The code limits with the little twist and distal splay real fingers have: what :func:`clamp_to_limits`
enforces on the network's output by default (inside the 5° tolerance of :func:`limit_violations`)."""


def euler_to_tbs(twist: ArrayLike, bend: ArrayLike, splay: ArrayLike) -> FloatArray:
    """``Rx(twist) Ry(bend) Rz(splay)`` (§0.2, §6.3): the inverse of :func:`tbs_euler` for |bend| < π/2.

    Args:
        twist, bend, splay: ``(...)`` radians, broadcast together.

    Returns:
        ``(..., 3, 3) float64`` TBS rotations.
    """
    tw, bd, sp = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (twist, bend, splay)))
    out: FloatArray = native.euler_to_tbs(np.stack([tw, bd, sp], axis=-1).reshape(-1, 3))
    return out.reshape(*tw.shape, 3, 3)


def limit_angles(Q: ArrayLike, limits: AnatomicalLimits = PLAUSIBLE_LIMITS) -> FloatArray:
    """TBS Euler angles (§6.3) of each joint, in whichever of the two Euler solutions lies nearer ``limits``.

    A flexion beyond 90° (a tight fist) comes out of :func:`tbs_euler` as bend < 90° with twist and splay
    near ±π; the same rotation is also (twist ∓ π, ±π − bend, splay ∓ π). Judged against the limits (and
    clamped, by :func:`clamp_to_limits`) in its plain form, a fist would become a twisted, splayed finger.

    Args:
        Q: ``(..., 5, 3, 3, 3) float64`` TBS rotations (finger, joint j = 0..2).
        limits: the ranges that choose the solution.

    Returns:
        ``(..., 5, 3, 3) float64`` radians (twist, bend, splay); ``euler_to_tbs`` of them gives ``Q`` back.
    """
    q = check_shape(Q, "... 5 3 3 3", "Q")
    low, high = limits.bounds()  # (5, 3, 3) each, last axis twist/bend/splay
    out: FloatArray = native.limit_angles(q.reshape(-1, 3, 3), low.reshape(15, 3), high.reshape(15, 3))
    return out.reshape(*q.shape[:-2], 3)


def limit_bounds(
    limits: AnatomicalLimits = PLAUSIBLE_LIMITS,
    allow: ArrayLike | None = None,
    *,
    allow_angles: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray]:
    """The allowed TBS Euler ranges, widened where ``allow`` (the source's own pose) lies outside them.

    Args:
        limits: the anatomical ranges.
        allow: optional ``(..., 5, 3, 3, 3) float64`` TBS rotations whose angles are allowed too (per frame
            and joint): a retargeted joint may go as far as the source joint went, never further.
        allow_angles: instead of ``allow``, its :func:`limit_angles` ``(..., 5, 3, 3)`` (radians), for a
            caller that has them already.

    Returns:
        ``(low, high)``: ``(5, 3, 3)``, or ``(..., 5, 3, 3)`` with ``allow``, radians (twist, bend, splay).
    """
    low, high = limits.bounds()
    if allow_angles is not None:
        a = np.asarray(allow_angles, dtype=np.float64)
    elif allow is not None:
        a = limit_angles(allow, limits)
    else:
        return low, high
    return np.minimum(low, a), np.maximum(high, a)


def clamp_to_limits(
    Q: ArrayLike, limits: AnatomicalLimits = PLAUSIBLE_LIMITS, allow: ArrayLike | None = None
) -> FloatArray:
    """Clamp each joint's TBS Euler angles (§6.3) into ``limits`` and recompose: a decode-side guarantee of
    anatomically plausible output (poses inside the limits are returned unchanged).

    Args:
        Q: ``(..., 5, 3, 3, 3) float64`` TBS rotations (finger, joint j = 0..2).
        limits: the allowed ranges (default :data:`PLAUSIBLE_LIMITS`).
        allow: optional source TBS rotations, broadcast against ``Q``: where the source itself leaves the
            limits, the result may follow it that far (:func:`limit_bounds`), so a retarget never has more
            violations than the pose it copies.

    Returns:
        ``(..., 5, 3, 3, 3) float64``.
    """
    low, high = limit_bounds(limits, allow)
    ang = np.clip(limit_angles(Q, limits), low, high)
    return euler_to_tbs(ang[..., 0], ang[..., 1], ang[..., 2])


def limit_excess(
    Q: ArrayLike, limits: AnatomicalLimits = ANATOMICAL_LIMITS, compat_asin_bug: bool = False
) -> FloatArray:
    """How far each TBS Euler angle lies outside its allowed range (§6.3).

    The angles are :func:`limit_angles` (of the two Euler solutions, the one nearer ``limits``): a 100°
    flexion is a 100° bend, not an 80° bend with twist and splay near ±π.

    Args:
        Q: ``(..., 5, 3, 3, 3) float64`` TBS rotations (finger, joint j = 0..2).
        limits: the allowed ranges.
        compat_asin_bug: the released code's decomposition instead (:func:`tbs_euler` with its clamp, plain
            solution only).

    Returns:
        ``(..., 5, 3, 3) float64`` radians ≥ 0, last axis (twist, bend, splay); 0 inside the range.
    """
    q = check_shape(Q, "... 5 3 3 3", "Q")
    if compat_asin_bug:
        ang = np.stack(tbs_euler(q, compat_asin_bug), axis=-1)  # (..., 5, 3, 3)
    else:
        ang = limit_angles(q, limits)
    low, high = limits.bounds()
    out: FloatArray = np.maximum(ang - high, 0.0) + np.maximum(low - ang, 0.0)
    return out


def anatomical_loss(
    Q: ArrayLike, limits: AnatomicalLimits = ANATOMICAL_LIMITS, compat_asin_bug: bool = False
) -> float:
    """L_ana (§6.3): squared excess summed over fingers, joints and terms, then averaged over leading dims.

    Args:
        Q: ``(..., 5, 3, 3, 3) float64``.
        limits: allowed ranges (:data:`ANATOMICAL_LIMITS`; :data:`CODE_LIMITS` for the code's π/2 cap).
        compat_asin_bug: see :func:`limit_excess`.

    Returns:
        the loss (radians²).
    """
    e = limit_excess(Q, limits, compat_asin_bug)
    return float(np.mean(np.sum(e**2, axis=(-3, -2, -1))))


def limit_violations(
    Q: ArrayLike,
    limits: AnatomicalLimits = ANATOMICAL_LIMITS,
    tolerance: float = float(np.deg2rad(5.0)),
    compat_asin_bug: bool = False,
) -> BoolArray:
    """Which joints leave their allowed ranges by more than ``tolerance`` (§6.3), judged in the Euler
    solution nearer the limits (:func:`limit_excess`): a fist is a flexion.

    Args:
        Q: ``(..., 5, 3, 3, 3) float64``.
        limits: allowed ranges (default :data:`ANATOMICAL_LIMITS`: twist and distal splay allowed only at 0,
            hence the tolerance; flexion up to the per-joint maxima).
        tolerance: radians of excess ignored (default 5°).
        compat_asin_bug: see :func:`limit_excess`.

    Returns:
        ``(..., 5, 3) bool``: any of twist, bend, splay exceeds its range by more than ``tolerance``.
    """
    out: BoolArray = np.any(limit_excess(Q, limits, compat_asin_bug) > tolerance, axis=-1)
    return out


def violation_rate(
    Q: ArrayLike,
    limits: AnatomicalLimits = ANATOMICAL_LIMITS,
    tolerance: float = float(np.deg2rad(5.0)),
    compat_asin_bug: bool = False,
) -> float:
    """Fraction of (frame, joint) pairs over the 15 rotated joints flagged by :func:`limit_violations`."""
    return float(np.mean(limit_violations(Q, limits, tolerance, compat_asin_bug)))
