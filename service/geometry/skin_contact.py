"""Skin contacts: the contacts a person sees on a hand, and whether a retarget kept them.

The contact measures of :mod:`service.geometry.contact` are 115 point-to-segment distances between bone-axis
points. A person judges fewer and coarser things: do two fingertips touch, does the thumb touch a finger,
does a fingertip touch the palm. So the 115 are reduced to :data:`N_SKIN_PAIRS` = 19 skin pairs per hand:

* the 10 fingertip pairs;
* the thumb tip against each other finger, at its nearest phalanx segment (4);
* each fingertip against the palm, at its nearest palm anchor (§4.1; 5).

Distances are between joint centres, in units of the hand size σ (§4.2). Skin touches skin when the joint
centres are about a finger's thickness apart: 0.13–0.19 σ in the hand-authored pinch and OK poses of the
godot-xr-hand fixture. A pair is in contact below :data:`SKIN_CONTACT_THRESHOLD` = 0.25 σ, which counts
those poses' pinches and no pair of a relaxed open hand.

:func:`skin_contact_report` compares a result with its source: precision, recall and F1 pooled over frames
and pairs, and each source contact with its distances before and after, so that a pinch that opens shows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.contact import N_CONTACT_PAIRS
from service.geometry.conventions import FloatArray, check_shape
from service.geometry.hand import FINGERS

__all__ = [
    "N_SKIN_PAIRS",
    "SKIN_CONTACT_THRESHOLD",
    "SKIN_PAIRS",
    "SkinContact",
    "SkinContactReport",
    "skin_contact_report",
    "skin_distances",
]

SKIN_CONTACT_THRESHOLD = 0.25
"""σ units: a skin pair nearer than this is in contact (module docstring)."""

_THUMB = FINGERS.index("thumb")
_TT_I, _TT_J = np.triu_indices(5, k=1)
# the 115 flat pairs (service.geometry.contact): 10 tip–tip, 60 tip–phalanx (tip f, each other finger's 3
# segments, in finger order), 45 tip–anchor (tip f, 9 anchors)
_THUMB_PHALANX = 10 + 12 * _THUMB + np.arange(12).reshape(4, 3)  # (4 other fingers, 3 segments)
_TIP_PALM = 70 + np.arange(45).reshape(5, 9)
_OTHER_FINGERS = [f for f in range(5) if f != _THUMB]

SKIN_PAIRS: tuple[str, ...] = (
    *(f"{FINGERS[i]}-{FINGERS[j]}" for i, j in zip(_TT_I, _TT_J, strict=True)),
    *(f"thumb-{FINGERS[f]} phalanx" for f in _OTHER_FINGERS),
    *(f"{finger}-palm" for finger in FINGERS),
)
"""Labels of the 19 skin pairs: ``"<finger>-<finger>"`` (tips), ``"thumb-<finger> phalanx"``,
``"<finger>-palm"``."""
N_SKIN_PAIRS = len(SKIN_PAIRS)


def skin_distances(pair_distances: ArrayLike) -> FloatArray:
    """The 19 skin-pair distances from the 115 contact distances.

    Args:
        pair_distances: ``(..., 115) float64`` σ units (:func:`service.geometry.contact.pair_distances`).

    Returns:
        ``(..., 19) float64`` σ units, in :data:`SKIN_PAIRS` order.
    """
    d = check_shape(pair_distances, f"... {N_CONTACT_PAIRS}", "pair_distances")
    return np.concatenate(
        [d[..., :10], d[..., _THUMB_PHALANX].min(axis=-1), d[..., _TIP_PALM].min(axis=-1)], axis=-1
    )


@dataclass(frozen=True)
class SkinContact:
    """One skin pair in contact somewhere in the source.

    Attributes:
        pair: its :data:`SKIN_PAIRS` label.
        frames: the frames where the source has it.
        source: mean distance over those frames on the source, σ units.
        result: mean distance over those frames on the result, σ units.
        kept: the fraction of those frames where the result has it too.
    """

    pair: str
    frames: int
    source: float
    result: float
    kept: float


@dataclass(frozen=True)
class SkinContactReport:
    """Precision, recall and F1 of the result's skin contacts against the source's (pooled over frames and
    pairs; 1.0 where there is nothing to find or to invent), and the source's contacts one by one."""

    threshold: float
    precision: float
    recall: float
    f1: float
    contacts: tuple[SkinContact, ...]


def skin_contact_report(
    source: ArrayLike, result: ArrayLike, threshold: float = SKIN_CONTACT_THRESHOLD
) -> SkinContactReport:
    """Compare skin contacts.

    Args:
        source, result: ``(T, 19) float64`` :func:`skin_distances` of the source and of the result, σ units
            (each of its own hand).
        threshold: σ units.

    Returns:
        :class:`SkinContactReport`.
    """
    a = check_shape(source, f"T {N_SKIN_PAIRS}", "source")
    b = check_shape(result, f"T {N_SKIN_PAIRS}", "result")
    in_a, in_b = a < threshold, b < threshold
    tp = int(np.count_nonzero(in_a & in_b))
    n_a, n_b = int(np.count_nonzero(in_a)), int(np.count_nonzero(in_b))
    precision = tp / n_b if n_b else 1.0
    recall = tp / n_a if n_a else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    contacts = []
    for k in np.flatnonzero(in_a.any(axis=0)):
        frames = in_a[:, k]
        contacts.append(
            SkinContact(
                pair=SKIN_PAIRS[k],
                frames=int(np.count_nonzero(frames)),
                source=float(np.mean(a[frames, k])),
                result=float(np.mean(b[frames, k])),
                kept=float(np.mean(in_b[frames, k])),
            )
        )
    return SkinContactReport(threshold, precision, recall, f1, tuple(contacts))
