"""Typed wire models (pydantic v2), mirroring the service's ``clients/openapi.json``.

Conventions (the same as the service's): quaternions are ``(x, y, z, w)``, scalar last, glTF node-local, i.e.
exactly what a glTF animation channel or three.js ``bone.quaternion`` holds; they are sent as given (no
normalisation, no sign canonicalisation). Matrices are 3×3 nested row lists acting on column vectors; lengths
are in the rig's own units; times in seconds; frame rates in frames per second.

Response models ignore members they do not know, so a newer service does not break an older client.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import datetime
from typing import Any, Literal, TypeAlias

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "Finger",
    "FingerOverride",
    "FramePolicy",
    "Hand",
    "Hands",
    "Job",
    "JobStatus",
    "LandmarkLayout",
    "Landmarks",
    "Mat3",
    "Mode",
    "Motion",
    "MotionAnimation",
    "MotionTracks",
    "Problem",
    "Quat",
    "RetargetResult",
    "Rig",
    "Scores",
    "Side",
    "Vec3",
]

#: A unit quaternion ``(x, y, z, w)``, scalar last (glTF / three.js order).
Quat: TypeAlias = tuple[float, float, float, float]
#: A position ``(x, y, z)`` in the rig's units.
Vec3: TypeAlias = tuple[float, float, float]
#: A 3×3 matrix as three rows.
Mat3: TypeAlias = tuple[Vec3, Vec3, Vec3]
Side: TypeAlias = Literal["left", "right"]
Finger: TypeAlias = Literal["thumb", "index", "middle", "ring", "pinky"]
Mode: TypeAlias = Literal["asrn", "tbs_copy", "copy", "direction_copy"]
#: How mode asrn handles the frame rate: the clip's own frames, or resampled to the 5 fps training rate.
FramePolicy: TypeAlias = Literal["native", "resample"]
JobStatus: TypeAlias = Literal["queued", "running", "succeeded", "failed"]
#: Landmark layouts: MediaPipe Hands' 21 landmarks, or WebXR ``XRHand``'s 25 joints, each in its own order.
LandmarkLayout: TypeAlias = Literal["mediapipe-21", "webxr-25"]


class _Response(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True)


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Problem(_Response):
    """An RFC 9457 problem body; extension members are kept (``model_extra``)."""

    model_config = ConfigDict(extra="allow", frozen=True)

    type: str = "about:blank"
    title: str
    status: int
    detail: str = ""
    instance: str | None = None


# -- rigs --------------------------------------------------------------------------------------------------
class Hand(_Response):
    """One hand as registration found and annotated it."""

    wrist: str = Field(description="wrist node name")
    fingers: dict[Finger, list[str | None]] = Field(
        description="per finger [proximal, intermediate, distal, tip] node names; tip is None without a joint"
    )
    tip_source: dict[Finger, Literal["joint", "mesh", "extrapolated"]]
    annotation: Literal["mesh", "skeleton", "override"]
    tbs_frames: dict[Finger, list[Mat3]] = Field(
        description="per finger 4 rotation matrices whose columns are twist, bend, splay (rest world frame)"
    )
    hand_size: float = Field(description="wrist to middle knuckle, rig units")
    shape: list[float] = Field(description="shape parameters (the network's static input)")
    overrides: dict[Finger, dict[str, float]] = Field(
        default_factory=dict, description="the PATCH overrides in force: {finger: {'splay_rotation_deg': x}}"
    )


class Hands(_Response):
    left: Hand | None = None
    right: Hand | None = None


class RigAnimation(_Response):
    """An animation stored in the rig file: retarget it with ``MotionAnimation(animation=name)``, or fix its
    fingers with ``target_animation=name``."""

    name: str
    frames: int
    duration_s: float
    fps: float | None = None
    nodes: list[str] = Field(default_factory=list, description="the nodes it animates")
    hands: list[Side] = Field(default_factory=list, description="the hands whose fingers it rotates")


class Rig(_Response):
    """A registered rig; ``id`` is derived from the uploaded bytes (and the tenant)."""

    id: str
    name: str
    format: Literal["glb", "gltf", "vrm", "fbx"]
    created_at: datetime
    hands: Hands
    animations: list[RigAnimation] = Field(default_factory=list)
    warnings: list[str] = Field(default_factory=list)


class FingerOverride(_Request):
    """Rotate the finger's splay/bend axes about its twist axis, in degrees (−180…180)."""

    splay_rotation_deg: float


# -- motions -----------------------------------------------------------------------------------------------
class MotionTracks(_Request):
    """Per-node rotation tracks sampled at ``fps``: node name → T quaternions ``(x, y, z, w)``, node-local.

    Nodes not listed stay at their rest rotation; every track has the same number of frames.
    """

    fps: float = Field(gt=0)
    rotations: dict[str, list[Quat]]

    @classmethod
    def from_pose(cls, pose: Mapping[str, Sequence[float]], fps: float = 30.0) -> MotionTracks:
        """A one-frame clip from a static pose (node name → one quaternion ``(x, y, z, w)``)."""
        return cls.model_validate({"fps": fps, "rotations": {name: [list(q)] for name, q in pose.items()}})

    @classmethod
    def from_poses(cls, poses: Sequence[Mapping[str, Sequence[float]]], fps: float = 30.0) -> MotionTracks:
        """A clip with one frame per pose; every pose must name the same nodes."""
        names = list(poses[0]) if poses else []
        rotations = {name: [list(pose[name]) for pose in poses] for name in names}
        return cls.model_validate({"fps": fps, "rotations": rotations})

    @property
    def frames(self) -> int:
        return len(next(iter(self.rotations.values()), []))


