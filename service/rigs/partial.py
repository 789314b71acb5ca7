"""Hands with fewer than five fingers: a rest chain stands in for each finger a hand lacks.

The method's hand has five fingers (§1.1: ``HandModel``, the 1740-channel ASM the network reads, the 243
static inputs). A four- or three-digit hand keeps that shape: each absent finger gets a *stand-in*, a rest
chain placed where the finger would be, so that σ, the palm anchors, the network's inputs and the solvers
are defined and run unchanged. The stand-in is never rotated on a target (no node carries it), is at rest on
a source, and the scores leave it out (docs/geometry.md, "Hands with fewer fingers").

Placement, in rest positions ``(21, 3)`` hand order (rows of NaN for the absent fingers on input):

* a long finger between two present ones (the middle of index and ring): their chains interpolated by its
  place across the palm (index 0, middle 1, ring 2, pinky 3);
* a long finger at an edge (a pinky, a ring and pinky): its nearest present neighbour's chain shifted across
  the palm by the spacing of the two nearest present knuckles per place;
* the thumb: a chain from 0.4 of the way to a knuckle extrapolated one place beyond the index, along that
  place's first bone, with that chain's bone lengths.

Bend axes are interpolated or copied the same way (the thumb takes the nearest long finger's).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

THUMB = 4
#: place across the palm of each long finger (hand order middle, ring, pinky, index)
PLACE = {3: 0, 0: 1, 1: 2, 2: 3}
_BY_PLACE = {v: k for k, v in PLACE.items()}


def _chain(pos: F64, f: int) -> F64:
    return pos[1 + 4 * f : 5 + 4 * f]


def _long_at(values: dict[int, F64], place: float) -> F64:
    """A long finger's values (``(k, 3)``) at ``place`` from the present ones (``{place: values}``)."""
    places = sorted(values)
    lo = [p for p in places if p < place]
    hi = [p for p in places if p > place]
    if lo and hi:
        a, b = lo[-1], hi[0]
        w = (place - a) / (b - a)
        out: F64 = (1.0 - w) * values[a] + w * values[b]
        return out
    side = lo if lo else hi
    if len(side) < 2:
        raise ValueError("a stand-in finger needs two present long fingers on one side")
    near, far = (side[-1], side[-2]) if lo else (side[0], side[1])
    step = (values[near][0] - values[far][0]) / (near - far)
    shifted: F64 = values[near] + step * (place - near)
    return shifted


def complete_positions(rest_pos: F64, absent: Sequence[int]) -> F64:
    """``rest_pos (21, 3)`` with the rows of the ``absent`` fingers (hand order) filled by their stand-ins
    (module docstring). NaN tips of present fingers stay NaN and make NaN stand-in tips."""
    out = np.array(rest_pos, dtype=np.float64, copy=True)
    if not absent:
        return out
    long_present = {PLACE[f]: _chain(out, f).copy() for f in PLACE if f not in absent}
    for f in sorted(a for a in absent if a != THUMB):
        out[1 + 4 * f : 5 + 4 * f] = _long_at(long_present, PLACE[f])
    if THUMB in absent:
        beyond = _long_at(long_present, -1.0)  # a long finger one place beyond the index
        wrist = out[0]
        cmc = wrist + 0.4 * (beyond[0] - wrist)
        direction = beyond[1] - cmc
        direction = direction / (np.linalg.norm(direction) + 1e-300)
        lengths = np.linalg.norm(np.diff(beyond, axis=0), axis=-1)
        lengths = np.where(np.isfinite(lengths), lengths, lengths[0])
        points = [cmc]
        for k, length in enumerate((np.linalg.norm(beyond[0] - cmc) * 0.6, lengths[0], lengths[1])):
            points.append(points[k] + length * direction)
        out[17:21] = np.array(points)
    return out


def complete_bend(bend: F64, absent: Sequence[int]) -> F64:
    """``bend (5, 3)`` with the ``absent`` fingers' bend axes from the present ones (unit)."""
    out = np.array(bend, dtype=np.float64, copy=True)
    if not absent:
        return out
    present = {PLACE[f]: out[f][None] for f in PLACE if f not in absent}
    for f in sorted(a for a in absent if a != THUMB):
        places = sorted(present)
        lo = [p for p in places if p < PLACE[f]]
        hi = [p for p in places if p > PLACE[f]]
        if lo and hi:
            v = _long_at(present, PLACE[f])[0]
        else:
            v = present[lo[-1] if lo else hi[0]][0]
        out[f] = v / (np.linalg.norm(v) + 1e-300)
    if THUMB in absent:
        out[THUMB] = present[min(present)][0]
    return out


__all__ = ["PLACE", "complete_bend", "complete_positions"]
