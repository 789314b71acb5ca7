"""Rig registration: uploaded bytes → :class:`RigRecord` (what the store keeps; method-spec §12 step 1).

``read_rig`` → :func:`~service.rigs.handfind.find_hands` → tips (joint | mesh | extrapolated) →
:func:`~service.rigs.annotate.annotate_positions` (§2.2 ray fan, §2.5 skeleton rule) →
:class:`~service.geometry.hand.HandModel` per hand → the static network input in the canonical wrist frame
(§10.2, :func:`~service.geometry.canonical.static_input`) → a versioned, JSON-serialisable record that also
keeps the node tree (names, parents, rest TRS, world rest matrices) so motions can be converted later
without re-reading the file.

Everything in the record is in the rig's own units and rest world frame (file axes), except ``shape`` and
``static_input``, which are dimensionless and canonical (right-hand equivalent for left hands).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from service.rigs.annotate import (
    FINGER_NAMES,
    FingerDiagnostics,
    SkinSoup,
    annotate_positions,
    finger_meshes,
    splay_rotation,
    synthesise_tips,
)
from service.rigs.errors import HandNotFoundError
from service.rigs.handfind import HandMapping, find_hands
from service.rigs.limits import DEFAULT_LIMITS, ReadLimits
from service.rigs.partial import complete_positions
from service.rigs.scene import Pivots

F64 = NDArray[np.float64]

SCHEMA_VERSION = 1
"""Bump when a field changes meaning; :meth:`RigRecord.from_json` refuses other versions."""


def _arr(x: Any) -> F64:
    return np.asarray(x, dtype=np.float64)


def _round(a: F64, digits: int = 12) -> Any:
    return np.round(np.asarray(a, dtype=np.float64), digits).tolist()


@dataclass
class NodeTree:
    """The rig's nodes: ``names (N,)``, ``parents (N,)`` (−1 roots), node-local rest ``translation (N, 3)``,
    ``rotation (N, 4) xyzw``, ``scale (N, 3)`` and ``world (N, 4, 4)`` rest matrices (file units/axes).

    ``pivots``: where the FBX converter's pivot nodes were collapsed (``service.rigs.pivots``), what each node
    absorbed, so that rotations can be given and answered on the uploaded file's own nodes; ``None`` when
    nothing was. Stored only then (``"pivots"``: its ``translation``, ``rotation``, ``scale``), so other rigs'
    records are unchanged; a record stored before it existed reads as ``None``, as does a record of a rig that
    had nothing to collapse (``SCHEMA_VERSION`` stays: the field is optional and no field changed meaning).
    """

    names: list[str]
    parents: list[int]
    translation: F64
    rotation: F64
    scale: F64
    world: F64
    pivots: Pivots | None = None

    def index(self, name: str) -> int:
        return self.names.index(name)

    def to_dict(self) -> dict[str, Any]:
        return {
            "names": list(self.names),
            "parents": list(self.parents),
            "translation": _round(self.translation),
            "rotation": _round(self.rotation),
            "scale": _round(self.scale),
            "world": _round(self.world),
            **({} if self.pivots is None else {"pivots": _pivots_dict(self.pivots)}),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> NodeTree:
        n = len(d["names"])
        p = d.get("pivots")
        return cls(
            list(d["names"]),
            [int(p) for p in d["parents"]],
            _arr(d["translation"]).reshape(n, 3),
            _arr(d["rotation"]).reshape(n, 4),
            _arr(d["scale"]).reshape(n, 3),
            _arr(d["world"]).reshape(n, 4, 4),
            None
            if p is None
            else Pivots(
                _arr(p["translation"]).reshape(n, 3),
                _arr(p["rotation"]).reshape(n, 4),
                _arr(p["scale"]).reshape(n, 3),
            ),
        )


def _pivots_dict(p: Pivots) -> dict[str, Any]:
    return {"translation": _round(p.translation), "rotation": _round(p.rotation), "scale": _round(p.scale)}


@dataclass
class FingerRecord:
    """One finger: node names of its 3 rotated joints, tip, metacarpal; how its tip and frame were found.

    ``absent``: the hand lacks it (joints and tip None, ``tip_source`` ``"absent"``): a rest chain stands in
    (:mod:`service.rigs.partial`), never rotated. A None joint of a present finger is virtual (it closes a
    chain left with two joints by a zero-length bone, at ``rest_pos``, never rotated). ``merged``: nodes of
    zero-length bones merged into the next joint, kept at rest in answers. Both stored only when set.
    """

    name: str
    joints: list[str | None]
    tip: str | None
    metacarpal: str | None
    tip_source: str  # "joint" | "mesh" | "extrapolated" | "absent"
    annotation: dict[str, Any]  # FingerDiagnostics.to_dict()
    absent: bool = False
    merged: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "joints": list(self.joints),
            "tip": self.tip,
            "metacarpal": self.metacarpal,
            "tip_source": self.tip_source,
            "annotation": dict(self.annotation),
            **({"absent": True} if self.absent else {}),
            **({"merged": list(self.merged)} if self.merged else {}),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FingerRecord:
        return cls(
            d["name"],
            list(d["joints"]),
            d["tip"],
            d["metacarpal"],
            d["tip_source"],
            dict(d["annotation"]),
            bool(d.get("absent", False)),
            list(d.get("merged", [])),
        )


@dataclass
class HandRecord:
    """One registered hand. Arrays: ``rest_pos (21, 3)`` hand order (rig units, rest world frame),
    ``bend_axes (5, 3)`` (in use), ``bend_axes_auto (5, 3)`` (before overrides), ``tbs_frames (5, 4, 3, 3)``
    columns (t, b, s), ``shape (63,)`` canonical offsets ÷ σ, ``static_input (243,)`` (§5.1, §10.2)."""

    side: str
    wrist: str
    fingers: list[FingerRecord]
    rest_pos: F64
    bend_axes: F64
    bend_axes_auto: F64
    tbs_frames: F64
    hand_size: float
    shape: F64
    static_input: F64
    annotation: str  # "mesh" | "skeleton" | "mixed" | "override"
    flat: bool
    convention: str
    name_side: str | None
    geometric_side: str | None
    side_confidence: float
    notes: list[str] = field(default_factory=list)
    diagnostics: dict[str, Any] = field(default_factory=dict)  # hand-level summary of the annotation

    @property
    def tip_source(self) -> list[str]:
        return [f.tip_source for f in self.fingers]

    @property
    def absent(self) -> list[str]:
        """Names of the fingers this hand lacks (stand-ins in ``rest_pos``)."""
        return [f.name for f in self.fingers if f.absent]

    def joint_names(self) -> list[str | None]:
        """``(21,)`` node names in hand order (None for a synthesised tip, a virtual joint and every joint
        of an absent finger)."""
        out: list[str | None] = [self.wrist]
        for f in self.fingers:
            out.extend([*f.joints, f.tip])
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "side": self.side,
            "wrist": self.wrist,
            "fingers": [f.to_dict() for f in self.fingers],
            "rest_pos": _round(self.rest_pos),
            "bend_axes": _round(self.bend_axes),
            "bend_axes_auto": _round(self.bend_axes_auto),
            "tbs_frames": _round(self.tbs_frames),
            "hand_size": float(self.hand_size),
            "shape": _round(self.shape),
            "static_input": _round(self.static_input),
            "annotation": self.annotation,
            "flat": bool(self.flat),
            "convention": self.convention,
            "name_side": self.name_side,
            "geometric_side": self.geometric_side,
            "side_confidence": float(self.side_confidence),
            "notes": list(self.notes),
            "diagnostics": dict(self.diagnostics),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> HandRecord:
        return cls(
            side=d["side"],
            wrist=d["wrist"],
            fingers=[FingerRecord.from_dict(f) for f in d["fingers"]],
            rest_pos=_arr(d["rest_pos"]).reshape(21, 3),
            bend_axes=_arr(d["bend_axes"]).reshape(5, 3),
            bend_axes_auto=_arr(d["bend_axes_auto"]).reshape(5, 3),
            tbs_frames=_arr(d["tbs_frames"]).reshape(5, 4, 3, 3),
            hand_size=float(d["hand_size"]),
            shape=_arr(d["shape"]).reshape(63),
            static_input=_arr(d["static_input"]).reshape(243),
            annotation=d["annotation"],
            flat=bool(d["flat"]),
            convention=d["convention"],
            name_side=d["name_side"],
            geometric_side=d["geometric_side"],
            side_confidence=float(d["side_confidence"]),
            notes=list(d.get("notes", [])),
            diagnostics=dict(d.get("diagnostics", {})),
        )


@dataclass
class RigRecord:
    """What registration produces and the store keeps (JSON via :meth:`to_json` / :meth:`from_json`)."""

    format: str
    nodes: NodeTree
    hands: dict[str, HandRecord]
    unit_to_metres: float = 1.0
    up_axis: str = "y"
    filename: str | None = None
    warnings: list[str] = field(default_factory=list)
    #: the file's animations (:func:`animation_summaries`): name, frames, fps, duration, the nodes they move
    animations: list[dict[str, Any]] = field(default_factory=list)
    #: how long each stage took where the rig was registered: stored, but not part of the rig's ETag
    #: (service.store.base.UNHASHED_RECORD_KEYS); a new member like it belongs there too
    timings_ms: dict[str, float] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION

    def hand_model(self, side: str) -> Any:
        """The :class:`~service.geometry.hand.HandModel` of one hand (KeyError naming the sides present)."""
        from service.geometry.hand import HandModel

        if side not in self.hands:
            raise KeyError(f"no {side} hand in this rig (hands: {', '.join(sorted(self.hands)) or 'none'})")
        h = self.hands[side]
        return HandModel.build(h.rest_pos, h.bend_axes, h.side)

    def to_dict(self) -> dict[str, Any]:
        return {
            "schema_version": self.schema_version,
            "format": self.format,
            "filename": self.filename,
            "unit_to_metres": float(self.unit_to_metres),
            "up_axis": self.up_axis,
            "hands": {s: h.to_dict() for s, h in sorted(self.hands.items())},
            "nodes": self.nodes.to_dict(),
            "warnings": list(self.warnings),
            "animations": [dict(a) for a in self.animations],
            "timings_ms": {k: round(float(v), 3) for k, v in self.timings_ms.items()},
        }

    def to_json(self) -> dict[str, Any]:
        """The record as a JSON-compatible dict (what the store keeps; ``json.dumps`` works on it)."""
        return self.to_dict()

    def dumps(self, indent: int | None = None) -> str:
        """The record as JSON text (NaN/inf refused)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RigRecord:
        version = d.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ValueError(
                f"rig record schema version {version!r} is not supported (expected {SCHEMA_VERSION})"
            )
        return cls(
            format=d["format"],
            nodes=NodeTree.from_dict(d["nodes"]),
            hands={s: HandRecord.from_dict(h) for s, h in d["hands"].items()},
            unit_to_metres=float(d["unit_to_metres"]),
            up_axis=d["up_axis"],
            filename=d.get("filename"),
            warnings=list(d.get("warnings", [])),
            animations=[dict(a) for a in d.get("animations", [])],  # none in records stored before them
            timings_ms=dict(d.get("timings_ms", {})),
            schema_version=int(version),
        )

    @classmethod
    def from_json(cls, data: dict[str, Any] | str | bytes) -> RigRecord:
        """From :meth:`to_json`'s dict or :meth:`dumps`'s text."""
        return cls.from_dict(data if isinstance(data, dict) else json.loads(data))


