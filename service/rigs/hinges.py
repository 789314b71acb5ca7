"""Estimates of each finger's hinge (bend) axis b, and the rule that picks one (method-spec §2.1, §2.2, §2.5).

The §2.2 ray fan reads b off the finger's cross-section. A rig often says more directly how its fingers
bend, and this module collects that evidence:

* :func:`mesh_estimates` — the §2.2 answer (:func:`service.rigs.annotate.annotate_positions`), with a
  confidence from its diagnostics;
* :func:`orientation_estimates` — the rig's own joint orientation: rigs authored for animation put one
  local axis of every finger joint along the bone and another on the hinge (Blender/glTF exports: Y along
  the bone; 3ds Max Biped: X along the bone, Z the hinge);
* :func:`animation_estimates` — a stored animation's rotations of the hinge joints (§2.5 item 2): the
  principal axis of their rest-relative rotation vectors;
* :func:`curl_estimates` — the plane the finger curls in at rest (§2.5 item 3's curled case), weak for
  straight fingers.

Every estimate is expressed the same way: unit, orthogonal to the DIP/IP twist t (§2.2 step 2, where the
mesh annotates) and signed so that s = t × b is dorsal (§2.1, §2.5 item 1: the reference from
:func:`service.rigs.annotate.dorsal_reference`). Only the direction of b about t therefore differs between
estimates, which is what :func:`choose_hinge` compares and what docs/rigs.md reports.

The choice (:func:`choose_hinge`, per finger; measured by ``bench/hinges.py``, figures and the rule in
docs/rigs.md "Hinge axes"): the animation estimate when it is confident; else the orientation estimate when
the rig's joint orientation is consistent over the hand and within :data:`ORIENT_MAX_DEVIATION_DEG` of the
mesh; else the curl plane when it is confident, the mesh is less so and the two are within
:data:`CURL_MAX_DEVIATION_DEG`; else the mesh (the skeleton rule where the mesh failed). Where the chosen
estimate and the mesh agree within :data:`AGREE_DEG` their confidence-weighted mean is taken.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

SOURCES = ("animation", "orientation", "curl", "mesh", "skeleton")
"""Every estimate's ``source`` label, in the order :func:`choose_hinge` prefers them (the curl plane only
over a less confident mesh answer)."""

LONG_HINGE_JOINTS = (1, 2)  # PIP, DIP: single-axis joints of the long fingers (the MCP also abducts)
THUMB_HINGE_JOINTS = (2,)  # IP (joint 0 is the CMC, a saddle joint; the MCP's axis may differ from the IP's)
BONE_AXIS_MIN_COS = math.cos(math.radians(15.0))  # a local axis this close to every bone is "along the bone"
ORIENT_SAME_DEG = 2.0  # every finger joint's rest rotation within this of one another: not oriented
ORIENT_SPREAD_FULL_DEG = 5.0  # the hinge axis of a finger's joints within this of their mean: confidence 1
ORIENT_SPREAD_ZERO_DEG = 12.0  # ... beyond this: 0
# an orientation estimate farther than this from the mesh is not used (the other axis across the bone is 90°
# from the hinge: halfway)
ORIENT_MAX_DEVIATION_DEG = 45.0
ANIM_MIN_ANGLE_DEG = 5.0  # rotations smaller than this carry no axis
ANIM_MIN_SAMPLES = 3
ANIM_SHARE_ZERO = 0.80  # share of the rotation "energy" along the principal axis: confidence 0 at this
ANIM_SHARE_FULL = 0.95  # ... 1 at this
ANIM_SWING_ZERO_DEG = 5.0  # range of the rotation angle about the axis over the keys: confidence 0 ...
ANIM_SWING_FULL_DEG = 20.0  # ... and 1 (a constant offset from the rest pose is not a hinge)
CURL_ZERO_DEG = 8.0  # total rest curl (first bone → last bone) giving confidence 0 ...
CURL_FULL_DEG = 30.0  # ... and 1
AGREE_DEG = 3.0  # estimates this close are averaged (weighted by confidence)
MIN_CONFIDENCE = 0.5  # below this an animation / orientation / curl estimate is not used
CURL_MAX_DEVIATION_DEG = 20.0  # the curl plane replaces a less confident mesh answer only this close to it


def _unit(v: F64) -> F64:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    out: F64 = v / np.where(n > 0, n, 1.0)
    return out


def _clip01(x: float) -> float:
    return float(min(1.0, max(0.0, x)))


def _ramp(x: float, zero: float, full: float) -> float:
    """0 at ``zero``, 1 at ``full``, linear between (either order)."""
    return _clip01((x - zero) / (full - zero))


def angle_deg(a: F64, b: F64) -> float:
    """Angle between two vectors in degrees, 0–180 (signed axes: b and −b are 180° apart)."""
    c = float(np.dot(_unit(a), _unit(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def dip_twist(rest_pos: F64, finger: int) -> F64:
    """The twist axis t at finger ``finger``'s DIP/IP (§2.2 step 2): unit(tip − DIP)."""
    x = rest_pos[1 + 4 * finger : 5 + 4 * finger]
    return _unit(x[3] - x[2])


