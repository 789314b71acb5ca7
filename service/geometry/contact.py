"""Contact measures (reported beside the paper's metrics; not in method-spec, which has no contact term).

Distances are measured between skeleton points (joint centres on the bone axes), in units of the hand size
``σ = ‖p_Middle1 − p_wrist‖`` of the same frame (§4.2), so they compare across rigs of any scale:

* fingertip ↔ fingertip (the 10 unordered pairs of the 5 tips);
* fingertip ↔ phalanx segment of *another* finger (point–segment distance; 5 tips × 12 segments);
* fingertip ↔ palm anchor (§4.1; 5 tips × 9 anchors).

That is :data:`N_CONTACT_PAIRS` = 115 pairs, labelled by :data:`CONTACT_PAIRS`. A pair is *in contact* when
its distance is below ``threshold`` (default :data:`CONTACT_THRESHOLD` = 0.05 σ, about 5 mm on an adult hand
whose σ is about 9–10 cm). Because the points are bone-axis points, not skin, 0.05 σ detects only near
coincidence of the joint points (pinches and touches that the rig's own animation places exactly); raise it
(e.g. 0.15–0.2 σ, a finger's thickness) to count skin contact on realistic meshes.

:func:`contact_scores` compares the contact set of a retargeted motion with the source's.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from service.geometry import native
from service.geometry.asm import hand_size, palm_anchors
from service.geometry.conventions import TOL, BoolArray, FloatArray, IntArray, ShapeError, check_shape
from service.geometry.hand import FINGER_JOINTS, FINGERS, TIPS, WRIST, HandModel

__all__ = [
    "CONTACT_PAIRS",
    "CONTACT_THRESHOLD",
    "N_CONTACT_PAIRS",
    "ContactDistances",
    "contact_distances",
    "contact_scores",
    "contact_scores_of",
    "contact_set",
    "pair_distances",
    "pair_gradients",
    "point_segment_distance",
    "posed_pair_distances",
]

CONTACT_THRESHOLD = 0.05
"""Default contact threshold, in units of σ (see the module docstring)."""

_SEG_A = FINGER_JOINTS[:, :3].reshape(-1)  # (15,) segment starts, (f, j) row-major
_SEG_B = FINGER_JOINTS[:, 1:].reshape(-1)  # (15,) segment ends
_SEG_FINGER = np.repeat(np.arange(5), 3)
_TT_I, _TT_J = np.triu_indices(5, k=1)  # 10 tip pairs
_OTHER = _SEG_FINGER[None, :] != np.arange(5)[:, None]  # (5, 15) segment belongs to another finger
_TP_F, _TP_S = np.nonzero(_OTHER)  # 60 (tip finger, segment)

CONTACT_PAIRS: tuple[str, ...] = (
    *(f"tip:{FINGERS[i]}-tip:{FINGERS[j]}" for i, j in zip(_TT_I, _TT_J, strict=True)),
    *(
        f"tip:{FINGERS[f]}-phalanx:{FINGERS[_SEG_FINGER[s]]}{s % 3 + 1}"
        for f, s in zip(_TP_F, _TP_S, strict=True)
    ),
    *(f"tip:{FINGERS[f]}-anchor:{n}" for f in range(5) for n in range(9)),
)
"""Labels of the flat contact vector, in order: 10 tip–tip, 60 tip–phalanx, 45 tip–palm-anchor pairs."""
N_CONTACT_PAIRS = len(CONTACT_PAIRS)

# every pair as "tip to segment [a, b]" over the 21 joints and the 9 anchors (index 21 + n): a tip–tip or
# tip–anchor pair is a segment of length 0
_PAIR_TIP = np.concatenate([TIPS[_TT_I], TIPS[_TP_F], np.repeat(TIPS, 9)])
_PAIR_A = np.concatenate([TIPS[_TT_J], _SEG_A[_TP_S], np.tile(21 + np.arange(9), 5)])
_PAIR_B = np.concatenate([TIPS[_TT_J], _SEG_B[_TP_S], np.tile(21 + np.arange(9), 5)])
_PAIR_JOINTS = np.stack([_PAIR_TIP, _PAIR_A, _PAIR_B], axis=1)
_PAIR_JOINTS[_PAIR_JOINTS >= 21] = WRIST  # the anchors do not move with the fingers (zero gradient)


class ContactDistances(NamedTuple):
    """Contact distances of posed hands, in units of σ.

    Attributes:
        tip_tip: ``(..., 5, 5) float64`` between fingertips (hand order); the diagonal is ``inf``.
        tip_phalanx: ``(..., 5, 15) float64`` fingertip f to the 15 phalanx segments (f', j) → (f', j+1)
            (row-major in (f', j)); a finger's own segments are ``inf``.
        tip_palm: ``(..., 5, 9) float64`` fingertip to the 9 palm anchors (§4.1).
    """

    tip_tip: FloatArray
    tip_phalanx: FloatArray
    tip_palm: FloatArray


def point_segment_distance(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Euclidean distance from points to segments ``[a, b]`` (broadcast).

    Args:
        p: ``(..., 3) float64`` points.
        a: ``(..., 3) float64`` segment starts.
        b: ``(..., 3) float64`` segment ends (a zero-length segment is a point).

    Returns:
        ``(...) float64`` in the units of the inputs.
    """
    pp = np.asarray(p, dtype=np.float64)
    aa = np.asarray(a, dtype=np.float64)
    ab = np.asarray(b, dtype=np.float64) - aa
    t = np.sum((pp - aa) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), TOL.normalize_eps**2)
    t = np.clip(t, 0.0, 1.0)
    out: FloatArray = np.linalg.norm(pp - (aa + t[..., None] * ab), axis=-1)
    return out


def contact_distances(pos: ArrayLike, sigma: ArrayLike | None = None) -> ContactDistances:
    """Fingertip contact distances of posed hands, ÷ σ.

    Args:
        pos: ``(..., 21, 3) float64`` joint positions in hand order (rig units).
        sigma: hand size in rig units, ``(...)`` or scalar; default the per-frame ``‖p_Middle1 − p_wrist‖``.

    Returns:
        :class:`ContactDistances` (dimensionless).
    """
    p = check_shape(pos, "... 21 3", "pos")
    s = hand_size(p) if sigma is None else np.broadcast_to(np.asarray(sigma, dtype=np.float64), p.shape[:-2])
    s = np.maximum(s, TOL.normalize_eps)[..., None, None]
    tips = p[..., TIPS, :]  # (..., 5, 3)
    tt = np.linalg.norm(tips[..., :, None, :] - tips[..., None, :, :], axis=-1) / s  # (..., 5, 5)
    tt = np.where(np.eye(5, dtype=bool), np.inf, tt)
    seg = point_segment_distance(
        tips[..., :, None, :], p[..., None, _SEG_A, :], p[..., None, _SEG_B, :]
    )  # (..., 5, 15)
    tph = np.where(_OTHER, seg / s, np.inf)
    anchors = palm_anchors(p)  # (..., 9, 3)
    tpa = np.linalg.norm(tips[..., :, None, :] - anchors[..., None, :, :], axis=-1) / s  # (..., 5, 9)
    return ContactDistances(tt, tph, tpa)


def pair_distances(pos: ArrayLike, sigma: ArrayLike | None = None) -> FloatArray:
    """The 115 contact distances of :data:`CONTACT_PAIRS`, flat: ``(..., 21, 3)`` → ``(..., 115)``, ÷ σ: the
    values of :func:`contact_distances`, computed pair by pair in the compiled kernel
    (:mod:`service.geometry.native`; ≈ 10 × numpy's broadcast over all pairs)."""
    p = check_shape(pos, "... 21 3", "pos")
    lead = p.shape[:-2]
    s = hand_size(p) if sigma is None else np.broadcast_to(np.asarray(sigma, dtype=np.float64), lead)
    n = int(np.prod(lead, dtype=np.int64))
    out = native.pair_distances(p.reshape(n, 21, 3), s.reshape(n), _PAIR_TIP, _PAIR_A, _PAIR_B)
    return out.reshape((*lead, N_CONTACT_PAIRS))


def posed_pair_distances(model: HandModel, angles: ArrayLike) -> FloatArray:
    """:func:`pair_distances` (÷ the rest σ of ``model``) of ``model`` posed with TBS Euler angles
    ``(N, 5, 3, 3)`` (:func:`~service.geometry.kinematics.pose_from_angles`), in the compiled kernel:
    ``(N, 115) float64``."""
    ang = check_shape(angles, "N 5 3 3", "angles")
    return native.posed_distances(
        model.R, model.M, model.rest_offsets, model.sigma, ang.reshape(-1, 45), _PAIR_TIP, _PAIR_A, _PAIR_B
    )


def _pair_vectors(p: FloatArray, sel: IntArray) -> tuple[FloatArray, FloatArray]:
    """Each selected pair's tip minus its closest point on the pair's segment: ``v (..., P, 3)`` (rig units)
    and the closest point's parameter ``t (..., P)`` in [0, 1] (a tip–tip or tip–anchor pair is a segment of
    length 0; ``t = 0``). The same distances as :func:`contact_distances`, by gathering the selected pairs
    (that one broadcasts over all of them: faster for all 115 on long clips); for the gradients."""
    points = np.concatenate([p, palm_anchors(p)], axis=-2)  # (..., 30, 3)
    tip, a, b = points[..., _PAIR_TIP[sel], :], points[..., _PAIR_A[sel], :], points[..., _PAIR_B[sel], :]
    ab = b - a
    t = np.sum((tip - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), TOL.normalize_eps**2)
    t = np.clip(t, 0.0, 1.0)
    return tip - (a + t[..., None] * ab), t


def pair_gradients(
    pos: ArrayLike, sigma: ArrayLike, pairs: IntArray | None = None
) -> tuple[FloatArray, IntArray, FloatArray]:
    """Contact distances and their gradients with respect to the joints that move them.

    Each distance depends on at most three joints: a tip and a segment's two ends (the closest point held
    fixed, which gives the exact gradient), the other tip twice for a tip–tip pair, or the tip alone (the
    palm anchors lie on the wrist-to-root segments, which finger rotations do not move).

    Args:
        pos: ``(..., 21, 3) float64`` joint positions (hand order, wrist-relative, rig units).
        sigma: the hand size in rig units: one, or one per frame of ``pos``'s leading dims.
        pairs: ``(P,)`` indices into :data:`CONTACT_PAIRS` (default all 115).

    Returns:
        ``(d, joints, grad)``: ``d (..., P)`` as :func:`pair_distances` (÷ σ); ``joints (P, 3) int64`` hand
        indices; ``grad (..., P, 3, 3)``: ∂d/∂p of each of those joints (a fixed anchor's slot is 0 and
        names the wrist), in 1/rig units.
    """
    p = check_shape(pos, "... 21 3", "pos")
    sel = np.arange(N_CONTACT_PAIRS) if pairs is None else np.asarray(pairs)
    v, t = _pair_vectors(p, sel)
    norm = np.linalg.norm(v, axis=-1)
    s = np.asarray(sigma, dtype=np.float64)[..., None]  # (..., 1)
    u = v / np.maximum(norm, TOL.normalize_eps)[..., None] / s[..., None]
    weights = np.stack([np.ones_like(t), t - 1.0, -t], axis=-1)  # ∂v/∂(tip, a, b)
    weights[..., _PAIR_A[sel] >= 21, 1:] = 0.0  # anchors are fixed
    grad: FloatArray = weights[..., None] * u[..., None, :]
    return norm / s, _PAIR_JOINTS[sel], grad


def contact_set(
    pos: ArrayLike, threshold: float = CONTACT_THRESHOLD, sigma: ArrayLike | None = None
) -> BoolArray:
    """Which of the 115 :data:`CONTACT_PAIRS` are in contact.

    Args:
        pos: ``(..., 21, 3) float64`` joint positions.
        threshold: contact distance in units of σ (default 0.05, module docstring).
        sigma: optional hand size (see :func:`contact_distances`).

    Returns:
        ``(..., 115) bool``.
    """
    out: BoolArray = pair_distances(pos, sigma) < threshold
    return out


def contact_scores(
    src_pos: ArrayLike, dst_pos: ArrayLike, threshold: float = CONTACT_THRESHOLD
) -> tuple[float, float]:
    """Precision and recall of the target's contact set against the source's, over all frames and pairs.

    ``precision = |S ∩ D| / |D|`` (target contacts that the source has), ``recall = |S ∩ D| / |S|`` (source
    contacts that the target keeps), with S the source and D the target contact sets, each pair judged in
    its own hand's σ. Edge cases: no target contacts → precision 1.0; no source contacts → recall 1.0 (so
    two contact-free motions score (1.0, 1.0), and a target that invents contacts the source never had
    scores precision 0.0, recall 1.0).

    Args:
        src_pos: ``(..., 21, 3) float64`` source positions (source rig units).
        dst_pos: ``(..., 21, 3) float64`` target positions, same leading shape (target rig units).
        threshold: contact distance in units of σ.

    Returns:
        ``(precision, recall)`` in [0, 1].
    """
    if np.shape(src_pos) != np.shape(dst_pos):
        raise ShapeError("dst_pos", "the same leading shape as src_pos", np.shape(dst_pos))
    return contact_scores_of(pair_distances(src_pos), pair_distances(dst_pos), threshold)


def contact_scores_of(
    src_distances: ArrayLike, dst_distances: ArrayLike, threshold: float = CONTACT_THRESHOLD
) -> tuple[float, float]:
    """:func:`contact_scores` from the two motions' :func:`pair_distances` (``(..., 115)`` each, σ units), for
    callers that have them already."""
    s = np.asarray(src_distances) < threshold
    d = np.asarray(dst_distances) < threshold
    tp = int(np.count_nonzero(s & d))
    n_s, n_d = int(np.count_nonzero(s)), int(np.count_nonzero(d))
    precision = tp / n_d if n_d else 1.0
    recall = tp / n_s if n_s else 1.0
    return precision, recall