# --------------------------------------------------------------------------------------------------- build
def _derived(rest_pos: F64, bend: F64, side: str) -> tuple[F64, float, F64, F64]:
    """(tbs_frames (5,4,3,3), σ, shape (63,), static (243,)) from rest positions and bend axes."""
    from service.geometry.canonical import static_input
    from service.geometry.conventions import GeometryError
    from service.geometry.hand import HandModel

    try:
        model = HandModel.build(rest_pos, bend, side)
    except GeometryError as exc:
        raise HandNotFoundError(f"{side} hand: unusable skeleton ({exc})") from exc
    static = np.asarray(static_input(model), dtype=np.float64)
    return np.asarray(model.M).reshape(5, 4, 3, 3).copy(), float(model.sigma), static[:63].copy(), static


def register_scene(scene: Any, filename: str | None = None) -> RigRecord:
    """Register an already-read :class:`~service.rigs.scene.Scene` (see :func:`register_rig`)."""
    from service.geometry.tbs import palm_normal

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    mappings = find_hands(scene)
    timings["find_hands"] = (time.perf_counter() - t0) * 1e3
    t1 = time.perf_counter()
    soup = SkinSoup.from_meshes(getattr(scene, "meshes", []))
    timings["mesh_prep"] = (time.perf_counter() - t1) * 1e3
    warnings = [str(w) for w in getattr(scene, "warnings", [])]
    world = np.asarray(scene.world_rest, dtype=np.float64)
    pos_w = world[:, :3, 3]
    hands: dict[str, HandRecord] = {}
    t2 = time.perf_counter()
    for side, m in sorted(mappings.items()):
        hands[side] = _register_hand(scene, m, soup, pos_w, palm_normal)
        warnings.extend(f"{side} hand: {n}" for n in hands[side].notes)
    timings["annotate"] = (time.perf_counter() - t2) * 1e3
    if soup is None:
        warnings.append("no skinned mesh: every bend axis comes from the skeleton rule (§2.5)")
    nodes = NodeTree(
        names=[str(n) for n in scene.names],
        parents=[int(p) for p in np.asarray(scene.parents).tolist()],
        translation=np.asarray(scene.rest_translation, dtype=np.float64),
        rotation=np.asarray(scene.rest_rotation, dtype=np.float64),
        scale=np.asarray(scene.rest_scale, dtype=np.float64),
        world=world,
        pivots=getattr(scene, "pivots", None),
    )
    return RigRecord(
        format=str(scene.format),
        nodes=nodes,
        hands=hands,
        unit_to_metres=float(getattr(scene, "unit_to_metres", 1.0)),
        up_axis=str(getattr(scene, "up_axis", "y")),
        filename=filename,
        warnings=warnings,
        animations=animation_summaries(scene, hands),
        timings_ms=timings,
    )