def bone_twists(rest_pos: F64, finger: int) -> F64:
    """``(3, 3)`` the twist axes of the finger's three rotated joints (§2.2 step 10: child − joint)."""
    x = rest_pos[1 + 4 * finger : 5 + 4 * finger]
    return _unit(np.diff(x, axis=0))


def canonical_axis(axis: F64, t: F64, ref: F64) -> F64 | None:
    """``axis`` orthogonalised against the twist ``t`` and signed so that s = t × b · ``ref`` ≥ 0 (§2.1, §2.5
    item 1); None when ``axis`` is (nearly) along ``t``."""
    b = axis - float(np.dot(axis, t)) * t
    n = float(np.linalg.norm(b))
    if n < 1e-6:
        return None
    b = b / n
    if float(np.dot(np.cross(t, b), ref)) < 0:
        b = -b
    return b


@dataclass(frozen=True)
class HingeEstimate:
    """One estimate of one finger's bend axis.

    ``axis``: ``(3,)`` unit, ⊥ the DIP/IP twist, s = t × b dorsal (:func:`canonical_axis`), or None when this
    source has no answer for the finger; ``confidence`` in [0, 1]; ``detail``: JSON-able evidence (the local
    axis used, spreads, sample counts, ...).
    """

    source: str
    axis: F64 | None
    confidence: float
    detail: dict[str, Any] = field(default_factory=dict)

    @property
    def usable(self) -> bool:
        return self.axis is not None and self.confidence > 0.0


# ------------------------------------------------------------------------------------------------- (a) mesh
def mesh_confidence(diag: Any) -> float:
    """Confidence of a §2.2 answer from its diagnostics (:class:`~service.rigs.annotate.FingerDiagnostics`).

    1 for a clear caliper answer (width/thickness ≥ 1.3, normal score ≥ 0.95); it falls with the section's
    roundness and the normal score; 0.3 for a prior-centred window (§2.2 step 7 with the §2.5 rule as the
    preset); 0.1 for the skeleton rule itself.
    """
    mode = getattr(diag, "mode", "mesh")
    if mode == "skeleton":
        return 0.1
    if getattr(diag, "window", None) == "prior":
        return 0.3
    ratio = getattr(diag, "width_ratio", None)
    score = getattr(diag, "score", None)
    c = 1.0
    if ratio is not None:
        c *= 0.3 + 0.7 * _ramp(float(ratio), 1.06, 1.3)
    if score is not None:
        c *= 0.5 + 0.5 * _ramp(float(score), 0.8, 0.95)
    return c


