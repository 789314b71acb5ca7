"""Find both hands of a rig: wrist, 5 × 3 rotated joints, tips and metacarpals per side.

Order of evidence:

1. the VRM humanoid map (``scene.vrm_humanoid``), when it names all fingers of a hand;
2. node-name tables (:mod:`service.rigs.names`): Mixamo, UE4/UE5/Quaternius, Rigify, MakeHuman/MPFB, WebXR,
   OpenXR/Godot, Ultraleap, 3ds Max Biped, Unity/VRM humanoid-like names;
3. a topological fallback: a node with five child chains of ≥ 3 joints; the thumb is the chain whose root is
   closest to the wrist and farthest from the other roots, the other four are ordered across the palm from
   the thumb side (index, middle, ring, pinky).

Which of a thumb's named joints are its three rotated joints is decided along the chain: the three joints
nearest the tip (VRM 0.x ``ThumbProximal`` = VRM 1.0 ``ThumbMetacarpal`` = thumb joint 0, the CMC). Long
fingers skip their metacarpal (§1.1). A flat hand (all joints siblings, the WebXR generic hand) is recognised
by its chains not being parent-child chains; the record says it is posed by translations too.

The side from the names is checked geometrically: with u = middle MCP − wrist and w = index MCP − pinky MCP,
``u × w`` points dorsally for a right hand and palmarly for a left one; the fingers' rest curl and the
thumb lie on the palmar side, which decides. When the geometry is confident and disagrees with the names,
the geometry wins and a note says so; side-less names (WebXR) take the geometric side, then name hints.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from service.rigs.errors import HandNotFoundError
from service.rigs.names import FINGER_KEYS, BoneName, looks_like_end, parse_bone, side_hint
from service.rigs.partial import complete_positions

F64 = NDArray[np.float64]

SIDES = ("left", "right")
GEOMETRIC_SIDE_MIN = 0.08  # |cue| in units of σ below which the geometric side is "unsure"


@dataclass
class FingerMapping:
    """One finger: ``joints`` (3 node indices, root first), ``tip`` and ``metacarpal`` node or None.

    ``absent``: the hand has no such finger (joints ``(-1, -1, -1)``; registration stands a rest chain in
    for it, :mod:`service.rigs.partial`). A joint index −1 in a present finger is a *virtual* joint (a chain
    left with two joints after a zero-length bone was merged): it sits at ``points[j]`` and is never
    rotated. ``merged``: nodes of zero-length bones merged into their neighbour (kept at rest for output).
    """

    name: str
    joints: tuple[int, int, int]
    tip: int | None = None
    metacarpal: int | None = None
    absent: bool = False
    points: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    merged: tuple[int, ...] = ()

    @classmethod
    def missing(cls, name: str) -> FingerMapping:
        return cls(name, (-1, -1, -1), absent=True)


@dataclass
class HandMapping:
    """The nodes of one hand, fingers in hand order (middle, ring, pinky, index, thumb)."""

    side: str
    wrist: int
    fingers: list[FingerMapping]
    flat: bool = False
    convention: str = "unknown"
    name_side: str | None = None
    geometric_side: str | None = None
    side_confidence: float = 0.0
    notes: list[str] = field(default_factory=list)

    def finger(self, name: str) -> FingerMapping:
        return self.fingers[FINGER_KEYS.index(name)]

    @property
    def absent(self) -> tuple[int, ...]:
        """Hand-order indices of the fingers the hand lacks."""
        return tuple(f for f, fm in enumerate(self.fingers) if fm.absent)

    def rotated_nodes(self) -> list[int]:
        """The rotated joints' nodes in hand order (15 on a five-fingered hand without virtual joints)."""
        return [j for f in self.fingers for j in f.joints if j >= 0]

    def finger_nodes(self, f: int, scene: Any) -> list[int]:
        """Nodes whose skin counts as finger ``f``: its joints, tip and anything between/below them."""
        fm = self.fingers[f]
        if fm.absent:
            return []
        out = {j for j in fm.joints if j >= 0}
        if fm.tip is not None:
            out.add(fm.tip)
        if not self.flat:
            out.update(scene.descendants(fm.joints[0]))
        return sorted(out)

    def hand_nodes(self, scene: Any) -> list[int]:
        out = {self.wrist}
        for f in range(5):
            out.update(self.finger_nodes(f, scene))
            if self.fingers[f].metacarpal is not None:
                out.add(int(self.fingers[f].metacarpal))  # type: ignore[arg-type]
        if not self.flat:
            out.update(scene.descendants(self.wrist))
        return sorted(out)

    def positions(self, world: F64, tips: F64 | None = None) -> F64:
        """``(21, 3)`` hand-order rest positions from node world positions; tips from ``tips (5, 3)``
        where the mapping has none (NaN if neither); virtual joints at their points; absent fingers NaN."""
        out = np.full((21, 3), np.nan)
        out[0] = world[self.wrist]
        for f, fm in enumerate(self.fingers):
            if fm.absent:
                continue  # NaN: service.rigs.partial.complete_positions stands a rest chain in
            for j in range(3):
                node = fm.joints[j]
                out[1 + 4 * f + j] = world[node] if node >= 0 else fm.points[j]
            if fm.tip is not None:
                out[4 + 4 * f] = world[fm.tip]
            elif tips is not None:
                out[4 + 4 * f] = tips[f]
        return out


