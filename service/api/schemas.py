"""Wire models: what clients send and get back. Units and conventions live in the field descriptions.

Conventions: quaternions are ``[x, y, z, w]`` (scalar last), glTF node-local (exactly what a glTF animation
channel or three.js ``bone.quaternion`` holds); matrices are 3×3 nested row lists acting on column vectors;
lengths are in the rig's own units; times in seconds; frame rates in frames per second.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator, model_validator

from service.retarget.landmarks import POINTS as LANDMARK_POINTS
from service.retarget.motion import MAX_FPS

Side = Literal["left", "right"]
Finger = Literal["thumb", "index", "middle", "ring", "pinky"]
Mode = Literal["asrn", "tbs_copy", "copy", "direction_copy"]
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Mat3 = Annotated[list[Vec3], Field(min_length=3, max_length=3)]


class Problem(BaseModel):
    """RFC 9457 problem details (``application/problem+json``); extension members may follow."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(description="problem type URI, ``urn:s2h:problem:<slug>``")
    title: str = Field(description="short, fixed summary of the problem type")
    status: int = Field(description="HTTP status code")
    detail: str = Field(description="what exactly is wrong with this request")
    instance: str | None = Field(default=None, description="the request path")


# -- rigs --------------------------------------------------------------------------------------------------
class Hand(BaseModel):
    """One hand as registration found and annotated it."""

    wrist: str = Field(description="wrist node name")
    fingers: dict[Finger, list[str | None]] = Field(
        description="per finger the hand has: [proximal, intermediate, distal, tip] node names; tip is null "
        "when the rig has no tip joint, a joint null when it is virtual (a chain shortened by a zero-length "
        "bone, never rotated)"
    )
    missing_fingers: list[Finger] = Field(
        default_factory=list,
        description="the fingers the hand lacks (a three- or four-digit hand): retargeting onto it drops "
        "them, with a warning; from it, the target's stay at rest",
    )
    tip_source: dict[Finger, Literal["joint", "mesh", "extrapolated"]] = Field(
        description="where each fingertip position came from"
    )
    annotation: Literal["mesh", "skeleton", "override"] = Field(
        description="how the twist-bend-splay frames were found (mesh ray fan, skeleton fallback or manual)"
    )
    tbs_frames: dict[Finger, list[Mat3]] = Field(
        description="per finger 4 rotation matrices (3×3, row lists) whose columns are the twist, bend "
        "and splay axes, in the rig's rest world frame"
    )
    hand_size: float = Field(description="wrist to middle knuckle, rig units")
    shape: list[float] = Field(description="shape parameters of the hand (the network's static input)")
    overrides: dict[Finger, FingerOverride] = Field(
        default_factory=dict,
        description="the PATCH overrides in force, by finger (0° puts a finger back to automatic)",
    )


class Hands(BaseModel):
    left: Hand | None
    right: Hand | None


class RigAnimation(BaseModel):
    """One animation stored in the rig file (retarget it with ``"motion": {"animation": name}``)."""

    name: str
    frames: int = Field(description="key frames of its longest track")
    duration_s: float = Field(description="seconds, from 0 to its last key")
    fps: float | None = Field(description="the keys' rate when they are evenly spaced, else null")
    nodes: list[str] = Field(
        description="the nodes it animates (rotation, translation, scale or morph target weights)"
    )
    hands: list[Side] = Field(description="the registered hands whose fingers it rotates")


class Rig(BaseModel):
    """A registered rig. Registration happens once, at upload; later requests reuse its result."""

    id: str = Field(description="content-derived id (keyed hash of the bytes and the tenant), 64 hex digits")
    name: str
    format: Literal["glb", "gltf", "vrm", "fbx"]
    created_at: str = Field(description="RFC 3339 UTC timestamp")
    hands: Hands
    animations: list[RigAnimation] = Field(
        default_factory=list, description="the animations stored in the file (none: an empty list)"
    )
    warnings: list[str] = Field(
        description="what registration repaired, guessed or could not use, and the overrides in force"
    )


class RigList(BaseModel):
    data: list[Rig]
    count: int


class FingerOverride(BaseModel):
    model_config = ConfigDict(extra="forbid")

    splay_rotation_deg: float = Field(
        ge=-180,
        le=180,
        allow_inf_nan=False,
        description="rotate the finger's splay/bend axes about its twist axis",
    )