def mesh_estimates(bend: F64, diagnostics: Sequence[Any], rest_pos: F64, refs: F64) -> list[HingeEstimate]:
    """(a) The §2.2 ray-fan bend axes ``bend (5, 3)`` (today's annotation) as estimates.

    ``refs (5, 3)``: the dorsal references (§2.5 item 1). A finger the skeleton rule answered gets source
    ``"skeleton"``.
    """
    out = []
    for f in range(5):
        d = diagnostics[f] if f < len(diagnostics) else None
        mode = getattr(d, "mode", "mesh")
        axis = canonical_axis(np.asarray(bend[f], dtype=np.float64), dip_twist(rest_pos, f), refs[f])
        detail: dict[str, Any] = {"mode": mode}
        if getattr(d, "window", None) is not None:
            detail["window"] = d.window  # type: ignore[union-attr]
        source = "skeleton" if mode == "skeleton" else "mesh"
        out.append(HingeEstimate(source, axis, mesh_confidence(d), detail))
    return out


# ------------------------------------------------------------------------------------------ (b) orientation
def _orthonormal(m: F64) -> F64:
    """The rotation nearest ``m (..., 3, 3)`` (scale and shear of a world rest matrix removed)."""
    u, _s, vt = np.linalg.svd(m)
    r: F64 = u @ vt
    return r


def orientation_estimates(rotations: F64, rest_pos: F64, refs: F64, prior: F64) -> list[HingeEstimate]:
    """(b) The hinge from the rig's joint orientation.

    ``rotations (5, 3, 3, 3)``: the world rest rotation of each finger's three rotated joints (columns: the
    joint's local x, y, z axes in the world; scale is removed here). ``prior (5, 3)``: the mesh bend axes,
    used only to tell the hinge from the other axis across the bone (they are 90° apart).

    No estimate when every finger joint has the same rest rotation (within :data:`ORIENT_SAME_DEG`): a rig
    with world-aligned (or otherwise unoriented) joints, whose axes can line up with a T-posed hand's bones
    by accident. Then per group (the four long fingers together; the thumb alone, which rigs often roll
    differently):

    1. the *bone axis*: the local axis index whose direction is within 15° of the bone at every joint of
       the group (:data:`BONE_AXIS_MIN_COS`; at the DIP/IP, of its own bone or the one before it, for
       rigs without tip joints whose leaf joints follow their parent's bone). Without one the rig does
       not orient its joints along the bones and there is no estimate;
    2. of the two other local axes (both ⊥ the bone), the one nearest the prior on average is the hinge;
    3. per finger, b = the mean of that axis over the finger's joints (signs as in the file), its *spread*
       the largest angle of a joint's axis from the mean: a hinge chain has one axis, the axis across the
       other way turns with the rest curl;
    4. one authoring convention for the hand: the same local axis with the same sign (once s is made
       dorsal) at the four long fingers, and for the thumb the long fingers' axis letter.

    Confidence, the same for the four long fingers: 1 when every long finger's spread is ≤ 5°, 0 when one
    is ≥ 12° or the signs differ (three joints per finger are little evidence on their own: a randomly
    rolled joint chain lines up within 5° now and then); the thumb's is the smaller of its own and the long
    fingers', 0 when its hinge is another local axis than theirs. Detail: the local axis (e.g. ``"-z"``),
    spread, deviation from the prior, the reason for a 0.
    """
    rot = _orthonormal(np.asarray(rotations, dtype=np.float64))
    out: list[HingeEstimate | None] = [None] * 5
    flat = rot.reshape(-1, 3, 3)
    rel = np.einsum("kji,jl->kil", flat, flat[0])  # R_kᵀ R_0
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    if float(np.degrees(np.arccos(cos)).max()) < ORIENT_SAME_DEG:
        why = {"reason": "the joints are not oriented (one rest rotation for all)"}
        return [HingeEstimate("orientation", None, 0.0, dict(why)) for _ in range(5)]
    long_hinge, long_conf = -1, 0.0
    for group in ((0, 1, 2, 3), (4,)):
        tw = {f: bone_twists(rest_pos, f) for f in group}
        # the DIP/IP may be a leaf joint oriented along its parent's bone (no tip joint): either bone counts
        along = np.array(
            [
                min(
                    max(
                        abs(float(rot[f, j, :, a] @ tw[f][j])),
                        abs(float(rot[f, j, :, a] @ tw[f][1])) if j == 2 else 0,
                    )
                    for f in group
                    for j in range(3)
                )
                for a in range(3)
            ]
        )
        bone = int(np.argmax(along))
        if along[bone] < BONE_AXIS_MIN_COS:
            for f in group:
                out[f] = HingeEstimate("orientation", None, 0.0, {"reason": "no local axis along the bones"})
            continue
        others = [a for a in range(3) if a != bone]
        cand: dict[int, dict[int, tuple[F64, float, float]]] = {}
        for a in others:
            cand[a] = {}
            for f in group:
                c = rot[f, :, :, a]  # (3 joints, 3) world directions of local axis a
                m = _unit(c.sum(axis=0))
                spread = max(angle_deg(cj, m) for cj in c)
                dev = angle_deg(m - float(m @ dip_twist(rest_pos, f)) * dip_twist(rest_pos, f), prior[f])
                cand[a][f] = (m, spread, min(dev, 180.0 - dev))
        hinge = min(others, key=lambda a: float(np.mean([cand[a][f][2] for f in group])))
        signs = {}
        for f in group:
            m = cand[hinge][f][0]
            t = dip_twist(rest_pos, f)
            signs[f] = 1 if float(np.dot(np.cross(t, m), refs[f])) >= 0 else -1
        own = {f: _ramp(cand[hinge][f][1], ORIENT_SPREAD_ZERO_DEG, ORIENT_SPREAD_FULL_DEG) for f in group}
        reason = None
        if len(group) > 1:
            # one authoring convention for the whole hand: every long finger consistent, one sign
            group_conf = min(own.values())
            if len(set(signs.values())) > 1:
                group_conf, reason = 0.0, "the long fingers' local hinge axes differ in sign"
            elif group_conf < 1.0:
                reason = "a long finger's hinge axis turns along the finger" if group_conf == 0.0 else None
            long_hinge, long_conf = hinge, group_conf
        else:
            group_conf = min(own[group[0]], long_conf)
            if hinge != long_hinge:
                group_conf = 0.0
                reason = (
                    "not the long fingers' hinge axis" if long_hinge >= 0 else "no long-finger hinge axis"
                )
            elif long_conf == 0.0:
                reason = "the long fingers' orientation is not consistent"
        for f in group:
            m, spread, dev = cand[hinge][f]
            axis = canonical_axis(m, dip_twist(rest_pos, f), refs[f])
            detail: dict[str, Any] = {
                "local_axis": ("+" if signs[f] > 0 else "-") + "xyz"[hinge],
                "bone_axis": "xyz"[bone],
                "spread_deg": round(spread, 2),
                "prior_deg": round(dev, 2),
            }
            if reason is not None:
                detail["reason"] = reason
            out[f] = HingeEstimate("orientation", axis, group_conf, detail)
    return [e for e in out if e is not None]