# --------------------------------------------------------------------------------------------------- helpers
def _depth(parents: NDArray[np.int64], i: int) -> int:
    d = 0
    seen = 0
    while parents[i] >= 0 and seen < len(parents):
        i = int(parents[i])
        d += 1
        seen += 1
    return d


def _is_ancestor(parents: NDArray[np.int64], a: int, b: int) -> bool:
    """True when ``a`` is a (strict) ancestor of ``b``."""
    i = int(parents[b])
    steps = 0
    while i >= 0 and steps <= len(parents):
        if i == a:
            return True
        i = int(parents[i])
        steps += 1
    return False


def _mesh_nodes(scene: Any) -> set[int]:
    return {int(m.node) for m in getattr(scene, "meshes", [])}


def _skinned_joint_nodes(scene: Any) -> set[int]:
    out: set[int] = set()
    for s in getattr(scene, "skins", []):
        out.update(int(j) for j in np.asarray(s.joints).tolist())
    return out


# --------------------------------------------------------------------------------------------------- by names
MIN_FINGERS = 3
"""A hand needs at least this many of its five fingers: a four- or three-digit hand registers with the
fingers it has (the others ``absent``)."""
ZERO_LENGTH = 1e-3
"""A bone shorter than this × the finger's reach (wrist → farthest joint) has zero length: its two joints are
one, merged into the deeper (:func:`_chain_finger`)."""


@dataclass
class _Candidate:
    side: str | None
    convention: str
    wrist: int | None = None
    parts: dict[str, list[tuple[int, BoneName]]] = field(default_factory=dict)
    #: VRM only: finger → {slot: node} from the humanoid map, slot 0..2 the rotated joints root first, and
    #: how its thumb is named ("1.0": Metacarpal, Proximal, Distal; "0.x": Proximal, Intermediate, Distal)
    slots: dict[str, dict[int, int]] = field(default_factory=dict)
    style: str = "1.0"


def _collect_by_names(scene: Any) -> list[_Candidate]:
    """One candidate per side: the convention naming the most finger parts; a wrist of that side."""
    parts: dict[tuple[str | None, str], dict[str, list[tuple[int, BoneName]]]] = {}
    wrists: dict[tuple[str | None, str], int] = {}
    for i, name in enumerate(scene.names):
        hit = parse_bone(str(name))
        if hit is None:
            continue
        key = (hit.side, hit.convention)
        if hit.role == "wrist":
            old = wrists.get(key)
            if old is None or _depth(scene.parents, i) < _depth(scene.parents, old):
                wrists[key] = i
        elif hit.finger is not None:
            parts.setdefault(key, {}).setdefault(hit.finger, []).append((i, hit))
    out: list[_Candidate] = []
    for side in {k[0] for k in parts}:
        convs = sorted(
            (k for k in parts if k[0] == side), key=lambda k: (-sum(len(v) for v in parts[k].values()), k[1])
        )
        best = convs[0]
        wrist = wrists.get(best)
        if wrist is None:
            same_side = sorted((k for k in wrists if k[0] == side), key=lambda k: k[1])
            wrist = wrists[same_side[0]] if same_side else None
        out.append(_Candidate(side, best[1], wrist, parts[best]))
    return out


#: VRM thumb bones (name ordinal: metacarpal 0, proximal 1, intermediate 2, distal 3) → rotated joint slot.
#: 1.0 names the CMC ``ThumbMetacarpal``, 0.x ``ThumbProximal``: the same joint.
_VRM_THUMB_SLOTS = {"1.0": {0: 0, 1: 1, 3: 2}, "0.x": {1: 0, 2: 1, 3: 2}}
_VRM_WORDS = {"middle": "Middle", "ring": "Ring", "pinky": "Little", "index": "Index", "thumb": "Thumb"}
_VRM_PARTS = {
    "1.0": ("Metacarpal", "Proximal", "Distal"),
    "0.x": ("Proximal", "Intermediate", "Distal"),
    "long": ("Proximal", "Intermediate", "Distal"),
}


def _collect_vrm(scene: Any) -> list[_Candidate]:
    """One candidate per side of the VRM humanoid map (``scene.vrm_humanoid``): the wrist and, per finger,
    the mapped nodes by slot (0.x and 1.0 thumbs told apart by the bone names present, else the version)."""
    hum: dict[str, int] = dict(getattr(scene, "vrm_humanoid", {}) or {})
    if not hum:
        return []
    out: dict[str, _Candidate] = {}
    thumbs: dict[str, dict[int, int]] = {}
    for bone, node in hum.items():
        hit = parse_bone(bone)
        if hit is None or hit.side is None:
            continue
        cand = out.setdefault(hit.side, _Candidate(hit.side, "vrm"))
        if hit.role == "wrist":
            cand.wrist = int(node)
        elif hit.finger == "thumb" and hit.role == "joint":
            thumbs.setdefault(hit.side, {})[hit.ordinal] = int(node)
        elif hit.finger is not None and hit.role == "joint" and 1 <= hit.ordinal <= 3:
            cand.slots.setdefault(hit.finger, {})[hit.ordinal - 1] = int(node)
    version = "0.x" if getattr(scene, "vrm_version", None) == "0.x" else "1.0"
    for cand in out.values():
        cand.style = version
    for side, by_ordinal in thumbs.items():
        cand = out[side]
        cand.style = "1.0" if 0 in by_ordinal else "0.x" if 2 in by_ordinal else version
        if 0 in by_ordinal and 2 in by_ordinal:  # four thumb bones: the three nearest the tip
            nodes = sorted(by_ordinal.values(), key=lambda n: _depth(scene.parents, n))[-3:]
            cand.slots["thumb"] = dict(enumerate(nodes))
        else:
            table = _VRM_THUMB_SLOTS[cand.style]
            cand.slots["thumb"] = {table[k]: n for k, n in by_ordinal.items() if k in table}
    return list(out.values())