class RigPatch(BaseModel):
    """Manual correction of twist-bend-splay frames, as the paper's annotation tool allows."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [{"overrides": {"left": {"thumb": {"splay_rotation_deg": 12.5}}}}]},
    )

    overrides: dict[Side, dict[Finger, FingerOverride]] = Field(min_length=1)


# -- motions -----------------------------------------------------------------------------------------------
class MotionTracks(BaseModel):
    """Per-node rotation tracks, sampled uniformly at ``fps``."""

    model_config = ConfigDict(extra="forbid")

    fps: float = Field(
        gt=0, le=MAX_FPS, allow_inf_nan=False, description=f"frames per second (> 0, at most {MAX_FPS:g})"
    )
    rotations: dict[str, list[list[float]]] = Field(
        min_length=1,
        description="source node name → T quaternions [x, y, z, w] (scalar last), glTF node-local, one per "
        "frame; every node has the same T; nodes not listed stay at their rest rotation",
    )

    @field_validator("rotations")
    @classmethod
    def _check_tracks(cls, rotations: dict[str, list[list[float]]]) -> dict[str, list[list[float]]]:
        frames: int | None = None
        for name, track in rotations.items():
            if not track:
                raise ValueError(f"rotations[{name!r}] has no frames")
            if frames is None:
                frames = len(track)
            elif len(track) != frames:
                raise ValueError(
                    f"ragged motion: rotations[{name!r}] has {len(track)} frames, others have {frames}"
                )
            bad = next((t for t, q in enumerate(track) if len(q) != 4), None)
            if bad is not None:
                raise ValueError(
                    f"rotations[{name!r}][{bad}] has {len(track[bad])} components; expected 4 (x, y, z, w)"
                )
            q = np.asarray(track, dtype=np.float64)  # (T, 4)
            finite = np.isfinite(q).all(axis=1)
            if not finite.all():
                raise ValueError(f"rotations[{name!r}][{int(np.argmin(finite))}] contains NaN or infinity")
            tiny = np.einsum("ti,ti->t", q, q) < 1e-12
            if tiny.any():
                raise ValueError(f"rotations[{name!r}][{int(np.argmax(tiny))}] is a zero-length quaternion")
        return rotations

    @property
    def frames(self) -> int:
        return len(next(iter(self.rotations.values())))


class MotionAnimation(BaseModel):
    """An animation stored in the source rig's own file, by name or by index."""

    model_config = ConfigDict(extra="forbid")

    animation: str | Annotated[int, Field(ge=0)] = Field(
        description="animation name, or its index in the file"
    )


def _motion_kind(value: Any) -> str:
    if isinstance(value, dict):
        return "animation" if "animation" in value else "tracks"
    return "animation" if isinstance(value, MotionAnimation) else "tracks"


Motion = Annotated[
    Annotated[MotionTracks, Tag("tracks")] | Annotated[MotionAnimation, Tag("animation")],
    Discriminator(_motion_kind),
]


class SourceLandmarks(BaseModel):
    """Tracked joint positions of one hand (hand tracking instead of a source rig), one frame per entry."""

    model_config = ConfigDict(extra="forbid")

    layout: Literal["mediapipe-21", "webxr-25"] = Field(
        description="mediapipe-21: MediaPipe Hands' 21 landmarks (0 wrist; 1–4 thumb CMC, MCP, IP, tip; "
        "5–8 index MCP, PIP, DIP, tip; 9–12 middle; 13–16 ring; 17–20 pinky); webxr-25: the 25 joints of "
        "WebXR's XRHand in its order (wrist; thumb-metacarpal, -phalanx-proximal, -phalanx-distal, -tip; "
        "then index, middle, ring, pinky: -metacarpal, -phalanx-proximal, -phalanx-intermediate, "
        "-phalanx-distal, -tip), the positions of the joint poses"
    )
    side: Side = Field(description="the hand's anatomical side")
    fps: float = Field(
        gt=0, le=MAX_FPS, allow_inf_nan=False, description=f"frames per second (> 0, at most {MAX_FPS:g})"
    )
    positions: list[list[Vec3] | None] = Field(
        min_length=1,
        description="T frames, each the layout's points [x, y, z] in its order, or null where tracking was "
        "lost (bridged from the neighbouring frames; at most half may be null); any units, any placement: "
        "the result is the same for the same hand moved, turned or uniformly scaled",
    )
    smoothing: bool = Field(
        default=True,
        description="filter tracking jitter out of the positions (a bilateral filter in time that keeps "
        "changes of pose; docs/geometry.md); false: the frames as sent (clean or synthetic data, or a "
        "sequence of unrelated poses one frame each)",
    )

    @field_validator("positions")
    @classmethod
    def _check_frames(cls, positions: list[list[list[float]] | None]) -> list[list[list[float]] | None]:
        bad_value = next(
            (t for t, f in enumerate(positions) if f is not None and not np.isfinite(f).all()), None
        )
        if bad_value is not None:
            raise ValueError(f"positions[{bad_value}] contains NaN or infinity (send null for a lost frame)")
        return positions

    @model_validator(mode="after")
    def _check_layout(self) -> SourceLandmarks:
        points = LANDMARK_POINTS[self.layout]
        bad = next((t for t, f in enumerate(self.positions) if f is not None and len(f) != points), None)
        if bad is not None:
            raise ValueError(
                f"layout {self.layout!r} has {points} points per frame; positions[{bad}] has "
                f"{len(self.positions[bad] or [])}"
            )
        return self

    @property
    def frames(self) -> int:
        return len(self.positions)


