"""Scores of a hand pair where either hand lacks fingers (docs/geometry.md, "Hands with fewer fingers").

A missing finger's stand-in (:mod:`service.rigs.partial`) is at rest on a source and never written on a
target, so comparing it says nothing: the scores count the fingers both hands have. S_finger and S_palm are
the §7.1 means over the present fingers' joints (their relations to each other, and to all 9 palm anchors:
an anchor on a stand-in's knuckle is a fixed point of the palm); the skin contacts leave out every pair that
involves a missing finger.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from service.geometry.conventions import TOL
from service.geometry.hand import FINGERS
from service.geometry.skin_contact import SKIN_PAIRS

Array = NDArray[np.float64]
_PALM_START = 1200  # the D^P channels of the flat ASM (§5.1): 1200 + (k·9 + n)·3 + c


def present_joints(absent: Sequence[int]) -> NDArray[np.bool_]:
    """``(20,)`` which ASM joints k = h − 1 belong to fingers not in ``absent`` (hand order)."""
    keep = np.ones(20, dtype=bool)
    for f in absent:
        keep[4 * f : 4 * f + 4] = False
    return keep


def palm_cosine_sum(a: Array, b: Array, keep: NDArray[np.bool_]) -> float:
    """The cosines of the D^P vectors of the ``keep`` joints of two flat ASMs ``(T, 1740)``, summed over the
    frames and the 9 anchors (the formula of :func:`service.geometry.metrics.cosine_similarity`)."""
    x = a[:, _PALM_START:].reshape(len(a), 20, 9, 3)[:, keep]
    y = b[:, _PALM_START:].reshape(len(b), 20, 9, 3)[:, keep]
    eps = TOL.normalize_eps
    xn = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), eps)
    yn = y / np.maximum(np.linalg.norm(y, axis=-1, keepdims=True), eps)
    return float(np.sum(xn * yn))


def _involves(label: str, fingers: set[str]) -> bool:
    words = label.replace(" phalanx", "").split("-")
    return any(w in fingers for w in words)


#: per finger, which of the 19 skin pairs (:data:`~service.geometry.skin_contact.SKIN_PAIRS`) involve it
SKIN_PAIRS_OF = {
    f: np.array([_involves(label, {FINGERS[f]}) for label in SKIN_PAIRS], dtype=bool) for f in range(5)
}


def without_absent(skin: Array, absent: Sequence[int]) -> Array:
    """Skin distances ``(T, 19)`` with every pair involving a finger of ``absent`` set to +inf (never in
    contact, so neither found nor missed)."""
    if not absent:
        return skin
    out = skin.copy()
    for f in absent:
        out[:, SKIN_PAIRS_OF[f]] = np.inf
    return out


__all__ = ["SKIN_PAIRS_OF", "palm_cosine_sum", "present_joints", "without_absent"]