def _vrm_bone(side: str, finger: str, slot: int, style: str) -> str:
    """The VRM humanoid bone name of a finger's slot (``style``: the thumb's naming, "0.x" or "1.0")."""
    parts = _VRM_PARTS["long" if finger != "thumb" else style]
    return f"{side}{_VRM_WORDS[finger]}{parts[slot]}"


def _order_chain(
    scene: Any, items: list[tuple[int, BoneName]], wrist_pos: F64 | None
) -> tuple[list[int], bool]:
    """Nodes ordered root → tip: by depth (chains) or by ordinal, distance (flat); + the flat flag."""
    nodes = [i for i, _ in items]
    parents = scene.parents
    chain = all(
        _is_ancestor(parents, a, b) or _is_ancestor(parents, b, a)
        for k, a in enumerate(nodes)
        for b in nodes[k + 1 :]
    )
    if chain:
        ordered = sorted(items, key=lambda it: _depth(parents, it[0]))
    else:
        world = scene.world_rest[:, :3, 3]
        ref = wrist_pos if wrist_pos is not None else world[nodes].mean(axis=0)
        ordered = sorted(items, key=lambda it: (it[1].ordinal, float(np.linalg.norm(world[it[0]] - ref))))
    # dedupe split bones (Rigify ".001"): one node per ordinal, the root-most
    seen: set[int] = set()
    out: list[int] = []
    for i, b in ordered:
        if b.ordinal in seen:
            continue
        seen.add(b.ordinal)
        out.append(i)
    return out, not chain


def _chain_finger(
    scene: Any,
    fname: str,
    nodes: list[int],
    tip: int | None,
    meta: int | None,
    flat: bool,
    wrist: int | None,
    notes: list[str],
) -> FingerMapping | str:
    """One finger from its joint nodes root → tip (any number), or why it cannot be one.

    Zero-length bones (:data:`ZERO_LENGTH`) are merged into the deeper joint, which then carries the
    rotation of both (the shallower node stays at rest, kept for output: ``merged``); a tip on its DIP is
    dropped (synthesised later); a thumb keeps its three joints nearest the tip, a long finger treats a
    fourth as its metacarpal; a chain left with two joints and a tip after a merge gets a virtual third
    joint halfway along its last bone (never rotated).
    """
    names = scene.names
    world = scene.world_rest[:, :3, 3]
    mesh_nodes = _mesh_nodes(scene)
    merged: list[int] = []
    if not flat and nodes:
        ref = world[wrist] if wrist is not None else world[nodes[0]]
        ends = [*nodes, *([tip] if tip is not None else [])]
        reach = max(float(np.linalg.norm(world[n] - ref)) for n in ends)
        tol = ZERO_LENGTH * reach
        kept: list[int] = []
        for n in nodes:
            if kept and float(np.linalg.norm(world[n] - world[kept[-1]])) <= tol:
                notes.append(
                    f"{fname}: zero-length bone {names[kept[-1]]!r} → {names[n]!r}; merged into "
                    f"{names[n]!r} ({names[kept[-1]]!r} stays at rest)"
                )
                merged.append(kept[-1])
                kept[-1] = n
            else:
                kept.append(n)
        nodes = kept
    if fname == "thumb" and len(nodes) > 3:
        notes.append(f"thumb: {len(nodes)} named joints; the three nearest the tip are used")
        nodes = nodes[-3:]
    elif len(nodes) > 3:
        meta = nodes[0] if meta is None else meta
        notes.append(f"{fname}: {len(nodes)} named joints; the first is treated as a metacarpal")
        nodes = nodes[-3:]
    if tip is None and not flat and nodes:
        tip = _tip_child(scene, nodes[-1], mesh_nodes)
    if tip is not None and not flat and nodes:
        reach = float(np.linalg.norm(world[tip] - world[wrist if wrist is not None else nodes[0]]))
        if float(np.linalg.norm(world[tip] - world[nodes[-1]])) <= ZERO_LENGTH * reach:
            notes.append(f"{fname}: tip {names[tip]!r} lies on its last joint; a tip is synthesised")
            tip = None
    points: dict[int, tuple[float, float, float]] = {}
    joints = list(nodes)
    if len(nodes) == 2 and merged and tip is not None:
        mid = (world[nodes[1]] + world[tip]) / 2.0
        points[2] = (float(mid[0]), float(mid[1]), float(mid[2]))
        joints = [nodes[0], nodes[1], -1]
        notes.append(
            f"{fname}: two joints after the merge; a third, virtual one halfway along its last bone "
            f"({names[nodes[1]]!r} → {names[tip]!r}) completes the chain and is never rotated"
        )
    if len(joints) < 3:
        have = [str(names[i]) for i in nodes]
        return f"{fname} ({len(nodes)} of 3 joints{': ' + ', '.join(have) if have else ''})"
    return FingerMapping(
        fname, (joints[0], joints[1], joints[2]), tip, meta, points=points, merged=tuple(merged)
    )