class RetargetRequest(BaseModel):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "source_rig": "<rig id>",
                    "target_rig": "<rig id>",
                    "mode": "asrn",
                    "motion": {"fps": 30, "rotations": {"Index_Proximal_L": [[0.0, 0.0, 0.2588, 0.9659]]}},
                }
            ]
        },
    )

    source_rig: str | None = Field(
        default=None,
        min_length=1,
        max_length=128,
        description="id of the rig the motion was made for (with motion; or send source_landmarks instead)",
    )
    target_rig: str = Field(min_length=1, max_length=128, description="id of the rig to retarget onto")
    motion: Motion | None = Field(
        default=None,
        description="the source rig's motion (with source_rig; or send source_landmarks instead)",
    )
    source_landmarks: SourceLandmarks | None = Field(
        default=None,
        description="tracked joint positions of one hand, instead of source_rig + motion (docs/api.md)",
    )
    mode: Mode = Field(
        default="asrn",
        description="asrn: the network (semantics-preserving); tbs_copy: copy twist-bend-splay angles; "
        "copy: copy hand-local rotations; direction_copy: each finger bone points where the source's does in "
        "the palm frame (what engines' aligned retargeters give)",
    )
    frame_policy: Literal["native", "resample"] = Field(
        default="native",
        description="mode asrn only: run the network on the clip's own frames (native), or resample to the "
        "network's 5 fps training rate and slerp back (resample); the result always has the request's frames",
    )
    anatomical_clamp: bool = Field(
        default=True,
        description="mode asrn only: clamp the start's twist/bend/splay angles to the anatomical limits "
        "(spec §6.3), widened per frame to wherever the source's own joint goes, and keep the solves inside "
        "them: the result never leaves them further than the source does. false: the solves stay inside "
        "the limits widened to the start's own angles too (docs/api.md)",
    )
    keep_contacts: bool = Field(
        default=True,
        description="mode asrn only: refine the frames where the source's fingertips touch (or nearly "
        "touch) a fingertip, a phalanx or the palm, so that pinches and rings stay closed and no contact "
        "is invented (docs/api.md)",
    )
    semantic_refinement: bool = Field(
        default=True,
        description="mode asrn only: start from the better of the network, TBS Copy and direction copy "
        "(by the semantic matrix, per key frame) and move the fingers towards the source's semantic matrix "
        "(ASM) directions before the contact refinement. false: the network's output alone is refined, "
        "the faster setting (docs/api.md has both measured)",
    )
    hands: dict[Side, Side] | None = Field(
        default=None,
        description="source side → target side; default: same side where both rigs have it, a one-hand rig "
        "maps to the other rig's single hand (mirrored when the sides differ)",
    )
    target_animation: Annotated[str, Field(min_length=1)] | Annotated[int, Field(ge=0)] | None = Field(
        default=None,
        description="fix the fingers of an animation stored in the target rig's file (its name, or its "
        "index in the file; the rig's animations list them): the motion is laid on its timeline (frame k at "
        "k / fps; a shorter motion holds its last frame, a longer one is cut with a warning) and the answer "
        "is that animation with the retargeted finger rotations at its key times, every other channel kept "
        "as it is (docs/api.md)",
    )

    @model_validator(mode="after")
    def _one_source(self) -> RetargetRequest:
        rig = self.source_rig is not None or self.motion is not None
        if self.source_landmarks is not None and rig:
            raise ValueError(
                "send one source: source_rig + motion (a registered rig's node rotations) or "
                "source_landmarks (tracked joint positions), not both"
            )
        if self.source_landmarks is not None:
            return self
        if self.source_rig is None and self.motion is None:
            raise ValueError(
                "a retarget needs a source: source_rig + motion (a registered rig's node rotations, "
                '{"fps", "rotations"} or {"animation"}) or source_landmarks ({"layout", "side", "fps", '
                '"positions"}: tracked joint positions)'
            )
        if self.source_rig is None:
            raise ValueError(
                "motion needs source_rig, the id of the rig whose nodes it rotates (tracked joint positions "
                "go in source_landmarks instead)"
            )
        if self.motion is None:
            raise ValueError(
                'source_rig needs a motion: {"fps", "rotations": {node: [[x, y, z, w], ...]}} or '
                '{"animation": name} of the rig\'s own file'
            )
        return self


