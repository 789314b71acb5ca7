"""Tracked landmarks as a retarget source: a synthetic source rig and its motion (docs/geometry.md).

Hand tracking (MediaPipe Hands, WebXR ``XRHand``) gives joint *positions*, no rig. The worker task turns
them into what the pipeline takes from a registered source rig, so every mode, the decode and the scores run
unchanged:

1. the layout's points in hand order (:data:`LAYOUTS`; WebXR's long-finger metacarpals are dropped);
2. every frame in its own palm frame (:func:`palm_frames`: origin the wrist, axes from the wrist and the
   index, middle and pinky knuckles, lengths ÷ the wrist–middle-knuckle distance), which removes the hand's
   placement, turn and scale; null frames (tracking lost) are bridged from their neighbours, and tracking
   jitter is filtered out without lag (:func:`smooth`);
3. one rest hand per clip (:func:`synthetic_rest`): the palm points (the long fingers' knuckles, the thumb's
   CMC) at their median palm-frame positions, each finger straight from its root with the clip's median bone
   lengths — a long finger along its knuckle's direction from the wrist in the palm plane, the thumb
   abducted and pitched as a typical rig's flattened thumb — and the §2.5 skeleton rule's bend axes
   (:func:`service.rigs.annotate.skeleton_bend`);
4. per frame, hand-local rotations root to tip that point each bone where the landmarks' bone points
   (:func:`hand_local_from_positions`: swings, and at the thumb's CMC the turn about its opposition axis),
   as the node-local rotations of a 21-node rig whose rest rotations are the identity (node-local =
   hand-local).

Everything is computed from palm-frame coordinates, so the result is the same for the same hand moved,
turned or uniformly scaled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from service.geometry.baselines import rotation_about, swing
from service.geometry.conventions import DegenerateHandError, normalize
from service.geometry.hand import (
    FINGER_JOINTS,
    FINGER_ROOTS,
    HAND_PARENTS,
    JOINT_NAMES,
    MIDDLE1,
    ROTATED,
    WRIST,
    HandModel,
)
from service.geometry.quat import matrix_to_quat
from service.geometry.tbs import palm_normal
from service.retarget.errors import RetargetInputError
from service.retarget.motion import MAX_FPS, Motion
from service.retarget.nodes import HandNodes, NodeTree
from service.retarget.rig import Rig, RigHand
from service.rigs.annotate import skeleton_bend

Array = NDArray[np.float64]
Layout = Literal["mediapipe-21", "webxr-25"]

_INDEX1 = int(FINGER_JOINTS[3, 0])
_PINKY1 = int(FINGER_JOINTS[2, 0])
_THUMB = 4
FINGER_NAMES = ("middle", "ring", "pinky", "index", "thumb")

#: per layout, the landmark index of each hand-order joint (wrist, middle, ring, pinky, index, thumb × 4)
LAYOUTS: dict[str, NDArray[np.int64]] = {
    # 0 wrist; 1–4 thumb CMC, MCP, IP, tip; 5–8 index MCP, PIP, DIP, tip; 9–12 middle; 13–16 ring; 17–20 pinky
    "mediapipe-21": np.array([0, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 5, 6, 7, 8, 1, 2, 3, 4]),
    # XRHand: wrist; thumb metacarpal, phalanx-proximal, -distal, tip; then index, middle, ring, pinky:
    # metacarpal, phalanx-proximal, -intermediate, -distal, tip (the long metacarpals are not hand joints)
    "webxr-25": np.array([0, 11, 12, 13, 14, 16, 17, 18, 19, 21, 22, 23, 24, 6, 7, 8, 9, 1, 2, 3, 4]),
}
POINTS: dict[str, int] = {"mediapipe-21": 21, "webxr-25": 25}
"""Points per frame of each layout."""

#: the synthetic rig's node names: node h is hand joint h
NODE_NAMES: tuple[str, ...] = JOINT_NAMES
#: a bone shorter than this share of the hand size, in a frame, gives no direction (the rest's is kept)
_MIN_BONE = 1e-6


@dataclass(frozen=True)
class LandmarkSource:
    """What a landmark clip becomes: a source rig with one hand on ``side``, its motion, and warnings."""

    rig: Rig
    motion: Motion
    warnings: list[str] = field(default_factory=list)

    @property
    def model(self) -> HandModel:
        """The synthetic hand."""
        return next(iter(self.rig.hands.values())).model


def positions_array(frames: Sequence[Any], points: int) -> Array:
    """Wire landmark frames (lists of ``points`` [x, y, z], or None where tracking was lost) as one float64
    ``(T, points, 3)`` array, NaN throughout for a lost frame; an array is returned as float64."""
    if isinstance(frames, np.ndarray):
        return np.asarray(frames, dtype=np.float64)
    out = np.full((len(frames), points, 3), np.nan)
    for t, frame in enumerate(frames):
        if frame is not None:
            out[t] = frame
    return out


def palm_frames(pos: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
    """Each frame's palm frame: ``(F (T, 3, 3), sigma (T,), degenerate (T,))`` for hand-order positions
    ``(T, 21, 3)``.

    Columns of ``F``: ``e1`` from the wrist to the middle knuckle; ``e2`` the normal of the wrist, index and
    pinky knuckles' plane (``(p_index − p_wrist) × (p_pinky − p_wrist)``), made orthogonal to ``e1``;
    ``e3 = e1 × e2``. ``sigma``: the wrist–middle-knuckle distance. ``degenerate``: the frames whose palm has
    no such frame (coincident or collinear knuckles); their ``F`` is the identity.
    """
    wrist = pos[:, WRIST]
    forward = pos[:, MIDDLE1] - wrist
    sigma = np.linalg.norm(forward, axis=-1)
    normal = np.cross(pos[:, _INDEX1] - wrist, pos[:, _PINKY1] - wrist)
    scale = np.maximum(np.max(np.abs(pos - wrist[:, None]), axis=(1, 2)), 1e-300)
    e1 = forward / np.maximum(sigma, 1e-300)[:, None]
    normal = normal - np.sum(normal * e1, axis=-1, keepdims=True) * e1
    size = np.linalg.norm(normal, axis=-1)
    bad = (sigma <= 1e-6 * scale) | (size <= 1e-6 * scale**2) | ~np.isfinite(size)
    e2 = normal / np.maximum(size, 1e-300)[:, None]
    F = np.stack([e1, e2, np.cross(e1, e2)], axis=-1)
    F[bad] = np.eye(3)
    return F, np.where(bad, 1.0, sigma), bad


def _bridge(local: Array, missing: NDArray[np.bool_]) -> Array:
    """Missing frames of ``local (T, 21, 3)`` linearly between their valid neighbours (held at the ends)."""
    if not np.any(missing):
        return local
    frames = np.arange(local.shape[0])
    valid = frames[~missing]
    out = local.copy()
    flat = out.reshape(len(frames), -1)
    for c in range(flat.shape[1]):
        flat[missing, c] = np.interp(frames[missing], valid, flat[~missing, c])
    return out


def _frame_list(frames: NDArray[np.int64]) -> str:
    shown = ", ".join(str(int(t)) for t in frames[:12])
    return shown + (f" and {len(frames) - 12} more" if len(frames) > 12 else "")


#: the thumb's rest direction: abducted this far from the long fingers' forward direction towards the index
#: side, in the palm plane, then pitched this far palmward (degrees; the flattened thumb of a typical rig)
THUMB_REST_DEG = (35.0, 10.0)
#: the thumb's opposition axis: the palm's long axis (wrist → middle knuckle) tilted palmward (degrees)
OPPOSITION_TILT_DEG = 25.0
#: the most the thumb's CMC turns about its bone beyond the swing (radians)
MAX_CONJUNCT = np.radians(60.0)


#: the landmark filter (:func:`smooth`): its reach in time (frames, a Gaussian's standard deviation) ...
SMOOTH_FRAMES = 4.0
#: ... and in pose: a finger whose joints differ by this much (hand sizes, root mean square) barely mixes
SMOOTH_RANGE = 0.1


def smooth(local: Array) -> Array:
    """Tracking jitter filtered out of palm-frame positions ``(T, 21, 3)`` (hand sizes), without lag and
    without blurring a change of pose: a bilateral filter in time, each finger of each frame the mean of the
    same finger in the frames around it, weighted by their distance in frames (:data:`SMOOTH_FRAMES`) and by
    how far that finger's joints are from its own (:data:`SMOOTH_RANGE`), so that a held pose is averaged
    over its neighbours while a finger that changes pose (or moves fast) mixes little across the change."""
    frames = local.shape[0]
    reach = int(np.ceil(3.0 * SMOOTH_FRAMES))
    if frames < 2 or reach < 1:
        return local
    fingers = local[:, FINGER_JOINTS]  # (T, 5, 4, 3)
    total = np.zeros_like(fingers)
    weight = np.zeros((frames, 5, 1, 1))
    index = np.arange(frames)
    for k in range(-reach, reach + 1):
        other = fingers[np.clip(index + k, 0, frames - 1)]
        inside = ((index + k >= 0) & (index + k < frames)).astype(np.float64)[:, None]
        distance = np.mean(np.sum((other - fingers) ** 2, axis=-1), axis=-1)  # (T, 5) mean squared offset
        w = inside * np.exp(-0.5 * (k / SMOOTH_FRAMES) ** 2 - 0.5 * distance / SMOOTH_RANGE**2)
        total += w[..., None, None] * other
        weight += w[..., None, None]
    out = local.copy()
    out[:, FINGER_JOINTS] = total / weight
    return out


def synthetic_rest(local: Array, side: str) -> tuple[Array, Array]:
    """The clip's rest hand: ``(rest_pos (21, 3), bend_axes (5, 3))`` from palm-frame positions
    ``(T, 21, 3)``.

    The wrist at the origin, the five finger roots at their median positions; each finger straight from its
    root with the median length of each of its bones: a long finger along its root's direction from the
    wrist in the palm plane, the thumb along :data:`THUMB_REST_DEG`; the bend axes by the §2.5 skeleton rule
    (:func:`service.rigs.annotate.skeleton_bend`).
    """
    rest = np.zeros((21, 3))
    rest[FINGER_ROOTS] = np.median(local[:, FINGER_ROOTS], axis=0)
    n_palm = palm_normal(rest, side)
    forward = _in_plane(rest[FINGER_ROOTS[0]], n_palm)  # towards the middle knuckle
    lateral = _in_plane(rest[FINGER_ROOTS[3]] - rest[FINGER_ROOTS[0]], n_palm)  # middle → index knuckle
    lateral = normalize(lateral - np.dot(lateral, forward) * forward)
    abduction, pitch = np.radians(THUMB_REST_DEG)
    for f in range(5):
        chain = FINGER_JOINTS[f]
        bones = local[:, chain[1:]] - local[:, chain[:-1]]  # (T, 3, 3)
        lengths = np.median(np.linalg.norm(bones, axis=-1), axis=0)  # (3,)
        if f == _THUMB:
            towards = np.cos(abduction) * forward + np.sin(abduction) * lateral
            direction = np.cos(pitch) * towards - np.sin(pitch) * n_palm
        else:
            direction = _in_plane(rest[chain[0]], n_palm)
        if not np.all(lengths > _MIN_BONE) or np.linalg.norm(direction) < 0.5:
            raise DegenerateHandError(f"the {FINGER_NAMES[f]} finger")
        rest[chain[1:]] = rest[chain[0]] + np.cumsum(lengths)[:, None] * direction
    bend = np.array([skeleton_bend(rest, n_palm, f) for f in range(5)])
    return rest, bend


def _in_plane(v: Array, n: Array) -> Array:
    """``v`` projected on the plane normal to unit ``n``, normalised."""
    return normalize(v - np.dot(v, n) * n)


def opposition_axis(model: HandModel) -> Array:
    """The thumb's opposition axis ``(3,)`` of a synthetic hand (:data:`OPPOSITION_TILT_DEG`)."""
    tilt = np.radians(OPPOSITION_TILT_DEG)
    n_palm = palm_normal(model.rest_pos, model.side)
    forward = _in_plane(model.rest_pos[FINGER_ROOTS[0]], n_palm)
    axis: Array = np.cos(tilt) * forward - np.sin(tilt) * n_palm
    return axis