def _named_finger(
    scene: Any,
    fname: str,
    items: list[tuple[int, BoneName]],
    wrist: int | None,
    notes: list[str],
    below: bool = True,
) -> tuple[FingerMapping | str, bool]:
    """One finger from its named parts (with ``below``, only those below the wrist), or why not; + whether
    it is a flat set."""
    names, parents = scene.names, scene.parents
    if wrist is not None and below:
        inside = [(i, b) for i, b in items if _is_ancestor(parents, wrist, i)]
        if len(inside) < len(items):
            stray = [str(names[i]) for i, _ in items if not _is_ancestor(parents, wrist, i)]
            notes.append(
                f"{fname}: {', '.join(repr(n) for n in stray[:3])}{' …' if len(stray) > 3 else ''} "
                f"not below the wrist {names[wrist]!r}: not a finger of this hand"
            )
        items = inside
    world = scene.world_rest[:, :3, 3]
    joints = [(i, b) for i, b in items if b.role == "joint"]
    metas = [(i, b) for i, b in items if b.role == "meta"]
    tips = [(i, b) for i, b in items if b.role == "tip"]
    ordered, flat = (
        _order_chain(scene, joints, None if wrist is None else world[wrist]) if joints else ([], False)
    )
    meta: int | None = metas[0][0] if metas else None
    tip: int | None = None
    if tips:  # the shallowest (Mixamo ``Index4`` rather than its ``Index4_end`` child, §1.2)
        tip = min(tips, key=lambda it: (_depth(parents, it[0]), it[1].ordinal))[0]
    return _chain_finger(scene, fname, ordered, tip, meta, flat, wrist, notes), flat


def _continuation(scene: Any, node: int, mesh_nodes: set[int]) -> int | None:
    """The child that continues a finger chain below ``node``: not a mesh, not an end/tip leaf; the one
    reaching farthest when there are several. None when only a tip (or nothing) follows."""
    kids = [int(k) for k in scene.children(node) if k not in mesh_nodes]
    joints = []
    for k in kids:
        hit = parse_bone(str(scene.names[k]))
        leaf = not scene.children(k)
        if (hit is not None and hit.role == "tip") or (leaf and looks_like_end(str(scene.names[k]))):
            continue
        joints.append(k)
    if not joints:
        return None
    return max(joints, key=lambda k: len(_longest_path(scene, k, mesh_nodes)))


def _vrm_finger(
    scene: Any,
    cand: _Candidate,
    fname: str,
    wrist: int | None,
    mapped: set[int],
    notes: list[str],
) -> FingerMapping | str | None:
    """One finger from the VRM map's slots with the gaps filled from the hierarchy (between two mapped
    bones, below the last, above the first); None when the map names none of it."""
    names, parents = scene.names, scene.parents
    style = cand.style
    side = str(cand.side)
    slots = dict(cand.slots.get(fname, {}))
    if wrist is not None:
        for k, n in sorted(slots.items()):
            if not _is_ancestor(parents, wrist, n):
                notes.append(
                    f"VRM {_vrm_bone(side, fname, k, style)} ({names[n]!r}) is not below the wrist "
                    f"{names[wrist]!r}: ignored"
                )
                del slots[k]
    if not slots:
        return None
    ks = sorted(slots)
    for a, b in itertools.pairwise(ks):
        if not _is_ancestor(parents, slots[a], slots[b]):
            return f"{fname} (the VRM map's {fname} bones are not one chain)"
    mesh_nodes = _mesh_nodes(scene)
    filled = dict(slots)

    def note(k: int) -> None:
        notes.append(
            f"{fname}: VRM {_vrm_bone(side, fname, k, style)} is not in the humanoid map; "
            f"{names[filled[k]]!r} from the hierarchy"
        )

    for a, b in itertools.pairwise(ks):
        need = b - a - 1
        if need <= 0:
            continue
        between: list[int] = []
        m = int(parents[slots[b]])
        while m >= 0 and m != slots[a]:
            between.append(m)
            m = int(parents[m])
        between.reverse()
        if len(between) < need:
            return f"{fname} (the VRM map skips a {fname} joint the hierarchy does not have)"
        picks = [between[round((i + 1) * (len(between) + 1) / (need + 1)) - 1] for i in range(need)]
        for i, n in enumerate(picks):
            filled[a + 1 + i] = n
            note(a + 1 + i)
    while max(filled) < 2:
        nxt = _continuation(scene, filled[max(filled)], mesh_nodes)
        if nxt is None or nxt in mapped:
            break
        filled[max(filled) + 1] = nxt
        note(max(filled))
    while min(filled) > 0:
        p = int(parents[filled[min(filled)]])
        if p < 0 or p == wrist or p in mapped or (wrist is not None and not _is_ancestor(parents, wrist, p)):
            break
        filled[min(filled) - 1] = p
        note(min(filled))
    if sorted(filled) != [0, 1, 2]:
        return f"{fname} ({len(filled)} of 3 joints from the VRM map and the hierarchy)"
    return _chain_finger(scene, fname, [filled[0], filled[1], filled[2]], None, None, False, wrist, notes)