def joint_rotations(world_rest: F64, mapping: Any) -> F64:
    """``(5, 3, 3, 3)`` world rest rotations (scale removed) of each finger's three rotated joints."""
    w = np.asarray(world_rest, dtype=np.float64)
    idx = np.array([list(fm.joints) for fm in mapping.fingers], dtype=np.int64)
    idx = np.where(idx >= 0, idx, int(mapping.wrist))  # virtual joints and absent fingers: the wrist's
    return _orthonormal(w[idx, :3, :3])


# -------------------------------------------------------------------------------------------- (c) animation
def principal_axis(rotvecs: F64, min_angle_deg: float = ANIM_MIN_ANGLE_DEG) -> tuple[F64 | None, float, int]:
    """The dominant axis of rotation vectors ``(K, 3)`` (axis × angle, radians).

    The principal eigenvector of Σ v vᵀ over the vectors longer than ``min_angle_deg`` (so larger rotations
    weigh more, as angle²), signed like the majority of them; with the *share* λ₁ / Σλ (1 for rotations about
    one axis) and the number of vectors used. ``(None, 0, n)`` when fewer than 2 remain.
    """
    v = np.asarray(rotvecs, dtype=np.float64).reshape(-1, 3)
    v = v[np.linalg.norm(v, axis=1) > math.radians(min_angle_deg)]
    if len(v) < 2:
        return None, 0.0, len(v)
    w, vec = np.linalg.eigh(v.T @ v)
    axis = vec[:, -1]
    if float(np.sum(v @ axis)) < 0:
        axis = -axis
    share = float(w[-1] / max(float(w.sum()), 1e-300))
    return axis, share, len(v)


