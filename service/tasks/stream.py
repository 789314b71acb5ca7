"""The live stream's worker tasks (``/v1/stream``): open a stream (check it, name the target's nodes), and
retarget one frame.

Each frame is a one-frame retarget through the same pipeline as a clip, with the causal decode of
:mod:`service.retarget.live` (mode ``asrn``): the answer to frame n uses frames ≤ n only. It differs from a
clip's answer where the clip's decode looks ahead (the network's temporal convolutions, the interpolation
towards the next key frame, the smoothing of corrections): docs/api.md has the trade-off.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson
from numpy.typing import NDArray

from service.retarget import Motion, Rig
from service.retarget import retarget as run_retarget
from service.retarget.errors import RetargetInputError
from service.retarget.file_nodes import motion_on_tree, result_on_file
from service.retarget.landmark_stream import LandmarkStream
from service.retarget.live import LiveState
from service.retarget.nodes import node_rotations
from service.retarget.pipeline import Mode, hand_pairs, side_pairs
from service.tasks.retarget import RigRef, require_model, score_summary
from service.tasks.state import WorkerState


@dataclass(frozen=True)
class StreamSpec:
    """One stream as the server decided it from its first message.

    ``source`` (a stored rig) or ``landmarks`` (``(layout, side)``) is the source; ``first`` is a landmark
    stream's first frame ``(P, 3)`` once it came (its hand is built from it). ``stream`` is the stream's
    id, which keys the worker's cache of that hand.
    """

    stream: str
    target: RigRef
    fps: float
    source: RigRef | None = None
    landmarks: tuple[str, str] | None = None
    first: NDArray[np.float64] | None = None
    mode: Mode = "asrn"
    hands: dict[str, str] | None = None
    anatomical_clamp: bool = True
    keep_contacts: bool = True
    semantic_refinement: bool = True


def stream_open(
    state: WorkerState, spec: StreamSpec, target_record: dict[str, Any], source_record: dict[str, Any] | None
) -> dict[str, Any]:
    """Check the stream's rigs, hands and mode: ``{"target_nodes": [names], "hands": {source side: target
    side}}`` (the nodes every answer's ``rotations`` holds, in order), or the problem."""
    require_model(state, spec.mode)
    target = state.rig(spec.target.key, target_record)
    if spec.landmarks is not None:
        side = spec.landmarks[1]
        if side not in ("left", "right"):
            raise RetargetInputError(f"source.landmarks.side must be 'left' or 'right', got {side!r}")
        if spec.hands is not None and set(spec.hands) != {side}:
            raise RetargetInputError(
                f"hands: the landmarks are one {side} hand (source.landmarks.side), so 'hands' maps {side!r} "
                f"only, e.g. {{{side!r}: {side!r}}}; got {sorted(spec.hands)}"
            )
        pairs = side_pairs([side], sorted(target.hands), spec.hands)
    else:
        assert spec.source is not None and source_record is not None
        pairs = hand_pairs(state.rig(spec.source.key, source_record), target, spec.hands)
    rest = np.zeros((1, 21, 3, 3))
    rest[:] = np.eye(3)
    names = [
        target.tree.names[node]
        for _, d in pairs
        for node in node_rotations(target.tree, target.hands[d].nodes, rest)
    ]
    return {"target_nodes": names, "hands": dict(pairs)}


def stream_frame(
    state: WorkerState,
    spec: StreamSpec,
    seq: int,
    frame: dict[str, Any],
    scores: bool,
    live: LiveState | None,
    target_record: dict[str, Any],
    source_record: dict[str, Any] | None,
) -> tuple[bytes, LiveState | None]:
    """Retarget one frame: the answer's JSON ``{"seq", "rotations": {target node: [x, y, z, w]},
    "translations"? (flat hands: {node: [x, y, z]}), "scores"? ({target side: summary}, with ``scores``)}``.

    ``frame``: ``{"rotations": {source node: (4,) xyzw}}`` (a rig source) or ``{"positions": (P, 3)}`` (a
    landmark source); ``live``: the state the stream's previous frame left (mode ``asrn``,
    :mod:`service.retarget.live`), returned for the next with the answer."""
    require_model(state, spec.mode)
    target = state.rig(spec.target.key, target_record)
    source, motion = _source_frame(state, spec, frame, source_record)
    result = run_retarget(
        source,
        target,
        motion,
        mode=spec.mode,
        hands=spec.hands,
        model=state.model,
        scores=scores,
        anatomical_clamp=spec.anatomical_clamp,
        keep_contacts=spec.keep_contacts,
        semantic_refinement=spec.semantic_refinement,
        live=spec.mode == "asrn",
        live_state=live,
    )
    after = result.live
    result = result_on_file(result, target, source)
    answer: dict[str, Any] = {"seq": seq, "rotations": {n: q[0] for n, q in result.rotations.items()}}
    if result.translations:
        answer["translations"] = {n: p[0] for n, p in result.translations.items()}
    if scores:
        answer["scores"] = score_summary(result.scores)
    return orjson.dumps(answer, option=orjson.OPT_SERIALIZE_NUMPY), after


def _source_frame(
    state: WorkerState, spec: StreamSpec, frame: dict[str, Any], source_record: dict[str, Any] | None
) -> tuple[Rig, Motion]:
    if spec.landmarks is not None:
        if "positions" not in frame:
            raise RetargetInputError(
                'a landmark stream\'s frames are {"seq": n, "positions": [[x, y, z], ...]}; this one has '
                "no 'positions'"
            )
        layout, side = spec.landmarks
        positions = _array(frame["positions"], "positions")
        first = spec.first if spec.first is not None else positions
        rig = state.stream_rig(spec.stream, lambda: LandmarkStream.start(layout, side, first).rig)
        return rig, LandmarkStream(layout, rig).motion(positions, spec.fps)
    assert spec.source is not None and source_record is not None
    if "rotations" not in frame:
        raise RetargetInputError(
            'a rig stream\'s frames are {"seq": n, "rotations": {node: [x, y, z, w]}}; this one has no '
            "'rotations'"
        )
    source = state.rig(spec.source.key, source_record)
    tracks = {
        name: _array(q, f"rotations[{name!r}]").reshape(1, -1) for name, q in frame["rotations"].items()
    }
    return source, motion_on_tree(source, Motion.parse(spec.fps, tracks))


def _array(value: Any, field: str) -> NDArray[np.float64]:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise RetargetInputError(f"{field} is not an array of numbers") from None
