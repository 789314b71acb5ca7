"""The animations stored in a rig file, kept channel by channel for GLB output (``target_animation``).

:func:`read_file_animations` decodes every channel of every animation of the file (rotation,
translation, scale and morph ``weights``), keyed by output node, with its sampler's key times and values
exactly as the file holds them (the raw integers of a quantised rotation or weights accessor, the float32
values otherwise).
:func:`kept_channels` re-encodes the channels of one of them into the output buffer unchanged, except those
that a retarget replaces: the same times, values, interpolation (CUBICSPLINE tangents included) and
component type, so that a player samples them exactly as it sampled the upload.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from service.rigs.errors import RigError
from service.rigs.gltf_reader import AccessorReader, GltfDocument

F32 = 5126
#: component types glTF allows for a rotation or weights output besides float (normalised integers)
_QUANTISED = {5120, 5121, 5122, 5123}
_PATHS = ("rotation", "translation", "scale", "weights")
#: (accessor (count, ncomp) values, componentType, type, normalised) → accessor index in the output buffer
Emit = Callable[[NDArray[Any], int, str, bool, bool], int]


@dataclass(frozen=True)
class FileChannel:
    """One channel: output ``node``, ``path`` (rotation | translation | scale | weights), the sampler's
    ``input`` (its accessor index in the file, shared between channels), ``times (K,)`` seconds (float32
    values), ``values (K or 3K, C)`` as stored (float32 values, or the raw integers of a normalised
    ``ctype``), ``atype`` (the accessor type) and ``interpolation``."""

    node: int
    path: str
    input: int
    times: NDArray[np.float64]
    values: NDArray[Any]
    ctype: int
    atype: str
    normalized: bool
    interpolation: str


@dataclass(frozen=True)
class FileAnimation:
    """One stored animation: its ``name`` as in the file (None when it has none), its ``channels`` on the
    output's nodes, ``extras`` and what could not be kept (``dropped``: a reason per dropped channel)."""

    name: str | None
    channels: tuple[FileChannel, ...]
    extras: Any = None
    dropped: tuple[str, ...] = ()


def read_file_animations(
    doc: GltfDocument, acc: AccessorReader, old_to_new: Mapping[int, int]
) -> tuple[FileAnimation, ...]:
    """Every animation of ``doc`` in the file's order, channels targeting the file's node ``o`` moved to
    output node ``old_to_new[o]``. A channel that cannot be kept (a node the output lacks, a pointer
    target, unreadable data) is listed in ``dropped``; the reader already refused malformed skeleton ones."""
    out = []
    for ai, an in enumerate(doc.gltf.get("animations") or []):
        if not isinstance(an, dict):
            continue
        samplers = an.get("samplers") or []
        channels: list[FileChannel] = []
        dropped: list[str] = []
        for ci, ch in enumerate(an.get("channels") or []):
            what = f"animation {ai} channel {ci}"
            target = ch.get("target") if isinstance(ch, dict) else None
            path = target.get("path") if isinstance(target, dict) else None
            node = target.get("node") if isinstance(target, dict) else None
            if path not in _PATHS or not isinstance(node, int) or node not in old_to_new:
                dropped.append(f"{what} (target {path!r}) cannot be kept")
                continue
            try:
                channels.append(_channel(acc, samplers[ch["sampler"]], old_to_new[node], path))
            except (RigError, KeyError, IndexError, TypeError, ValueError) as exc:
                dropped.append(f"{what} is unreadable ({exc})")
        name = an.get("name") if isinstance(an.get("name"), str) else None
        out.append(FileAnimation(name, tuple(channels), an.get("extras"), tuple(dropped)))
    return tuple(out)


def _channel(acc: AccessorReader, sampler: dict[str, Any], node: int, path: str) -> FileChannel:
    inp, outp = int(sampler["input"]), int(sampler["output"])
    meta = acc.meta(outp)
    ctype, normalized = int(meta["componentType"]), bool(meta.get("normalized", False))
    raw = path in ("rotation", "weights") and ctype in _QUANTISED and normalized
    values = acc.read(outp, normalize=not raw)
    if not raw:
        ctype, normalized = F32, False
    return FileChannel(
        node=node,
        path=path,
        input=inp,
        times=acc.read(inp)[:, 0],
        values=values,
        ctype=ctype,
        atype=str(meta["type"]),
        normalized=normalized,
        interpolation=str(sampler.get("interpolation", "LINEAR")),
    )


def kept_channels(
    animation: FileAnimation,
    replaced: Collection[tuple[int, str]],
    morph_targets: Mapping[int, int],
    emit: Emit,
    warnings: list[str],
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The glTF ``samplers`` and ``channels`` of ``animation`` without those whose ``(node, path)`` is in
    ``replaced``, their accessors written through ``emit`` (inputs shared as in the file). A weights channel
    whose node's mesh no longer has as many morph targets (``morph_targets``: node → count) as its values
    say is dropped, with a warning, as is everything in ``animation.dropped``."""
    warnings.extend(f"{why}; it was dropped" for why in animation.dropped)
    inputs: dict[int, int] = {}
    samplers: list[dict[str, Any]] = []
    channels: list[dict[str, Any]] = []
    for ch in animation.channels:
        if (ch.node, ch.path) in replaced:
            continue
        if ch.path == "weights":
            per_key = 3 if ch.interpolation == "CUBICSPLINE" else 1
            if len(ch.values) != per_key * len(ch.times) * morph_targets.get(ch.node, 0):
                warnings.append(
                    f"the morph weights channel of node {ch.node} no longer fits its mesh; dropped"
                )
                continue
        if ch.input not in inputs:
            inputs[ch.input] = emit(ch.times[:, None], F32, "SCALAR", False, True)
        output = emit(ch.values, ch.ctype, ch.atype, ch.normalized, False)
        samplers.append({"input": inputs[ch.input], "output": output, "interpolation": ch.interpolation})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": ch.node, "path": ch.path}})
    return samplers, channels