def animation_summaries(scene: Any, hands: dict[str, HandRecord]) -> list[dict[str, Any]]:
    """What each of the file's animations is: ``name``, ``frames`` (the most keys of a track), ``duration_s``,
    ``fps`` (of the keys, when they are evenly spaced; else None), ``nodes`` (the names of the nodes it
    animates) and ``hands`` (the registered sides whose fingers it rotates)."""
    names = [str(n) for n in scene.names]
    finger_nodes = {
        side: {n for f in h.fingers for n in [*f.joints, f.metacarpal] if n} for side, h in hands.items()
    }
    out: list[dict[str, Any]] = []
    for name, anim in getattr(scene, "animations", {}).items():
        tracks = [t for ts in anim.tracks.values() for t in ts]
        frames = max((len(t.times) for t in tracks), default=0)
        longest = max(tracks, key=lambda t: len(t.times), default=None)
        fps = None
        if longest is not None and len(longest.times) > 1:
            steps = np.diff(np.asarray(longest.times, dtype=np.float64))
            if steps.min() > 0 and steps.max() - steps.min() <= 1e-3 * steps.mean():
                fps = round(float(1.0 / steps.mean()), 3)
        moved = sorted(names[i] for i in anim.tracks)
        rotated = {names[i] for i in anim.rotations}
        out.append(
            {
                "name": str(name),
                "frames": int(frames),
                "duration_s": round(float(anim.duration), 6),
                "fps": fps,
                "nodes": moved,
                "hands": sorted(side for side, nodes in finger_nodes.items() if nodes & rotated),
            }
        )
    return out