def _infer_wrist(scene: Any, roots: dict[str, int]) -> int | None:
    """The hand's root when no wrist is named: the nearest ancestor of the thumb's root that holds at
    least two long fingers (without a thumb: the deepest node above :data:`MIN_FINGERS` finger roots), so
    that a chain moved elsewhere in the rig does not lift the wrist above the hand."""
    parents = scene.parents

    def ancestors(i: int) -> list[int]:
        out: list[int] = []
        p = int(parents[i])
        while p >= 0 and len(out) <= len(parents):
            out.append(p)
            p = int(parents[p])
        return out

    anc = {f: ancestors(r) for f, r in roots.items()}
    longs = [f for f in roots if f != "thumb"]
    if "thumb" in roots:
        for a in anc["thumb"]:
            if sum(a in anc[f] for f in longs) >= 2:
                return a
        return None
    counts: dict[int, int] = {}
    for f in longs:
        for a in anc[f]:
            counts[a] = counts.get(a, 0) + 1
    ok = [a for a, c in counts.items() if c >= MIN_FINGERS]
    return max(ok, key=lambda a: _depth(parents, a)) if ok else None


def _assemble(
    fingers: dict[str, FingerMapping | str | None], flat: bool, notes: list[str]
) -> tuple[dict[str, Any] | None, list[str]]:
    """The hand from its fingers (absent where missing), or None with what is missing when it has fewer
    than :data:`MIN_FINGERS`."""
    missing = {
        name: f if isinstance(f, str) else f"{name} (0 of 3 joints)"
        for name, f in fingers.items()
        if not isinstance(f, FingerMapping)
    }
    if len(fingers) - len(missing) < MIN_FINGERS:
        return None, list(missing.values())
    for name, why in missing.items():
        detail = why[len(name) :].strip() if why.startswith(name) else f"({why})"
        notes.append(f"no {name} {detail}: a rest chain stands in for it and is never rotated")
    out = [f if isinstance(f, FingerMapping) else FingerMapping.missing(n) for n, f in fingers.items()]
    return {"fingers": out, "flat": flat, "notes": notes}, []


def _mapping_from_candidate(scene: Any, cand: _Candidate) -> tuple[dict[str, Any] | None, list[str]]:
    """Fingers of one named hand (absent ones included), or None with what is missing."""
    notes: list[str] = []
    wrist = cand.wrist
    if wrist is None:
        roots = {
            f: min(
                (i for i, b in items if b.role in ("joint", "meta")), key=lambda i: _depth(scene.parents, i)
            )
            for f, items in cand.parts.items()
            if any(b.role in ("joint", "meta") for _, b in items)
        }
        wrist = _infer_wrist(scene, roots) if roots else None
    # a hierarchy (some finger below the wrist): a chain elsewhere is no finger; a flat layout (WebXR:
    # the wrist a sibling of every joint) is exempt
    below = wrist is not None and any(
        _is_ancestor(scene.parents, wrist, i) for items in cand.parts.values() for i, _ in items
    )
    results: dict[str, tuple[FingerMapping | str, bool]] = {
        f: _named_finger(scene, f, cand.parts.get(f, []), wrist, notes, below) for f in FINGER_KEYS
    }
    chains = sum(isinstance(r, FingerMapping) and not flat for r, flat in results.values())
    flats = sum(isinstance(r, FingerMapping) and flat for r, flat in results.values())
    fingers: dict[str, FingerMapping | str | None] = {}
    for f, (r, flat) in results.items():
        if isinstance(r, FingerMapping) and flat and chains > flats:
            r = f"{f} (its named joints are not one chain)"
        fingers[f] = r
    m, missing = _assemble(fingers, flats > chains, notes)
    if m is not None and wrist is not None:
        m["wrist"] = wrist
    return m, missing


def _vrm_mapping(
    scene: Any, cand: _Candidate, named: _Candidate | None
) -> tuple[dict[str, Any] | None, list[str]]:
    """A hand from the VRM humanoid map first, its gaps filled from the hierarchy, fingers it lacks
    entirely from the name tables (below the same wrist)."""
    notes: list[str] = []
    wrist = cand.wrist
    if wrist is None and named is not None:
        wrist = named.wrist
    mapped = {int(n) for n in (getattr(scene, "vrm_humanoid", {}) or {}).values()}
    fingers: dict[str, FingerMapping | str | None] = {}
    for f in FINGER_KEYS:
        r = _vrm_finger(scene, cand, f, wrist, mapped, notes)
        if not isinstance(r, FingerMapping) and named is not None and named.parts.get(f):
            alt, flat = _named_finger(scene, f, named.parts[f], wrist, notes)
            if isinstance(alt, FingerMapping) and not flat:
                notes.append(f"{f}: not in the VRM humanoid map; found by its {named.convention} names")
                r = alt
        fingers[f] = r
    m, missing = _assemble(fingers, False, notes)
    if m is not None and wrist is not None:
        m["wrist"] = wrist
    return m, missing