def rest_relative_rotvecs(rest_rotation: F64, world_rotation: F64, local: F64) -> F64:
    """World rotation vectors ``(K, 3)`` of a joint's node-local rotations ``local (K, 4)`` xyzw relative to
    its rest ``rest_rotation (4,)`` xyzw: the axis of r⁻¹ q in the joint's frame, turned into the world by its
    rest rotation ``world_rotation (3, 3)`` (the hand-local rotation L of §2.7, for the parent at rest)."""
    from service.geometry.quat import quat_conj, quat_mul, quat_to_axis_angle

    d = quat_mul(quat_conj(np.asarray(rest_rotation, dtype=np.float64)), np.asarray(local, dtype=np.float64))
    out: F64 = quat_to_axis_angle(d) @ np.asarray(world_rotation, dtype=np.float64).T
    return out


def hinge_joints(finger: int) -> tuple[int, ...]:
    """Which of the finger's three rotated joints are hinges (fitted by :func:`animation_estimates`)."""
    return THUMB_HINGE_JOINTS if finger == 4 else LONG_HINGE_JOINTS


def animation_rotvecs(scene: Any, mapping: Any, names: Sequence[str] | None = None) -> list[list[F64]]:
    """Per finger and hinge joint (:func:`hinge_joints`), the world rotation vectors ``(K, 3)`` of the joint's
    keys in every animation of ``scene.animations`` (``names``: only those animations)."""
    anims = getattr(scene, "animations", {}) or {}
    world = joint_rotations(scene.world_rest, mapping)
    rest = np.asarray(scene.rest_rotation, dtype=np.float64)
    out: list[list[F64]] = []
    for f, fm in enumerate(mapping.fingers):
        per_joint: list[F64] = []
        for j in hinge_joints(f):
            node = fm.joints[j]
            vs = [np.zeros((0, 3))]
            for name, anim in anims.items():
                if names is not None and name not in names:
                    continue
                tr = anim.rotations.get(node)
                if tr is not None and len(tr.values):
                    vs.append(rest_relative_rotvecs(rest[node], world[f, j], np.asarray(tr.values)))
            per_joint.append(np.concatenate(vs))
        out.append(per_joint)
    return out


def animation_estimates(rotvecs: Sequence[Sequence[F64]], rest_pos: F64, refs: F64) -> list[HingeEstimate]:
    """(c) The hinge from stored motion (§2.5 item 2, without its std < 1e-4 requirement): per finger the
    :func:`principal_axis` of its hinge joints' rotation vectors ``rotvecs[f][joint] (K, 3)`` (world) pooled.

    Confidence: the share of rotation along the axis, 0 at :data:`ANIM_SHARE_ZERO`, 1 at
    :data:`ANIM_SHARE_FULL`, times min(1, n / 5) for n rotations > 5°, times the *swing* (the largest range,
    over the hinge joints, of a joint's angle about the axis across its keys) from 0 at 5° to 1 at 20°, so
    that a pose held still (an animation authored on another rest, say) is not taken for a hinge; none below
    3 rotations.
    """
    out = []
    for f in range(5):
        joints = list(rotvecs[f]) if f < len(rotvecs) else []
        v = np.concatenate(
            [np.zeros((0, 3)), *[np.asarray(x, dtype=np.float64).reshape(-1, 3) for x in joints]]
        )
        axis, share, n = principal_axis(v)
        if axis is None or n < ANIM_MIN_SAMPLES:
            out.append(HingeEstimate("animation", None, 0.0, {"rotations": n}))
            continue
        t = dip_twist(rest_pos, f)
        b = canonical_axis(axis, t, refs[f])
        twist = 90.0 - angle_deg(axis, t) if b is not None else 90.0
        swing = 0.0
        for x in joints:
            if len(x):
                along = np.degrees(np.asarray(x, dtype=np.float64).reshape(-1, 3) @ axis)
                swing = max(swing, float(along.max() - along.min()))
        conf = (
            _ramp(share, ANIM_SHARE_ZERO, ANIM_SHARE_FULL)
            * min(1.0, n / 5.0)
            * _ramp(swing, ANIM_SWING_ZERO_DEG, ANIM_SWING_FULL_DEG)
        )
        detail = {
            "rotations": n,
            "share": round(share, 4),
            "swing_deg": round(swing, 2),
            "twist_deg": round(abs(twist), 2),
        }
        out.append(HingeEstimate("animation", b, conf if b is not None else 0.0, detail))
    return out