def _register_hand(
    scene: Any, m: HandMapping, soup: SkinSoup | None, pos_w: F64, palm_normal: Any
) -> HandRecord:
    from service.geometry.conventions import GeometryError

    per, hand_mesh = finger_meshes(scene, m, soup)
    tips, sources = synthesise_tips(scene, m, per, hand_mesh, soup)
    absent = m.absent
    rest_pos = complete_positions(m.positions(pos_w, tips), absent)
    if not np.all(np.isfinite(rest_pos)):
        raise HandNotFoundError(f"{m.side} hand: non-finite joint positions")
    try:
        n_palm = palm_normal(rest_pos, m.side)
    except GeometryError as exc:
        raise HandNotFoundError(f"{m.side} hand: unusable palm ({exc})") from exc
    ann = annotate_positions(rest_pos, n_palm, per, side_label=m.side, hand_mesh=hand_mesh, absent=absent)
    frames, sigma, shape, static = _derived(rest_pos, ann.bend, m.side)
    notes = list(m.notes)
    for f, src in enumerate(sources):
        if src not in ("joint", "absent"):
            notes.append(f"{FINGER_NAMES[f]} tip synthesised ({src})")
    notes.extend(w.split(" ", 1)[1] if w.startswith(m.side + " ") else w for w in ann.warnings)
    names = scene.names
    fingers = [
        FingerRecord(
            name=fm.name,
            joints=[None if j < 0 else str(names[j]) for j in fm.joints],
            tip=None if fm.tip is None else str(names[fm.tip]),
            metacarpal=None if fm.metacarpal is None else str(names[fm.metacarpal]),
            tip_source=sources[f],
            annotation=ann.fingers[f].to_dict(),
            absent=fm.absent,
            merged=[str(names[n]) for n in fm.merged],
        )
        for f, fm in enumerate(m.fingers)
    ]
    return HandRecord(
        side=m.side,
        wrist=str(names[m.wrist]),
        fingers=fingers,
        rest_pos=rest_pos,
        bend_axes=ann.bend.copy(),
        bend_axes_auto=ann.bend.copy(),
        tbs_frames=frames,
        hand_size=sigma,
        shape=shape,
        static_input=static,
        annotation=ann.mode,
        flat=m.flat,
        convention=m.convention,
        name_side=m.name_side,
        geometric_side=m.geometric_side,
        side_confidence=float(m.side_confidence),
        notes=notes,
        diagnostics=_summary(ann),
    )


