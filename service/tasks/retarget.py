"""The retarget worker task: a :class:`RetargetTask` (what the server decided) → JSON and/or GLB bytes."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import orjson

from service.core.errors import InvalidInput, ModelUnavailable, TooManyFrames, problem_of
from service.geometry.quat import quat_normalize, quat_slerp
from service.retarget import Motion, RetargetResult, Rig
from service.retarget import retarget as run_retarget
from service.retarget.file_nodes import motion_on_tree, result_on_file
from service.retarget.landmarks import landmark_source
from service.retarget.pipeline import Mode
from service.retarget.resample import FramePolicy
from service.retarget.timeline import Timeline, cut_motion, on_timeline, pick_animation
from service.rigs.scene import Scene
from service.rigs.writer import write_animated_glb, write_fixed_animation_glb
from service.tasks.state import WorkerState


@dataclass(frozen=True)
class RigRef:
    """A stored rig as the worker's caches know it: ``key`` = (id, etag); the upload's file name."""

    key: tuple[str, str]
    filename: str | None


@dataclass(frozen=True)
class RetargetTask:
    """One retarget as the server decided it (the request's validated fields, the rigs' keys, the limits).

    ``motion`` is the wire motion (``{"fps", "rotations": {node: (T, 4) xyzw}}``) or ``{"animation": name
    | index}`` of the source rig's file; ``outputs`` ⊆ ("json", "glb"); ``max_frames`` the clip limit in
    force (the sync or job limit), checked here for animation motions, whose length only the worker knows.
    ``source_landmarks`` (``{"layout", "side", "fps", "positions": (T, P, 3), NaN for a lost frame,
    "smoothing"}``) replaces the
    source rig and its motion (``source`` and ``motion`` None): the worker builds both from them
    (:func:`service.retarget.landmarks.landmark_source`). ``target_animation`` (a name or index of the
    target file's animations) lays the result on that animation's key times (:mod:`service.retarget.timeline`)
    and the GLB keeps the rest of that animation.
    """

    source: RigRef | None
    target: RigRef
    motion: dict[str, Any] | None
    outputs: tuple[str, ...]
    max_frames: int
    sync: bool = True
    source_landmarks: dict[str, Any] | None = None
    mode: Mode = "asrn"
    hands: dict[str, str] | None = None
    frame_policy: FramePolicy = "native"
    anatomical_clamp: bool = True
    keep_contacts: bool = True
    semantic_refinement: bool = True
    target_animation: str | int | None = None

    @classmethod
    def options(cls, request: Mapping[str, Any]) -> dict[str, Any]:
        """The request fields that are task options (a job stored by an older version may lack some: their
        defaults apply)."""
        names = {f.name for f in fields(cls)} - {
            "source",
            "target",
            "motion",
            "outputs",
            "max_frames",
            "sync",
            "source_landmarks",
        }
        return {k: v for k, v in request.items() if k in names and v is not None}


def motion_from_animation(
    scene: Scene,
    selector: str | int,
    fps: float | None = None,
    *,
    check_frames: Callable[[int], None] | None = None,
) -> Motion:
    """Sample the rotation tracks of one stored animation uniformly (slerp) into a ``Motion``.

    The rate is the animation's own key rate (median key spacing) rounded to a whole fps, clamped to
    [1, 120]; a single-key animation gives one frame. ``check_frames(T)`` is called with the frame count
    before anything of that size is allocated (an animation whose keys span 10⁹ s is refused there, not
    sampled).
    """
    names = list(scene.animations)
    animation = scene.animations[names[pick_animation(names, selector, "motion.animation", "source")]]
    if not animation.rotations:
        raise InvalidInput(f"animation {animation.name!r} has no rotation tracks")
    if fps is None:
        spacings = np.concatenate(
            [np.diff(t.times) for t in animation.rotations.values() if len(t.times) > 1] or [np.zeros(0)]
        )
        spacings = spacings[spacings > 1e-6]
        fps = float(np.clip(np.round(1.0 / np.median(spacings)), 1, 120)) if spacings.size else 30.0
    start = min(float(t.times[0]) for t in animation.rotations.values())
    end = max(float(t.times[-1]) for t in animation.rotations.values())
    span = (end - start) * fps
    frames = max(1, round(span) + 1) if np.isfinite(span) else 2**62
    if check_frames is not None:
        check_frames(frames)
    times = start + np.arange(frames) / fps
    rotations: dict[str, np.ndarray] = {}
    for node, track in animation.rotations.items():
        values = quat_normalize(track.values)
        if len(track.times) == 1:
            rotations[scene.names[node]] = np.repeat(values[:1], frames, axis=0)
            continue
        if track.interpolation == "STEP":
            idx = np.clip(np.searchsorted(track.times, times, side="right") - 1, 0, len(track.times) - 1)
            rotations[scene.names[node]] = values[idx]
            continue
        idx = np.clip(np.searchsorted(track.times, times, side="right") - 1, 0, len(track.times) - 2)
        t0, t1 = track.times[idx], track.times[idx + 1]
        u = np.clip((times - t0) / np.maximum(t1 - t0, 1e-12), 0.0, 1.0)
        rotations[scene.names[node]] = quat_slerp(values[idx], values[idx + 1], u)
    return Motion.parse(fps, rotations)


def _check_frames(frames: int, task: RetargetTask) -> None:
    if frames > task.max_frames:
        raise TooManyFrames.for_clip(frames, task.max_frames, sync=task.sync)


def _motion(state: WorkerState, task: RetargetTask, source_file: bytes | None, source: Rig) -> Motion:
    assert task.motion is not None and task.source is not None
    if "animation" in task.motion:
        if source_file is None:  # pragma: no cover - the server always sends it for animation motions
            raise InvalidInput("the source rig's file is needed for an animation motion")
        scene = state.scene(task.source.key, source_file, task.source.filename)
        return motion_from_animation(  # the scene's tracks: on its tree
            scene, task.motion["animation"], check_frames=lambda frames: _check_frames(frames, task)
        )
    return motion_on_tree(source, Motion.parse(task.motion["fps"], task.motion["rotations"]))


def retarget(
    state: WorkerState,
    task: RetargetTask,
    source_record: dict[str, Any] | None,
    target_record: dict[str, Any],
    source_file: bytes | None = None,
    target_file: bytes | None = None,
) -> dict[str, Any]:
    """Run one retarget. The records are ``RigRecord.to_json()`` (the source's None for landmarks); the
    source's file comes with an ``{"animation": ...}`` motion, the target's with GLB output.

    Returns ``{"frames": T, "json": bytes | None, "glb": bytes | None, "glb_warnings": [...],
    "glb_error": problem | None}``.
    """
    target = state.rig(task.target.key, target_record)
    timeline = None
    if task.target_animation is not None:  # checked first: a wrong name answers before any work
        if target_file is None:  # pragma: no cover - the server always sends it with target_animation
            raise InvalidInput("the target rig's file is needed for target_animation")
        scene = state.scene(task.target.key, target_file, task.target.filename)
        timeline = Timeline.of(scene.animations, task.target_animation)
    warnings: list[str] = []
    if task.source_landmarks is not None:  # tracked positions: a synthetic source rig and its motion
        lm = task.source_landmarks
        _check_hands(task.hands, lm["side"])
        built = landmark_source(
            lm["layout"], lm["side"], lm["fps"], lm["positions"], smoothing=lm.get("smoothing", True)
        )
        source, motion, warnings = built.rig, built.motion, built.warnings
    else:
        assert task.source is not None and source_record is not None
        source = state.rig(task.source.key, source_record)
        motion = _motion(state, task, source_file, source)
    _check_frames(motion.frames, task)  # the server checked wire motions; an animation's was checked above
    if timeline is not None:
        motion, cut = cut_motion(motion, timeline)
        warnings += cut
    require_model(state, task.mode)
    result = run_retarget(
        source,
        target,
        motion,
        mode=task.mode,
        hands=task.hands,
        model=state.model,
        frame_policy=task.frame_policy,
        anatomical_clamp=task.anatomical_clamp,
        keep_contacts=task.keep_contacts,
        semantic_refinement=task.semantic_refinement,
    )
    result.warnings[:0] = warnings
    if timeline is not None:
        result = on_timeline(result, timeline)
    out: dict[str, Any] = {
        "frames": int(result.frames),
        "json": None,
        "glb": None,
        "glb_warnings": [],
        "scores": score_summary(result.scores),
    }
    if "glb" in task.outputs:
        try:
            out["glb"], out["glb_warnings"] = _write_glb(state, task.target, target_file, result, timeline)
        except Exception as exc:
            if "json" not in task.outputs:
                raise
            out["glb_error"] = problem_of(exc)
    if "json" in task.outputs:
        out["json"] = _json_body(result_on_file(result, target, source))  # the GLB writer converts its own
    return out


def _check_hands(hands: dict[str, str] | None, side: str) -> None:
    """A ``hands`` map for landmarks names their side only (the source has that one hand)."""
    if hands is not None and set(hands) != {side}:
        raise InvalidInput(
            f"hands: the landmarks are one {side} hand (source_landmarks.side), so 'hands' maps {side!r} "
            f"only, e.g. {{{side!r}: {side!r}}}; got {sorted(hands)}"
        )


#: the scores a GLB answer carries in its ``S2H-Scores`` header, per side (the JSON answer has them all)
SUMMARY_SCORES = (
    "s_palm", "s_finger", "s_finger_offdiag", "contact_precision", "contact_recall", "contact_f1"
)  # fmt: skip


def require_model(state: WorkerState, mode: str) -> None:
    """Raise :class:`ModelUnavailable` (503, naming the modes that work) when ``mode`` needs the ASRN model
    and this worker has none."""
    if mode == "asrn" and state.model is None:
        raise ModelUnavailable(
            "mode 'asrn' needs the ASRN model, which is not loaded"
            + (f" ({state.model_error})" if state.model_error else "")
            + "; modes 'tbs_copy', 'copy' and 'direction_copy' work without it"
        )


def score_summary(scores: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """``{side: {score: value}}`` of :data:`SUMMARY_SCORES`, rounded to 4 decimals."""
    return {side: {k: round(float(s[k]), 4) for k in SUMMARY_SCORES} for side, s in scores.items()}


def _json_body(result: RetargetResult) -> bytes:
    body: dict[str, Any] = {
        "mode": result.mode,
        "fps": float(result.fps),
        "frames": int(result.frames),
        "rotations": {name: np.asarray(q, dtype=np.float64) for name, q in result.rotations.items()},
    }
    if result.times is not None:
        body["times"] = np.asarray(result.times, dtype=np.float64)
    if result.translations:
        body["translations"] = {name: np.asarray(p, np.float64) for name, p in result.translations.items()}
    body["scores"] = result.scores
    body["warnings"] = list(result.warnings)
    return orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY)


def _write_glb(
    state: WorkerState,
    target: RigRef,
    target_file: bytes | None,
    result: RetargetResult,
    timeline: Timeline | None,
) -> tuple[bytes, list[str]]:
    """The target rig's file with one animation holding the result (validator-clean; see rigs.writer): a new
    one, or the ``timeline``'s stored animation with the result's channels in place of its own."""
    if target_file is None:  # pragma: no cover - the server always sends it for GLB output
        raise InvalidInput("the target rig's file is needed for GLB output")
    scene = state.scene(target.key, target_file, target.filename)
    rotations = {scene.node_index(name): q for name, q in result.rotations.items()}
    translations = {scene.node_index(name): p for name, p in result.translations.items()} or None
    template = state.glb_template(target.key, target_file, scene)
    if timeline is not None:
        glb, warnings = write_fixed_animation_glb(
            target_file,
            scene.format,
            scene,
            timeline.index,
            timeline.times,
            rotations,
            translations,
            template=template,
        )
    else:
        glb, warnings = write_animated_glb(
            target_file,
            scene.format,
            scene,
            rotations,
            translations,
            fps=float(result.fps),
            template=template,
        )
    return glb, [*result.warnings, *warnings]