def about_nearest(have: Array, want: Array, axis: Array, limit: float) -> Array:
    """The rotation ``(..., 3, 3)`` taking unit ``have`` to unit ``want`` (``(..., 3)`` each) about the axis
    nearest ``axis (3,)``: every rotation taking one to the other turns about an axis in the plane normal to
    ``want − have``, and this one about ``axis`` projected on it. It differs from the swing
    (:func:`service.geometry.baselines.swing`) by a turn about ``want``, clamped to ``±limit``: a bone that
    moves about ``axis`` turns about it exactly, others take what of that turn their motion carries."""
    turn = swing(have, want)
    w = want - have
    ww = np.sum(w * w, axis=-1, keepdims=True)
    k = normalize(axis - np.sum(axis * w, axis=-1, keepdims=True) / np.maximum(ww, 1e-300) * w)
    p0 = have - np.sum(have * k, axis=-1, keepdims=True) * k
    p1 = want - np.sum(want * k, axis=-1, keepdims=True) * k
    theta = np.arctan2(np.sum(k * np.cross(p0, p1), axis=-1), np.sum(p0 * p1, axis=-1))
    D = rotation_about(k, theta) @ np.swapaxes(turn, -1, -2)  # a turn about `want`
    sin = np.stack(
        [D[..., 2, 1] - D[..., 1, 2], D[..., 0, 2] - D[..., 2, 0], D[..., 1, 0] - D[..., 0, 1]], -1
    )
    phi = np.arctan2(0.5 * np.sum(sin * want, axis=-1), 0.5 * (np.trace(D, axis1=-2, axis2=-1) - 1.0))
    phi = np.where(ww[..., 0] < 1e-24, 0.0, np.clip(phi, -limit, limit))
    out: Array = rotation_about(want, phi) @ turn
    return out