# ------------------------------------------------------------------------------------------------- (d) curl
def curl_estimates(rest_pos: F64, refs: F64) -> list[HingeEstimate]:
    """(d) The normal of the plane the finger curls in at rest (§2.5 item 3, curled case).

    With the bone directions t₀, t₁, t₂ (MCP → PIP → DIP → tip), the joint normals n₁ = t₀ × t₁ and
    n₂ = t₁ × t₂ (length sin of each joint's bend) are summed with n₂ signed like n₁; a planar chain gives
    its hinge exactly. Confidence: the total curl (angle t₀ → t₂) from 0 at :data:`CURL_ZERO_DEG` to 1 at
    :data:`CURL_FULL_DEG`, times the planarity (1 − angle(n₁, ±n₂) / 30° when both joints bend > 5°).
    Weak by nature: a straight finger defines no plane.
    """
    out = []
    for f in range(5):
        t = bone_twists(rest_pos, f)
        n1 = np.cross(t[0], t[1])
        n2 = np.cross(t[1], t[2])
        if float(np.dot(n1, n2)) < 0:
            n2 = -n2
        total = angle_deg(t[0], t[2])
        planar = 1.0
        b1 = math.degrees(math.asin(min(1.0, float(np.linalg.norm(n1)))))
        b2 = math.degrees(math.asin(min(1.0, float(np.linalg.norm(n2)))))
        if b1 > 5.0 and b2 > 5.0:
            planar = _clip01(1.0 - angle_deg(n1, n2) / 30.0)
        s = n1 + n2
        axis = canonical_axis(s, dip_twist(rest_pos, f), refs[f]) if np.linalg.norm(s) > 1e-9 else None
        conf = _ramp(total, CURL_ZERO_DEG, CURL_FULL_DEG) * planar if axis is not None else 0.0
        detail = {"curl_deg": round(total, 2), "planarity": round(planar, 3)}
        out.append(HingeEstimate("curl", axis, conf, detail))
    return out


# ----------------------------------------------------------------------------------------------- evidence
@dataclass
class HingeEvidence:
    """What a scene says about its fingers' hinges beyond the mesh: per finger the world rest rotations of
    the three rotated joints ``rotations (5, 3, 3, 3)`` and the stored motion's rotation vectors of its hinge
    joints ``motion[f][joint] (K, 3)`` (K = 0 where nothing animates it; None without animations)."""

    rotations: F64 | None = None
    motion: list[list[F64]] | None = None

    @classmethod
    def from_scene(cls, scene: Any, mapping: Any) -> HingeEvidence:
        rotations = joint_rotations(scene.world_rest, mapping)
        motion = animation_rotvecs(scene, mapping) if getattr(scene, "animations", None) else None
        return cls(rotations, motion)


def hinge_evidence(scene: Any, mapping: Any) -> HingeEvidence:
    """The :class:`HingeEvidence` of one hand of ``scene``, for ``annotate_positions(evidence=...)``."""
    return HingeEvidence.from_scene(scene, mapping)