class SkinContact(BaseModel):
    pair: str = Field(
        description="'<finger>-<finger>' (fingertips), 'thumb-<finger> phalanx' or '<finger>-palm'"
    )
    frames: int = Field(description="frames where the source has this contact")
    source: float = Field(description="mean distance over those frames on the source, σ units")
    result: float = Field(description="mean distance over those frames on the result, σ units")
    kept: float = Field(description="share of those frames where the result has the contact too")


class Scores(BaseModel):
    s_palm: float = Field(
        description="S_palm between source and result (paper §6): the mean cosine of the finger-to-palm "
        "directions, -1 to 1; 1 = the source's"
    )
    s_finger: float = Field(
        description="S_finger between source and result (paper §6), as the paper's code counts it: the mean "
        "cosine over all 20 x 20 joint pairs, the 20 zero-length diagonal pairs counting 0, so its ceiling "
        "is 0.95 (a pose copied onto its own rig)"
    )
    s_finger_offdiag: float = Field(
        description="S_finger over the 380 pairs of distinct joints only: -1 to 1, ceiling 1"
    )
    s_finger_middle: float | None = Field(
        description="s_finger_offdiag over the rows of the middle finger's joints; null when either hand "
        "lacks the finger (the scores then count the fingers both hands have)"
    )
    s_finger_ring: float | None = Field(description="the same for the ring finger")
    s_finger_pinky: float | None = Field(description="the same for the pinky")
    s_finger_index: float | None = Field(description="the same for the index finger")
    s_finger_thumb: float | None = Field(description="the same for the thumb")
    contact_precision: float = Field(
        description="of the result's skin contacts, the share the source has too (1 when the result has none)"
    )
    contact_recall: float = Field(
        description="of the source's skin contacts, the share the result keeps (1 when the source has none); "
        "pooled over frames and the 19 skin pairs"
    )
    contact_f1: float = Field(description="harmonic mean of contact_precision and contact_recall")
    contact_threshold: float = Field(
        description="σ units (hand size): a skin pair whose joint centres are nearer than this is in contact"
    )
    contacts: list[SkinContact] = Field(description="every skin pair in contact somewhere in the source")


class RetargetResponse(BaseModel):
    mode: Mode
    fps: float = Field(description="frames per second of the result (the request's rate)")
    frames: int = Field(description="T, the number of frames")
    times: list[float] | None = Field(
        default=None,
        description="with target_animation: the T key times of that animation, seconds, where the frames are "
        "(otherwise frame k is at k / fps)",
    )
    rotations: dict[str, list[list[float]]] = Field(
        description="target node name → T quaternions [x, y, z, w], glTF node-local: every mapped finger "
        "joint of each retargeted hand"
    )
    translations: dict[str, list[list[float]]] | None = Field(
        default=None,
        description="target node name → T positions [x, y, z], node-local, rig units; only for rigs whose "
        "finger joints are not parented along the finger (WebXR-style flat hands)",
    )
    scores: dict[str, Scores] = Field(description="per target side")
    warnings: list[str]


# -- jobs --------------------------------------------------------------------------------------------------
class Job(BaseModel):
    id: str
    status: Literal["queued", "running", "succeeded", "failed"]
    created_at: str
    updated_at: str
    frames: int | None = Field(default=None, description="T of the result, once succeeded")
    error: Problem | None = Field(default=None, description="why the job failed")
    result: str | None = Field(default=None, description="where the result is, once succeeded")