def hand_local_from_positions(model: HandModel, local: Array) -> Array:
    """Hand-local rotations ``L (T, 21, 3, 3)`` that point each bone of ``model`` where the bone between the
    same joints of ``local (T, 21, 3)`` points.

    Per level root to tip, the swing from where the parent's rotation leaves the rest bone to the landmarks'
    bone (:func:`service.geometry.baselines.swing`: no twist about a bone beyond what its parents' swings
    carry), except at the thumb's CMC: there the rotation about the axis nearest the thumb's opposition axis
    (:func:`about_nearest`, :func:`opposition_axis`), so that the thumb turns about its bone as it opposes
    (the conjunct rotation of the trapeziometacarpal joint). A bone of zero length keeps its parent's
    rotation.
    """
    frames = local.shape[0]
    L = np.zeros((frames, 21, 3, 3))
    L[:] = np.eye(3)
    G = L.copy()  # global rotations, filled root to tip
    for j in range(3):
        h, c = FINGER_JOINTS[:, j], FINGER_JOINTS[:, j + 1]
        parent = G[:, HAND_PARENTS[h]]  # (T, 5, 3, 3)
        bone = local[:, c] - local[:, h]  # (T, 5, 3)
        length = np.linalg.norm(bone, axis=-1, keepdims=True)
        have = normalize(np.einsum("tfab,fb->tfa", parent, model.rest_offsets[c]))
        want = np.where(length > _MIN_BONE, bone / np.maximum(length, 1e-300), have)
        turn = swing(have, want)
        if j == 0:  # the thumb's CMC (its parent is the wrist)
            turn[:, _THUMB] = about_nearest(
                have[:, _THUMB], want[:, _THUMB], opposition_axis(model), MAX_CONJUNCT
            )
        G[:, h] = turn @ parent
        L[:, h] = np.swapaxes(parent, -1, -2) @ G[:, h]
    return L