def _is_named_tip(name: str) -> bool:
    hit = parse_bone(name)
    return hit is not None and hit.role == "tip"


def _tip_child(scene: Any, dip: int, mesh_nodes: set[int]) -> int | None:
    """A child of the DIP that is a leaf: named as an end (``…_end``, ``…Nub``) or as a tip by a name table
    (``index_04_leaf_l`` under a VRM map), or a lone leaf joint."""
    kids = [k for k in scene.children(dip) if k not in mesh_nodes]
    leafs = [k for k in kids if not scene.children(k)]
    named = [k for k in leafs if looks_like_end(str(scene.names[k])) or _is_named_tip(str(scene.names[k]))]
    if named:
        return int(named[0])
    if len(kids) == 1 and len(leafs) == 1 and parse_bone(str(scene.names[leafs[0]])) is None:
        world = scene.world_rest[:, :3, 3]
        par = int(scene.parents[dip])
        last = float(np.linalg.norm(world[dip] - world[par])) if par >= 0 else 0.0
        d = float(np.linalg.norm(world[leafs[0]] - world[dip]))
        if last > 0 and 0.2 * last < d < 3.0 * last:
            return int(leafs[0])
    return None


# --------------------------------------------------------------------------------------------------- topology
def _longest_path(scene: Any, node: int, mesh_nodes: set[int], depth: int = 0) -> list[int]:
    if depth > 64:
        return [node]
    best: list[int] = []
    for k in scene.children(node):
        if k in mesh_nodes:
            continue
        p = _longest_path(scene, k, mesh_nodes, depth + 1)
        if len(p) > len(best):
            best = p
    return [node, *best]


def _split_end(scene: Any, chain: list[int]) -> tuple[list[int], int | None]:
    """A chain's joints and its end bone: the first of the trailing nodes named like one (VRM ``_End``,
    ``…_end``, ``…Nub``), keeping at least three joints; (chain, None) when it has none."""
    k = len(chain)
    while k > 3 and looks_like_end(str(scene.names[chain[k - 1]])):
        k -= 1
    return (chain[:k], chain[k]) if k < len(chain) else (chain, None)


def _unbranched(scene: Any, chain: list[int], mesh_nodes: set[int]) -> bool:
    """Whether ``chain`` (a longest path from its root) is the whole subtree below its root: a digit, not a
    limb that branches further down (a spine, an arm ending in a hand)."""
    below = [n for n in scene.descendants(chain[0]) if n not in mesh_nodes and n != chain[0]]
    return len(below) <= len(chain) - 1


def _partial_chains(scene: Any, w: int, chains: list[list[int]], mesh_nodes: set[int]) -> bool:
    """Whether ``w`` with 3 or 4 child chains of ≥ 3 joints looks like a hand with fewer digits: every chain
    unbranched, at most 6 nodes (3 joints, a metacarpal or carpal helper, a tip, an end bone), reaches
    within a factor of 3 of each other."""
    if not MIN_FINGERS <= len(chains) <= 4:
        return False
    if any(len(c) > 6 or not _unbranched(scene, c, mesh_nodes) for c in chains):
        return False
    world = scene.world_rest[:, :3, 3]
    reach = [float(np.linalg.norm(world[c[-1]] - world[w])) for c in chains]
    return min(reach) > 0 and max(reach) <= 3.0 * min(reach)


