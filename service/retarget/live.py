"""The causal decode of a live stream (mode ``asrn``, one frame at a time; :func:`service.retarget.retarget`
with ``live=``).

A clip's decode chooses its start and runs the semantic pass at key frames (5 a second and around the
source's jumps) and carries the keys' corrections to the frames between them, interpolated between the key
before and the key after. A stream has no key after, so it holds the last one's:

* a **key frame** (the stream's first, one :data:`KEY_SECONDS` after the last key, or a frame where a
  source joint turned more than :data:`SAME_POSE` radians from its angle at the last key) gets the whole
  decode of a one-frame clip: the best of the network, TBS Copy and direction copy, the semantic pass
  (:data:`KEY_ITERATIONS` iterations), the contact pass; its correction (result − network, in TBS Euler
  angles) is kept;
* any other frame starts from the network's pose plus the last key's correction, then gets the limit clamp
  and the contact pass, the cost of the fast decode.

The key frame itself is answered as the frames after it (:func:`decode_between` with its own
correction), so a held pose gets the same answer on every frame, and a moving one the network's motion
with the semantic correction of at most :data:`KEY_SECONDS` ago. The state travels with the stream
(:class:`LiveState`, a few hundred numbers), so any worker can answer its next frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from service.geometry.metrics import euler_to_tbs, limit_angles
from service.geometry.refine import ContactRefinement, HandToConstrain, constrain_hands
from service.geometry.semantic import SemanticRefinement

Array = NDArray[np.float64]

#: the longest a correction is held before the next key frame, seconds (a clip's keys: 5 a second)
KEY_SECONDS = 0.2
#: a source joint turning more than this (radians) from its angle at the last key makes a key frame
SAME_POSE = 0.2
#: semantic-pass iterations at a key frame (a clip's: 3; 1 reaches the same scores on held poses at
#: two thirds of the cost, docs/api.md)
KEY_ITERATIONS = 1


@dataclass(frozen=True)
class LiveState:
    """What a stream carries from frame to frame, per hand pair (in pair order): the source's TBS Euler
    angles at the last key frame and the correction found there, each ``(5, 3, 3)`` radians (twist, bend,
    splay per finger and joint), and the frames since that key."""

    source: tuple[Array, ...]
    delta: tuple[Array, ...]
    age: int = 0


@dataclass(frozen=True)
class LiveSteps:
    """The decode-side settings of a stream: its frame rate, the limit clamp, the contact pass."""

    fps: float
    clamp: bool
    contacts: ContactRefinement | None


def source_angles(hands: Sequence[HandToConstrain]) -> list[Array]:
    """Each hand's source TBS Euler angles ``(5, 3, 3)`` (the frame's, on the target's side)."""
    return [limit_angles(np.asarray(h.source_tbs, dtype=np.float64))[0] for h in hands]


def is_key(state: LiveState | None, angles: Sequence[Array], fps: float) -> bool:
    """Whether this frame (source angles ``angles``, one ``(5, 3, 3)`` per pair) is a key frame."""
    if state is None or len(state.source) != len(angles):
        return True
    if (state.age + 1) / fps >= KEY_SECONDS:
        return True
    return any(
        float(np.max(np.abs(_wrapped(a - s)))) > SAME_POSE for a, s in zip(angles, state.source, strict=True)
    )


def _wrapped(angle: Array) -> Array:
    out: Array = np.remainder(angle + np.pi, 2 * np.pi) - np.pi
    return out


def decode_key(
    hands: Sequence[HandToConstrain],
    angles: Sequence[Array],
    steps: LiveSteps,
) -> tuple[list[Array], LiveState]:
    """A key frame: the whole decode (``hands`` with their other starts and source ASM), and the state
    that keeps its correction. Returns each hand's ``Q (1, 5, 3, 3, 3)`` and the new state."""
    semantics = SemanticRefinement(iterations=KEY_ITERATIONS)
    out = constrain_hands(
        hands, fps=steps.fps, clamp=steps.clamp, contacts=steps.contacts, semantics=semantics
    )
    delta = tuple(
        _wrapped(limit_angles(q)[0] - limit_angles(np.asarray(h.Q, dtype=np.float64))[0])
        for q, h in zip(out, hands, strict=True)
    )
    return out, LiveState(tuple(angles), delta)


def decode_between(
    hands: Sequence[HandToConstrain],
    state: LiveState,
    steps: LiveSteps,
) -> tuple[list[Array], LiveState]:
    """A frame between keys: the network's pose plus the last key's correction, then the clamp and the
    contact pass. Returns each hand's ``Q (1, 5, 3, 3, 3)`` and the state one frame older."""
    started = []
    for h, d in zip(hands, state.delta, strict=True):
        a = limit_angles(np.asarray(h.Q, dtype=np.float64)) + d
        started.append(replace(h, Q=euler_to_tbs(a[..., 0], a[..., 1], a[..., 2])))
    out = constrain_hands(started, fps=steps.fps, clamp=steps.clamp, contacts=steps.contacts)
    return out, replace(state, age=state.age + 1)