def all_estimates(
    rest_pos: F64,
    refs: F64,
    bend: F64,
    diagnostics: Sequence[Any],
    evidence: HingeEvidence | None,
) -> list[dict[str, HingeEstimate]]:
    """Per finger, every estimate by source (mesh or skeleton, orientation, animation, curl)."""
    mesh = mesh_estimates(bend, diagnostics, rest_pos, refs)
    prior = np.array([m.axis if m.axis is not None else bend[f] for f, m in enumerate(mesh)])
    curl = curl_estimates(rest_pos, refs)
    orient = (
        orientation_estimates(evidence.rotations, rest_pos, refs, prior)
        if evidence is not None and evidence.rotations is not None
        else None
    )
    anim = (
        animation_estimates(evidence.motion, rest_pos, refs)
        if evidence is not None and evidence.motion is not None
        else None
    )
    out = []
    for f in range(5):
        d = {mesh[f].source: mesh[f], "curl": curl[f]}
        if orient is not None:
            d["orientation"] = orient[f]
        if anim is not None:
            d["animation"] = anim[f]
        out.append(d)
    return out


# ------------------------------------------------------------------------------------------------- choice
@dataclass(frozen=True)
class HingeChoice:
    """The chosen bend axis of one finger, where it came from and how the estimates compared."""

    axis: F64
    source: str  # a SOURCES label, or "a+b" for a confidence-weighted mean of agreeing estimates
    estimates: dict[str, HingeEstimate]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: the source and, per estimate, its angle to the choice and its confidence."""
        est = {}
        for k, e in sorted(self.estimates.items()):
            est[k] = {
                "angle_deg": None if e.axis is None else round(angle_deg(e.axis, self.axis), 2),
                "confidence": round(float(e.confidence), 3),
                **e.detail,
            }
        return {"source": self.source, "estimates": est}


def choose_hinge(estimates: dict[str, HingeEstimate]) -> HingeChoice:
    """The rule (docs/rigs.md, "Hinge axes") for one finger's estimates by source (:func:`all_estimates`):

    1. ``animation`` when its confidence ≥ :data:`MIN_CONFIDENCE` (the rig's own motion, §2.5 item 2);
    2. else ``orientation`` when its confidence ≥ :data:`MIN_CONFIDENCE` and it lies within
       :data:`ORIENT_MAX_DEVIATION_DEG` of the mesh estimate (the bound against a mis-read axis);
    3. else ``curl`` when its confidence ≥ :data:`MIN_CONFIDENCE`, above the mesh's, and it lies within
       :data:`CURL_MAX_DEVIATION_DEG` of the mesh estimate (§2.5 item 3's curled case confirming a weak
       section);
    4. else the mesh (§2.2; ``skeleton`` where the mesh failed, §2.5 item 3).

    When the chosen estimate and the mesh agree within :data:`AGREE_DEG`, their confidence-weighted mean is
    used (source ``"orientation+mesh"``, say).
    """
    base = estimates.get("mesh") or estimates["skeleton"]
    assert base.axis is not None
    chosen = base
    anim = estimates.get("animation")
    orient = estimates.get("orientation")
    curl = estimates.get("curl")
    if anim is not None and anim.axis is not None and anim.confidence >= MIN_CONFIDENCE:
        chosen = anim
    elif (
        orient is not None
        and orient.axis is not None
        and orient.confidence >= MIN_CONFIDENCE
        and angle_deg(orient.axis, base.axis) <= ORIENT_MAX_DEVIATION_DEG
    ):
        chosen = orient
    elif (
        curl is not None
        and curl.axis is not None
        and curl.confidence >= MIN_CONFIDENCE
        and base.confidence < curl.confidence
        and angle_deg(curl.axis, base.axis) <= CURL_MAX_DEVIATION_DEG
    ):
        chosen = curl
    assert chosen.axis is not None
    if chosen is not base and angle_deg(chosen.axis, base.axis) <= AGREE_DEG:
        w1, w2 = max(chosen.confidence, 1e-6), max(base.confidence, 1e-6)
        axis = _unit(w1 * chosen.axis + w2 * base.axis)
        return HingeChoice(axis, f"{chosen.source}+{base.source}", estimates)
    return HingeChoice(np.asarray(chosen.axis, dtype=np.float64).copy(), chosen.source, estimates)