def _topological_hands(scene: Any, partial: bool = False) -> list[dict[str, Any]]:
    """Nodes with ≥ 5 child chains of ≥ 3 joints, fingers identified by geometry.

    ``partial``: instead, nodes with 3 or 4 such chains that look like digits (:func:`_partial_chains`),
    read as a thumb (the most isolated chain) and the long fingers from the thumb side: index, middle,
    then ring; the fingers past the last chain are absent (a four-digit cartoon hand lacks its pinky, a
    three-digit one its ring and pinky)."""
    world = scene.world_rest[:, :3, 3]
    mesh_nodes = _mesh_nodes(scene)
    out: list[dict[str, Any]] = []
    used: set[int] = set()
    for w in range(len(scene.names)):
        if w in mesh_nodes or w in used:
            continue
        chains = [_longest_path(scene, c, mesh_nodes) for c in scene.children(w) if c not in mesh_nodes]
        chains = [c for c in chains if len(c) >= 3]
        if partial:
            if not _partial_chains(scene, w, chains, mesh_nodes):
                continue
        elif len(chains) < 5:
            continue
        if len(chains) > 5:  # keep the five longest-reaching (drop helpers)
            chains.sort(key=lambda c: -float(np.linalg.norm(world[c[-1]] - world[w])))
            chains = chains[:5]
        n_chains = len(chains)
        wpos = world[w]
        # the thumb: the most isolated chain — its nodes' nearest neighbours among the other chains' nodes at
        # the same depth are farthest (the four long fingers run side by side)
        levels = np.array([[world[c[k]] for k in range(3)] for c in chains])  # (n, 3, 3)
        isolation = np.zeros(n_chains)
        for k in range(3):
            d = np.linalg.norm(levels[:, None, k] - levels[None, :, k], axis=-1)
            np.fill_diagonal(d, np.inf)
            isolation += d.min(axis=1) / (np.median(d[np.isfinite(d)]) + 1e-300)
        thumb = int(np.argmax(isolation))
        # a leaf named like an end bone ("…_end", "…Nub", "…_tip") ends a chain: the tip, extra ends dropped
        split = [_split_end(scene, c) for c in chains]
        # long chains of 4: [meta, MCP, PIP, DIP] when the root sits near the wrist, else [MCP, PIP, DIP, tip]
        near = []
        for i, (c, end) in enumerate(split):
            if i != thumb and len(c) == 4 and end is None:
                first = float(np.linalg.norm(world[c[1]] - world[c[0]])) + 1e-300
                near.append(float(np.linalg.norm(world[c[0]] - wpos)) / first < 0.6)
        meta_of_4 = bool(near) and sum(near) * 2 > len(near)
        parsed: list[tuple[int | None, list[int], int | None]] = []
        for i, (c, end) in enumerate(split):
            meta = None
            if end is not None:
                if i != thumb and len(c) >= 4:
                    meta = c[-4]
                parsed.append((meta, c[-3:], end))
                continue
            if i != thumb and (len(c) >= 5 or (len(c) == 4 and meta_of_4)):
                meta, c = c[0], c[1:]
            elif i == thumb and len(c) >= 5:
                c = c[1:]  # a carpal helper above the CMC
            tip = c[3] if len(c) >= 4 else None
            parsed.append((meta, c[:3], tip))
        roots = np.array([world[p[1][0]] for p in parsed])
        rest = [i for i in range(n_chains) if i != thumb]
        centre = roots[rest].mean(axis=0)
        fwd = centre - wpos
        fwd /= np.linalg.norm(fwd) + 1e-300
        across = roots[thumb] - centre
        across -= np.dot(across, fwd) * fwd
        proj = {i: float(np.dot(roots[i] - centre, across)) for i in rest}
        order = sorted(rest, key=lambda i: -proj[i])  # index (thumb side) → pinky
        names = dict(zip(("index", "middle", "ring", "pinky"), order, strict=False)) | {"thumb": thumb}
        notes = ["found by topology (no name table)"]
        fingers = []
        for fname in FINGER_KEYS:
            if fname not in names:
                fingers.append(FingerMapping.missing(fname))
                notes.append(
                    f"no {fname} (a hand of {n_chains} digit chains, read from the thumb side as "
                    f"{', '.join(f for f in ('thumb', 'index', 'middle', 'ring') if f in names)}): "
                    "a rest chain stands in for it and is never rotated"
                )
                continue
            meta, js, tip = parsed[names[fname]]
            if fname == "thumb" and meta is not None:
                meta = None  # a thumb chain of 5: the first node is a carpal helper, not a finger joint
            fingers.append(FingerMapping(fname, (js[0], js[1], js[2]), tip, meta))
        used.update(n for c in chains for n in c)
        out.append({"wrist": w, "fingers": fingers, "flat": False, "notes": notes})
    return out


# --------------------------------------------------------------------------------------------------- side
def geometric_side(pos: F64) -> tuple[str | None, float]:
    """Side from rest positions ``(21, 3)`` (hand order; tips may be NaN): (side or None, confidence in σ).

    ``u × w`` (u = middle MCP − wrist, w = index MCP − pinky MCP) is dorsal for a right hand; the palmar cue
    is the fingers' curl (MCP → tip, or → DIP) plus the thumb's offset from the palm, projected on it.
    """
    wrist = pos[0]
    u = pos[1] - wrist
    w = pos[13] - pos[9]
    n = np.cross(u, w)
    sigma = float(np.linalg.norm(u))
    if np.linalg.norm(n) < 1e-12 or sigma <= 0:
        return None, 0.0
    n = n / np.linalg.norm(n)
    cue = 0.0
    for f in range(4):
        end = pos[4 + 4 * f] if np.all(np.isfinite(pos[4 + 4 * f])) else pos[3 + 4 * f]
        cue += float(np.dot(end - pos[1 + 4 * f], n))
    palm = pos[[1, 5, 9, 13]].mean(axis=0)
    thumb_end = pos[20] if np.all(np.isfinite(pos[20])) else pos[19]
    cue += 2.0 * float(np.dot(thumb_end - palm, n))
    cue /= sigma
    if abs(cue) < GEOMETRIC_SIDE_MIN:
        return None, abs(cue)
    # cue > 0: the palmar stuff lies along n, so n is palmar → left hand
    return ("left" if cue > 0 else "right"), abs(cue)