def handedness_warning(local: Array, side: str) -> str | None:
    """A warning when the landmarks' geometry says the other hand: their fingers and thumb lie on the back
    side of the palm that ``side`` implies (``n`` = the dorsal palm normal of that side, §2.8) rather than
    in front of it. Measured over the clip: the mean offset along ``n`` of the long fingers' middle and end
    joints and of the thumb's joints beyond its CMC, from their roots, in hand sizes; a flat, open hand says
    nothing either way."""
    n = palm_normal(local, side)  # (T, 3) per frame
    joints = np.concatenate([FINGER_JOINTS[:4, 1:].reshape(-1), FINGER_JOINTS[4, 1:]])
    roots = np.concatenate([np.repeat(FINGER_JOINTS[:4, 0], 3), np.repeat(FINGER_JOINTS[4, 0], 3)])
    offsets = np.einsum("tjc,tc->tj", local[:, joints] - local[:, roots], n)
    evidence = float(np.mean(offsets))
    if evidence <= 0.05:
        return None
    other = "right" if side == "left" else "left"
    return (
        f"source_landmarks: side is {side!r}, but the landmarks look like a {other} hand (the fingers lie "
        f"on the back of the palm a {side} hand would have, by {evidence:.2f} hand sizes on average): check "
        f"'side' (a mirrored camera image swaps the hands)"
    )