def _summary(ann: Any) -> dict[str, Any]:
    """Hand-level annotation summary: ray engine, worst hit ratio / width ratio / score, windows used."""
    mesh = [f for f in ann.fingers if f.mode == "mesh"]

    def worst(key: str) -> float | None:
        vals = [float(getattr(f, key)) for f in mesh if getattr(f, key) is not None]
        return round(min(vals), 6) if vals else None

    return {
        "engine": ann.engine,
        "fingers_mesh": len(mesh),
        "fingers_skeleton": sum(f.mode == "skeleton" for f in ann.fingers),
        "prior_windows": sum(f.window == "prior" for f in mesh),
        "hit_ratio_min": worst("hit_ratio"),
        "width_ratio_min": worst("width_ratio"),
        "score_min": worst("score"),
        "warnings": len(ann.warnings),
    }


def register_rig(data: bytes, filename: str | None = None, limits: ReadLimits | None = None) -> RigRecord:
    """Read an uploaded rig and register its hands.

    Raises:
        RigError subclasses from the reader (format, limits, external references ...) and
        HandNotFoundError when no hand is usable (the message names what is missing).
    """
    from service.rigs.readers import read_rig

    t0 = time.perf_counter()
    scene = read_rig(data, filename, DEFAULT_LIMITS if limits is None else limits)
    t_read = (time.perf_counter() - t0) * 1e3
    rec = register_scene(scene, filename)
    rec.timings_ms = {"read": t_read, **rec.timings_ms, "total": (time.perf_counter() - t0) * 1e3}
    return rec