# --------------------------------------------------------------------------------------------------- public
def find_hands(scene: Any) -> dict[str, HandMapping]:
    """Both hands of ``scene`` (``{"left": ..., "right": ...}``, either may be absent).

    Raises:
        HandNotFoundError: no usable hand; the message names the missing fingers/joints.
    """
    world = scene.world_rest[:, :3, 3]
    problems: list[str] = []
    found: list[HandMapping] = []

    candidates = _collect_vrm(scene)
    conv_names = _collect_by_names(scene)
    named_by_side = {c.side: c for c in conv_names if c.side is not None}
    for cand in candidates:
        m, missing = _vrm_mapping(scene, cand, named_by_side.get(str(cand.side)))
        if m is not None:
            found.append(_to_mapping(scene, cand, m))
        else:
            problems.append(f"VRM humanoid {cand.side} hand: missing {', '.join(missing)}")
    taken = {n for h in found for n in h.rotated_nodes()}
    # prefer candidates with the most named parts first (one convention per hand)
    conv_names.sort(key=lambda c: -sum(len(v) for v in c.parts.values()))
    for cand in conv_names:
        if not cand.parts:
            continue
        if any(i in taken for v in cand.parts.values() for i, _ in v):
            continue
        m, missing = _mapping_from_candidate(scene, cand)
        if m is None:
            label = f"{cand.side} hand" if cand.side else "hand"
            problems.append(f"{label} ({cand.convention} names): missing {', '.join(missing)}")
            continue
        found.append(_to_mapping(scene, cand, m))
        taken.update(found[-1].rotated_nodes())
    if not found:
        # five digit chains first; a wrist of three or four only where no node has five
        for t in _topological_hands(scene) or _topological_hands(scene, partial=True):
            if any(j in taken for f in t["fingers"] for j in f.joints):
                continue
            cand = _Candidate(None, "topology", t["wrist"])
            found.append(_to_mapping(scene, cand, t))
    if not found:
        detail = (
            "; ".join(problems)
            if problems
            else "no wrist with five (or three or four unbranched) finger chains of ≥ 3 joints found"
        )
        raise HandNotFoundError(f"no usable hand: {detail}")

    # sides: geometry confirms names; side-less hands take the geometry, then hints
    out: dict[str, HandMapping] = {}
    for h in found:
        pos = complete_positions(h.positions(world), h.absent)
        gside, conf = geometric_side(pos)
        h.geometric_side, h.side_confidence = gside, conf
        side = h.name_side
        if side is None:
            side = gside or _scene_side_hint(scene, h) or "right"
            how = "geometry" if gside else ("a name hint" if _scene_side_hint(scene, h) else "a default")
            h.notes.append(f"side {side!r} from {how} (the joint names carry no side)")
        elif gside is not None and gside != side:
            h.notes.append(
                f"the names say {side} but the geometry says {gside} (confidence {conf:.2f}); "
                f"treated as a {gside} hand"
            )
            side = gside
        h.side = side
    for h in found:
        if h.side in out:
            other = out[h.side]
            # two hands on one side: fall back to the names where they exist
            if h.name_side and h.name_side != h.side and h.name_side not in out:
                h.notes.append(f"two {h.side} hands by geometry; keeping the names' side {h.name_side}")
                h.side = h.name_side
            elif other.name_side and other.name_side != other.side and other.name_side not in out:
                del out[other.side]
                other.side = other.name_side
                out[other.side] = other
            else:
                problems.append(f"a second {h.side} hand (wrist {scene.names[h.wrist]!r}) was ignored")
                continue
        out[h.side] = h
    for p in problems:
        for h in out.values():
            h.notes.append(p)
    return out


def _scene_side_hint(scene: Any, h: HandMapping) -> str | None:
    votes = {"left": 0, "right": 0}
    for i in [h.wrist, *h.rotated_nodes()]:
        p = int(scene.parents[i])
        for n in (scene.names[i], scene.names[p] if p >= 0 else ""):
            s = side_hint(str(n))
            if s:
                votes[s] += 1
    for m in getattr(scene, "meshes", []):
        s = side_hint(str(m.name)) or side_hint(str(scene.names[int(m.node)]))
        if s:
            votes[s] += 1
    if votes["left"] == votes["right"]:
        return None
    return "left" if votes["left"] > votes["right"] else "right"


def _to_mapping(scene: Any, cand: _Candidate, m: dict[str, Any]) -> HandMapping:
    fingers: list[FingerMapping] = m["fingers"]
    notes: list[str] = list(m.get("notes", []))
    wrist = cand.wrist if cand.wrist is not None else m.get("wrist")
    if wrist is None:
        wrist = _common_ancestor(scene, [f.joints[0] for f in fingers if not f.absent])
        if wrist is None:
            raise HandNotFoundError(
                "hand without a wrist: the finger roots share no ancestor and no node is a wrist"
            )
    if cand.wrist is None and cand.convention != "topology":
        notes.append(f"wrist {scene.names[wrist]!r} is the fingers' common ancestor (no wrist name matched)")
    flat = bool(m.get("flat", False))
    if flat:
        notes.append("flat hand: the finger joints are siblings; it is posed by joint translations as well")
    return HandMapping(
        side=cand.side or "right",
        wrist=int(wrist),
        fingers=fingers,
        flat=flat,
        convention=cand.convention,
        name_side=cand.side,
        notes=notes,
    )


def _common_ancestor(scene: Any, nodes: Sequence[int]) -> int | None:
    def chain(i: int) -> list[int]:
        out: list[int] = []
        p = int(scene.parents[i])
        while p >= 0 and len(out) <= len(scene.parents):
            out.append(p)
            p = int(scene.parents[p])
        return out

    common = None
    for i in nodes:
        anc = chain(i)
        common = anc if common is None else [a for a in common if a in set(anc)]
    return common[0] if common else None
