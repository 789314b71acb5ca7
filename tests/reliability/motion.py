"""Motions for the suite: a deterministic clip over a registered rig's finger nodes."""

from __future__ import annotations

import math
from typing import Any


def finger_nodes(rig: dict[str, Any]) -> list[str]:
    """The finger joint names of every hand of a Rig body (tips excluded)."""
    names: list[str] = []
    for hand in rig["hands"].values():
        if hand is None:
            continue
        for chain in hand["fingers"].values():
            names.extend(n for n in chain[:3] if n)
    return names


def clip(rig: dict[str, Any], frames: int, *, fps: float = 30.0, seed: int = 0) -> dict[str, Any]:
    """A smooth curl about x on every finger joint: ``{"fps", "rotations"}`` (x, y, z, w)."""
    rotations: dict[str, list[list[float]]] = {}
    for k, name in enumerate(finger_nodes(rig)):
        track = []
        for t in range(frames):
            angle = 0.6 * math.sin(0.05 * t + 0.3 * k + seed)
            track.append([math.sin(angle / 2), 0.0, 0.0, math.cos(angle / 2)])
        rotations[name] = track
    return {"fps": fps, "rotations": rotations}
