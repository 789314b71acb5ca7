"""A retarget laid on the timeline of an animation stored in the target rig's file (``target_animation``).

Frame ``k`` of the motion is at ``k / fps`` seconds on the animation's timeline. The motion is retargeted
as it is, cut to the frames the timeline reaches (a longer motion loses the rest, with a warning), and the
result is sampled at the animation's key times (the union of its channels' keys): slerped between the two
frames around a key, and held at its last frame past the motion's end (a shorter motion, a single pose).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from service.core.errors import InvalidInput, NotFound
from service.geometry.quat import quat_slerp
from service.retarget.motion import Motion
from service.retarget.pipeline import RetargetResult
from service.rigs.scene import Animation

Array = NDArray[np.float64]


def pick_animation(names: Sequence[str], selector: str | int, field: str, rig: str) -> int:
    """The index in ``names`` (a rig file's animations, in order) of ``selector`` (a name, or an index),
    or a :class:`NotFound` (404) naming ``field``, the ``rig`` ("source" / "target") and the animations
    there are (none: what to do instead)."""
    listed = ", ".join(f"{i}: {n!r}" for i, n in enumerate(names[:20])) + (", …" if len(names) > 20 else "")
    if not names:
        wanted = f"index {selector}" if isinstance(selector, int) else f"animation named {selector!r}"
        raise NotFound(
            f"{field}: the {rig} rig's file holds no animation (so no {wanted}); omit {field}"
            + (" for a new animation on the rig" if rig == "target" else "")
            + f", or register a {rig} file that holds the animation",
            field=field,
        )
    if isinstance(selector, int) and not isinstance(selector, bool):
        if 0 <= selector < len(names):
            return selector
        raise NotFound(
            f"{field}: the {rig} rig's file has {len(names)} animation(s), so there is no index {selector}; "
            f"send a name or an index of {listed}",
            field=field,
        )
    if selector in names:
        return names.index(str(selector))
    raise NotFound(
        f"{field}: the {rig} rig's file has no animation named {selector!r}; send a name or an index of "
        f"{listed}",
        field=field,
    )


@dataclass(frozen=True)
class Timeline:
    """The animation the fingers are laid on: its ``index`` in the file, ``name`` and ``times (K,)`` seconds
    (its key times, strictly increasing)."""

    index: int
    name: str
    times: Array

    @classmethod
    def of(cls, animations: dict[str, Animation], selector: str | int) -> Timeline:
        """The stored animation ``selector`` names (``target_animation``; errors: :func:`pick_animation`)."""
        names = list(animations)
        index = pick_animation(names, selector, "target_animation", "target")
        animation = animations[names[index]]
        tracks = [t for ts in animation.tracks.values() for t in ts]
        if not tracks:
            raise InvalidInput(
                f"target_animation: animation {names[index]!r} moves no node (no rotation, translation, "
                "scale or morph weight keys), so it has no timeline to lay the fingers on; name one that "
                "moves the body",
                field="target_animation",
            )
        times = np.unique(np.concatenate([np.asarray(t.times, np.float64) for t in tracks]))
        return cls(index, names[index], times)

    @property
    def end_s(self) -> float:
        return float(self.times[-1])


def cut_motion(motion: Motion, timeline: Timeline) -> tuple[Motion, list[str]]:
    """``motion`` without the frames past the timeline's last key (the frame just after it kept, for the
    slerp there), and the warning that says so when any were cut."""
    needed = max(1, math.ceil(timeline.end_s * motion.fps - 1e-6) + 1)
    frames = motion.frames
    if frames <= needed:
        return motion, []
    rotations = {name: q[:needed] for name, q in motion.rotations.items()}
    warning = (
        f"the motion ({frames} frames, {(frames - 1) / motion.fps:.3f} s at {motion.fps:g} fps) is longer "
        f"than target animation {timeline.name!r} ({timeline.end_s:.3f} s): its last {frames - needed} "
        "frames were cut"
    )
    return dataclasses.replace(motion, rotations=rotations), [warning]


def on_timeline(result: RetargetResult, timeline: Timeline) -> RetargetResult:
    """``result`` (T frames at ``result.fps``) sampled at ``timeline.times``: rotations slerped, translations
    lerped, each held at its last frame past the end; ``frames`` = K, ``times`` set."""
    u = np.clip(timeline.times * result.fps, 0.0, max(result.frames - 1, 0))
    i0 = np.floor(u).astype(np.int64)
    i1 = np.minimum(i0 + 1, result.frames - 1)
    w = u - i0

    def rotations(q: Array) -> Array:
        return quat_slerp(q[i0], q[i1], w)

    def translations(p: Array) -> Array:
        return p[i0] * (1.0 - w)[:, None] + p[i1] * w[:, None]

    return dataclasses.replace(
        result,
        frames=len(timeline.times),
        rotations={name: rotations(np.asarray(q, np.float64)) for name, q in result.rotations.items()},
        translations={
            name: translations(np.asarray(p, np.float64)) for name, p in result.translations.items()
        },
        times=timeline.times,
        warnings=list(result.warnings),
    )
