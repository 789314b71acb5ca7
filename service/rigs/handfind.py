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

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from service.rigs.errors import HandNotFoundError
from service.rigs.names import FINGER_KEYS, BoneName, looks_like_end, parse_bone, side_hint

F64 = NDArray[np.float64]

SIDES = ("left", "right")
GEOMETRIC_SIDE_MIN = 0.08  # |cue| in units of σ below which the geometric side is "unsure"


@dataclass
class FingerMapping:
    """One finger: ``joints`` (3 node indices, root first), ``tip`` and ``metacarpal`` node or None."""

    name: str
    joints: tuple[int, int, int]
    tip: int | None = None
    metacarpal: int | None = None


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

    def rotated_nodes(self) -> list[int]:
        """The 15 rotated joints in hand order."""
        return [j for f in self.fingers for j in f.joints]

    def finger_nodes(self, f: int, scene: Any) -> list[int]:
        """Nodes whose skin counts as finger ``f``: its joints, tip and anything between/below them."""
        fm = self.fingers[f]
        out = set(fm.joints)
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
        where the mapping has none (NaN if neither)."""
        out = np.full((21, 3), np.nan)
        out[0] = world[self.wrist]
        for f, fm in enumerate(self.fingers):
            for j in range(3):
                out[1 + 4 * f + j] = world[fm.joints[j]]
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
@dataclass
class _Candidate:
    side: str | None
    convention: str
    wrist: int | None = None
    parts: dict[str, list[tuple[int, BoneName]]] = field(default_factory=dict)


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


def _collect_vrm(scene: Any) -> list[_Candidate]:
    hum: dict[str, int] = dict(getattr(scene, "vrm_humanoid", {}) or {})
    if not hum:
        return []
    out: dict[str, _Candidate] = {}
    for bone, node in hum.items():
        hit = parse_bone(bone)
        if hit is None or hit.side is None:
            continue
        cand = out.setdefault(hit.side, _Candidate(hit.side, "vrm"))
        if hit.role == "wrist":
            cand.wrist = int(node)
        elif hit.finger is not None:
            cand.parts.setdefault(hit.finger, []).append((int(node), hit))
    return list(out.values())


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


def _mapping_from_candidate(scene: Any, cand: _Candidate) -> tuple[dict[str, Any] | None, list[str]]:
    """Fingers of one named hand, or None with what is missing."""
    missing: list[str] = []
    fingers: list[FingerMapping] = []
    flat_any = False
    notes: list[str] = []
    world = scene.world_rest[:, :3, 3]
    wrist_pos = world[cand.wrist] if cand.wrist is not None else None
    mesh_nodes = _mesh_nodes(scene)
    for fname in FINGER_KEYS:
        items = cand.parts.get(fname, [])
        joints = [(i, b) for i, b in items if b.role == "joint"]
        metas = [(i, b) for i, b in items if b.role == "meta"]
        tips = [(i, b) for i, b in items if b.role == "tip"]
        ordered, flat = _order_chain(scene, joints, wrist_pos) if joints else ([], False)
        flat_any = flat_any or flat
        meta: int | None = metas[0][0] if metas else None
        if fname == "thumb":
            if len(ordered) > 3:
                notes.append(f"thumb: {len(ordered)} named joints; the three nearest the tip are used")
                ordered = ordered[-3:]
        elif len(ordered) > 3:
            meta = ordered[0] if meta is None else meta
            notes.append(f"{fname}: {len(ordered)} named joints; the first is treated as a metacarpal")
            ordered = ordered[-3:]
        if len(ordered) < 3:
            have = [scene.names[i] for i in ordered]
            missing.append(f"{fname} ({len(ordered)} of 3 joints{': ' + ', '.join(have) if have else ''})")
            continue
        tip: int | None = None
        if tips:  # the shallowest (Mixamo ``Index4`` rather than its ``Index4_end`` child, §1.2)
            tip = min(tips, key=lambda it: (_depth(scene.parents, it[0]), it[1].ordinal))[0]
        elif not flat:
            tip = _tip_child(scene, ordered[-1], mesh_nodes)
        fingers.append(FingerMapping(fname, (ordered[0], ordered[1], ordered[2]), tip, meta))
    if missing:
        return None, missing
    return {"fingers": fingers, "flat": flat_any, "notes": notes}, []


def _tip_child(scene: Any, dip: int, mesh_nodes: set[int]) -> int | None:
    """An unmapped child of the DIP that is a leaf (``…_end``, ``…Nub`` or a lone leaf joint)."""
    kids = [k for k in scene.children(dip) if k not in mesh_nodes]
    leafs = [k for k in kids if not scene.children(k)]
    named = [k for k in leafs if looks_like_end(str(scene.names[k]))]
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


def _topological_hands(scene: Any) -> list[dict[str, Any]]:
    """Nodes with ≥ 5 child chains of ≥ 3 joints, fingers identified by geometry."""
    world = scene.world_rest[:, :3, 3]
    mesh_nodes = _mesh_nodes(scene)
    out: list[dict[str, Any]] = []
    used: set[int] = set()
    for w in range(len(scene.names)):
        if w in mesh_nodes or w in used:
            continue
        chains = [_longest_path(scene, c, mesh_nodes) for c in scene.children(w) if c not in mesh_nodes]
        chains = [c for c in chains if len(c) >= 3]
        if len(chains) < 5:
            continue
        if len(chains) > 5:  # keep the five longest-reaching (drop helpers)
            chains.sort(key=lambda c: -float(np.linalg.norm(world[c[-1]] - world[w])))
            chains = chains[:5]
        wpos = world[w]
        # the thumb: the most isolated chain — its nodes' nearest neighbours among the other chains' nodes at
        # the same depth are farthest (the four long fingers run side by side)
        levels = np.array([[world[c[k]] for k in range(3)] for c in chains])  # (5, 3, 3)
        isolation = np.zeros(5)
        for k in range(3):
            d = np.linalg.norm(levels[:, None, k] - levels[None, :, k], axis=-1)
            np.fill_diagonal(d, np.inf)
            isolation += d.min(axis=1) / (np.median(d[np.isfinite(d)]) + 1e-300)
        thumb = int(np.argmax(isolation))
        # long chains of 4: [meta, MCP, PIP, DIP] when the root sits near the wrist, else [MCP, PIP, DIP, tip]
        near = []
        for i, c in enumerate(chains):
            if i != thumb and len(c) == 4:
                first = float(np.linalg.norm(world[c[1]] - world[c[0]])) + 1e-300
                near.append(float(np.linalg.norm(world[c[0]] - wpos)) / first < 0.6)
        meta_of_4 = bool(near) and sum(near) * 2 > len(near)
        parsed = []
        for i, c in enumerate(chains):
            meta = None
            if i != thumb and (len(c) >= 5 or (len(c) == 4 and meta_of_4)):
                meta, c = c[0], c[1:]
            elif i == thumb and len(c) >= 5:
                c = c[1:]  # a carpal helper above the CMC
            tip = c[3] if len(c) >= 4 else None
            parsed.append((meta, c[:3], tip))
        roots = np.array([world[p[1][0]] for p in parsed])
        rest = [i for i in range(5) if i != thumb]
        centre = roots[rest].mean(axis=0)
        fwd = centre - wpos
        fwd /= np.linalg.norm(fwd) + 1e-300
        across = roots[thumb] - centre
        across -= np.dot(across, fwd) * fwd
        proj = {i: float(np.dot(roots[i] - centre, across)) for i in rest}
        order = sorted(rest, key=lambda i: -proj[i])  # index (thumb side) → pinky
        names = {"index": order[0], "middle": order[1], "ring": order[2], "pinky": order[3], "thumb": thumb}
        fingers = []
        for fname in FINGER_KEYS:
            meta, js, tip = parsed[names[fname]]
            if fname == "thumb" and meta is not None:
                meta = None  # a thumb chain of 5: the first node is a carpal helper, not a finger joint
            fingers.append(FingerMapping(fname, (js[0], js[1], js[2]), tip, meta))
        used.update(n for c in chains for n in c)
        out.append(
            {"wrist": w, "fingers": fingers, "flat": False, "notes": ["found by topology (no name table)"]}
        )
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
    vrm_sides = set()
    for cand in candidates:
        m, missing = _mapping_from_candidate(scene, cand)
        if m is not None:
            found.append(_to_mapping(scene, cand, m))
            vrm_sides.add(cand.side)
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
        for t in _topological_hands(scene):
            if any(j in taken for f in t["fingers"] for j in f.joints):
                continue
            cand = _Candidate(None, "topology", t["wrist"])
            found.append(_to_mapping(scene, cand, t))
    if not found:
        detail = (
            "; ".join(problems) if problems else "no wrist with five finger chains (≥ 3 joints each) found"
        )
        raise HandNotFoundError(f"no usable hand: {detail}")

    # sides: geometry confirms names; side-less hands take the geometry, then hints
    out: dict[str, HandMapping] = {}
    for h in found:
        pos = h.positions(world)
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
        wrist = _common_ancestor(scene, [f.joints[0] for f in fingers])
        if wrist is None:
            raise HandNotFoundError(
                "hand without a wrist: the finger roots share no ancestor and no node is a wrist"
            )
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