# --------------------------------------------------------------------------------------------------- override
def apply_override(record: RigRecord, side: str, finger: str | int, splay_rotation_deg: float) -> RigRecord:
    """A new record: ``finger``'s automatic frame rotated about its twist axis (the API's PATCH).

    The rotation is absolute (relative to ``bend_axes_auto``), so repeating a PATCH does not accumulate;
    0° restores the automatic frame and its annotation mode.
    """
    if side not in record.hands:
        raise KeyError(f"no {side} hand in this rig")
    f = FINGER_NAMES.index(finger) if isinstance(finger, str) else int(finger)
    if not 0 <= f < 5:
        raise ValueError(f"finger must be one of {', '.join(FINGER_NAMES)}")
    deg = float(splay_rotation_deg)
    if not math.isfinite(deg):
        raise ValueError("splay_rotation_deg must be finite")
    h = record.hands[side]
    if h.fingers[f].absent:
        raise ValueError(f"the {side} hand has no {FINGER_NAMES[f]} finger (absent: {', '.join(h.absent)})")
    t = h.rest_pos[4 + 4 * f] - h.rest_pos[3 + 4 * f]
    bend = h.bend_axes.copy()
    bend[f] = splay_rotation(h.bend_axes_auto[f], t, deg)
    frames, sigma, shape, static = _derived(h.rest_pos, bend, h.side)
    fingers = [FingerRecord.from_dict(x.to_dict()) for x in h.fingers]
    ann = dict(fingers[f].annotation)
    auto_mode = ann.get("auto_mode", ann["mode"])
    ann["auto_mode"] = auto_mode
    ann["splay_rotation_deg"] = deg
    ann["mode"] = "override" if deg != 0.0 else auto_mode
    fingers[f].annotation = ann
    modes = {x.annotation["mode"] for x in fingers if not x.absent}
    mode = "override" if "override" in modes else (modes.pop() if len(modes) == 1 else "mixed")
    new_hand = replace(
        h,
        fingers=fingers,
        bend_axes=bend,
        tbs_frames=frames,
        hand_size=sigma,
        shape=shape,
        static_input=static,
    )
    new_hand.annotation = mode
    hands = dict(record.hands)
    hands[side] = new_hand
    return replace(record, hands=hands, warnings=_override_warnings(record.warnings, h, FINGER_NAMES[f], deg))


def _override_warnings(warnings: list[str], hand: HandRecord, finger: str, deg: float) -> list[str]:
    """The record's warnings after an override of ``finger``: its annotation warnings (the splay axis is
    uncertain, consider an override, ...) give way to one saying which override is in force; 0° brings
    them back from the hand's notes."""
    prefix = f"{hand.side} hand: {finger}: "
    kept = [w for w in warnings if not w.startswith(prefix)]
    if deg != 0.0:
        return [*kept, f"{prefix}override in force: splay/bend axes rotated {deg:g}° about the twist axis"]
    return [*kept, *(f"{hand.side} hand: {n}" for n in hand.notes if n.startswith(f"{finger}: "))]


def rig_inspect(path: str) -> int:
    """``s2h rig inspect FILE``: print the record as JSON (exit 0), or the rig error (exit 2)."""
    import os
    import sys

    from service.rigs.errors import RigError

    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        sys.stderr.write(f"s2h: cannot read {path}: {exc.strerror}\n")
        return 2
    try:
        rec = register_rig(data, os.path.basename(path))
    except RigError as exc:
        sys.stderr.write(f"s2h: {type(exc).__name__} ({exc.status}): {exc.detail}\n")
        return 2
    sys.stdout.write(rec.dumps(indent=2) + "\n")
    return 0


__all__ = [
    "SCHEMA_VERSION",
    "FingerDiagnostics",
    "FingerRecord",
    "HandRecord",
    "NodeTree",
    "RigRecord",
    "apply_override",
    "register_rig",
    "register_scene",
    "rig_inspect",
]