class MotionAnimation(_Request):
    """An animation stored in the source rig's own file, by name or by index."""

    animation: str | int


class Landmarks(_Request):
    """Tracked joint positions of one hand: a source without a rig (``source_landmarks`` on the wire).

    ``positions``: T frames, each the layout's points ``(x, y, z)`` in its order (``mediapipe-21``: 0 wrist,
    1–4 thumb CMC…tip, 5–8 index MCP…tip, 9–12 middle, 13–16 ring, 17–20 pinky; ``webxr-25``: XRHand's
    joints, the positions of the joint poses), or None where tracking was lost; any units and placement.
    ``side`` is the hand's anatomical side. ``smoothing`` (the service's default: on) filters tracking jitter;
    False sends the frames as they are.
    """

    layout: LandmarkLayout
    side: Side
    fps: float = Field(gt=0)
    positions: list[list[Vec3] | None] = Field(min_length=1)
    smoothing: bool | None = None

    @classmethod
    def mediapipe(
        cls, frames: Sequence[Sequence[Sequence[float]] | None], side: Side, fps: float = 30.0, **kw: Any
    ) -> Landmarks:
        """MediaPipe Hands landmarks: T frames of 21 points (None for a frame without a hand)."""
        return cls(layout="mediapipe-21", side=side, fps=fps, positions=_frames(frames), **kw)

    @classmethod
    def webxr(
        cls, frames: Sequence[Sequence[Sequence[float]] | None], side: Side, fps: float = 72.0, **kw: Any
    ) -> Landmarks:
        """WebXR ``XRHand`` joint positions: T frames of 25 points in the XRHand order."""
        return cls(layout="webxr-25", side=side, fps=fps, positions=_frames(frames), **kw)

    @property
    def frames(self) -> int:
        return len(self.positions)


def _frames(frames: Sequence[Sequence[Sequence[float]] | None]) -> list[list[Vec3] | None]:
    """Plain float triples (numpy arrays and tuples become lists of floats)."""
    out: list[list[Vec3] | None] = []
    for frame in frames:
        out.append(None if frame is None else [(float(p[0]), float(p[1]), float(p[2])) for p in frame])
    return out


#: What ``retarget``/``submit_job`` take as ``motion`` (a plain JSON-shaped mapping works too).
Motion: TypeAlias = MotionTracks | MotionAnimation


class SkinContact(_Response):
    """A skin contact of the source (fingertips, thumb and phalanx, fingertip and palm) and whether the
    result kept it; distances in units of the hand size σ."""

    pair: str
    frames: int
    source: float
    result: float
    kept: float


class Scores(_Response):
    """Semantic agreement between source and result for one target hand (the paper's measures) and the
    skin contacts it kept."""

    s_palm: float
    s_finger: float
    s_finger_offdiag: float
    #: per finger: the off-diagonal S_finger over that finger's joints (None from an older service)
    s_finger_middle: float | None = None
    s_finger_ring: float | None = None
    s_finger_pinky: float | None = None
    s_finger_index: float | None = None
    s_finger_thumb: float | None = None
    contact_precision: float
    contact_recall: float
    #: skin contacts (None / empty from an older service)
    contact_f1: float | None = None
    contact_threshold: float | None = None
    contacts: list[SkinContact] = Field(default_factory=list)


class RetargetResult(_Response):
    """The retargeted finger motion: target node name → T quaternions ``(x, y, z, w)``, node-local."""

    mode: Mode
    fps: float
    frames: int
    times: list[float] | None = Field(
        default=None,
        description="with target_animation: the seconds of each frame, that animation's key times",
    )
    rotations: dict[str, list[Quat]]
    translations: dict[str, list[Vec3]] | None = Field(
        default=None, description="node-local positions, only for flat (WebXR-style) hands"
    )
    scores: dict[Side, Scores] = Field(default_factory=dict, description="per target side")
    warnings: list[str] = Field(default_factory=list)


# -- jobs --------------------------------------------------------------------------------------------------
class Job(_Response):
    id: str
    status: JobStatus
    created_at: datetime
    updated_at: datetime
    frames: int | None = None
    error: Problem | None = None
    result: str | None = Field(default=None, description="path of the result, once succeeded")

    @property
    def done(self) -> bool:
        """True once the job has succeeded or failed."""
        return self.status in ("succeeded", "failed")


def dump_landmarks(landmarks: Landmarks) -> dict[str, Any]:
    """The JSON body member for ``source_landmarks`` (``smoothing`` only when set)."""
    return landmarks.model_dump(mode="json", exclude_none=True)


def dump_motion(motion: Motion | Mapping[str, Any]) -> dict[str, Any]:
    """The JSON body member for ``motion``; a mapping is sent as is (the service validates it)."""
    if isinstance(motion, BaseModel):
        return motion.model_dump(mode="json")
    return dict(motion)