def landmark_source(
    layout: str, side: str, fps: float, positions: Array, *, smoothing: bool = True
) -> LandmarkSource:
    """The synthetic source rig and motion of a landmark clip.

    ``positions``: ``(T, P, 3)`` float64 in the layout's order (:data:`LAYOUTS`), any units and placement; a
    frame that is NaN throughout is missing (tracking lost). Raises :class:`RetargetInputError` (422) naming
    the problem: an unknown layout or side, the wrong number of points, more than half the frames missing, a
    degenerate palm.
    """
    if layout not in LAYOUTS:
        raise RetargetInputError(f"source_landmarks.layout must be one of {list(LAYOUTS)}, got {layout!r}")
    if side not in ("left", "right"):
        raise RetargetInputError(f"source_landmarks.side must be 'left' or 'right', got {side!r}")
    if not np.isfinite(fps) or fps <= 0 or fps > MAX_FPS:
        raise RetargetInputError(f"source_landmarks.fps must be > 0 and at most {MAX_FPS:g}, got {fps!r}")
    points = POINTS[layout]
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[0] == 0 or pos.shape[1:] != (points, 3):
        raise RetargetInputError(
            f"source_landmarks.positions must be T frames of {points} points [x, y, z] for layout "
            f"{layout!r}; got shape {list(pos.shape)}"
        )
    finite: NDArray[np.bool_] = np.asarray(np.isfinite(pos).all(axis=(1, 2)))
    missing = ~finite
    frames = pos.shape[0]
    if 2 * int(np.sum(missing)) > frames:
        raise RetargetInputError(
            f"source_landmarks: {int(np.sum(missing))} of {frames} frames have no landmarks (null); at most "
            "half may be missing: trim the clip to where the hand is tracked"
        )
    hand = pos[:, LAYOUTS[layout]][finite]  # (V, 21, 3) the valid frames in hand order
    F, sigma, degenerate = palm_frames(hand)
    if np.any(degenerate):
        bad = int(np.flatnonzero(finite)[int(np.argmax(degenerate))])
        raise RetargetInputError(
            f"source_landmarks.positions[{bad}]: the wrist and the index, middle and pinky knuckles span no "
            "palm (they coincide or lie on a line); send null for a frame without tracking"
        )
    valid_local = np.einsum("tjc,tcd->tjd", hand - hand[:, :1], F) / sigma[:, None, None]
    local = np.full((frames, 21, 3), np.nan)
    local[finite] = valid_local
    local = _bridge(local, missing)
    if smoothing:
        local = smooth(local)
    try:
        rest, bend = synthetic_rest(valid_local, side)
        model = HandModel.build(rest, bend, side)
    except DegenerateHandError as exc:
        raise RetargetInputError(
            f"source_landmarks: cannot build a hand from the landmarks ({exc}: its bones have no length)"
        ) from None
    L = hand_local_from_positions(model, local)
    rotations = matrix_to_quat(np.ascontiguousarray(np.swapaxes(L[:, ROTATED], 0, 1)))  # (15, T, 4)
    motion = Motion(fps=float(fps), rotations={NODE_NAMES[h]: rotations[i] for i, h in enumerate(ROTATED)})
    warnings: list[str] = []
    if np.any(missing):
        lost = np.flatnonzero(missing)
        warnings.append(
            f"source_landmarks: {len(lost)} frame(s) without landmarks (null), bridged from their "
            f"neighbours: {_frame_list(lost)}"
        )
    wrong_side = handedness_warning(valid_local, side)
    if wrong_side is not None:
        warnings.append(wrong_side)
    return LandmarkSource(synthetic_rig(model), motion, warnings)


def synthetic_rig(model: HandModel) -> Rig:
    """A 21-node rig (node h = hand joint h, parents as the hand's, rest rotations the identity, world rest
    the rest positions) with ``model`` as its one hand."""
    world = np.zeros((21, 4, 4))
    world[:] = np.eye(4)
    world[:, :3, 3] = model.rest_pos
    rest_rotation = np.zeros((21, 4))
    rest_rotation[:, 3] = 1.0
    tree = NodeTree(
        names=NODE_NAMES,
        parents=HAND_PARENTS.astype(np.int64),
        rest_rotation=rest_rotation,
        world_rest=world,
    )
    nodes = HandNodes(np.arange(21, dtype=np.int64))
    return Rig(tree, {model.side: RigHand(model, nodes)})
