"""Hand-bone name tables (ecosystem survey §1.4): node name → (side, finger, role, ordinal).

One regular expression per convention; :func:`parse_bone` tries them in order and returns a
:class:`BoneName` or None. Roles:

* ``"wrist"``: the hand root (``mixamorig:LeftHand``, ``hand_l``, ``Wrist_L``, ``Bip01 L Hand`` ...);
* ``"meta"``: a long finger's metacarpal (not a finger joint, §1.1; skipped);
* ``"joint"``: a rotated finger joint; ``ordinal`` orders joints along the finger *as the convention numbers
  them*. For the thumb every non-tip joint is a ``"joint"`` (the thumb's metacarpal *is* its CMC, thumb
  joint 0); which three are used is decided by the chain (:mod:`service.rigs.handfind`), not by the
  string — VRM 0.x ``ThumbProximal`` and VRM 1.0 ``ThumbMetacarpal`` are the same joint;
* ``"tip"``: an end / leaf / nub joint.

``side`` is ``"left"``, ``"right"`` or None (WebXR names carry no side). Names are matched after
stripping namespaces (``mixamorig:``, ``mixamorig1:``, ``Armature|``, any ``ns:``) and, for Mixamo,
the colon-less ``mixamorig`` prefix of three.js exports.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

Role = Literal["wrist", "meta", "joint", "tip"]
SideName = Literal["left", "right"]

FINGER_KEYS: tuple[str, ...] = ("middle", "ring", "pinky", "index", "thumb")
"""Hand order (§1.1)."""

CONVENTIONS: tuple[str, ...] = (
    "mixamo",
    "ue",
    "rigify",
    "makehuman",
    "webxr",
    "openxr",
    "ultraleap",
    "biped",
    "humanoid",
)


@dataclass(frozen=True)
class BoneName:
    """What a node name says: ``side`` (or None), ``finger`` (hand-order key) or None for the wrist."""

    convention: str
    side: SideName | None
    finger: str | None
    role: Role
    ordinal: int = 0


_FINGER_WORD = {
    "thumb": "thumb",
    "index": "index",
    "middle": "middle",
    "ring": "ring",
    "pinky": "pinky",
    "pinkie": "pinky",
    "little": "pinky",
}


def _side(token: str) -> SideName:
    return "left" if token.lower().startswith("l") else "right"


def _strip(name: str) -> str:
    n = name.strip()
    for sep in ("|", ":"):
        if sep in n:
            n = n.rsplit(sep, 1)[1]
    return n


# --------------------------------------------------------------------------------------------------- parsers
_MIXAMO = re.compile(
    r"^(?:mixamorig\d*)?(left|right)hand(?:(thumb|index|middle|ring|pinky)(\d)(_end)?)?$", re.I
)


def _mixamo(raw: str) -> BoneName | None:
    n = _strip(raw)
    m = _MIXAMO.match(n)
    if not m:
        return None
    side = _side(m.group(1))
    if m.group(2) is None:
        return BoneName("mixamo", side, None, "wrist")
    finger = _FINGER_WORD[m.group(2).lower()]
    k = int(m.group(3))
    if m.group(4) or k >= 4:
        return BoneName("mixamo", side, finger, "tip", k)
    if k == 0:
        return BoneName("mixamo", side, finger, "joint" if finger == "thumb" else "meta", 0)
    return BoneName("mixamo", side, finger, "joint", k)


# UE/Quaternius/MPFB game-engine names are lower case; case-sensitive so ``Thumb_Metacarpal_L`` stays OpenXR
_UE = re.compile(r"^(thumb|index|middle|ring|pinky)_(?:(\d\d)(_leaf)?|(metacarpal))[._]([lLrR])$")
_UE_WRIST = re.compile(r"^hand[._]([lLrR])$")


def _ue(raw: str) -> BoneName | None:
    n = _strip(raw)
    m = _UE_WRIST.match(n)
    if m:
        return BoneName("ue", _side(m.group(1)), None, "wrist")
    m = _UE.match(n)
    if not m:
        return None
    side = _side(m.group(5))
    finger = _FINGER_WORD[m.group(1).lower()]
    if m.group(4):
        return BoneName("ue", side, finger, "joint" if finger == "thumb" else "meta", 0)
    k = int(m.group(2))
    if m.group(3) or k >= 4:
        return BoneName("ue", side, finger, "tip", k)
    return BoneName("ue", side, finger, "joint", k)


_RIGIFY = re.compile(r"^(?:DEF-)?(?:f_)?(thumb|index|middle|ring|pinky)\.(\d\d)[._-](L|R)(?:\.\d+)?$", re.I)
_RIGIFY_PALM = re.compile(r"^(?:DEF-)?palm\.(\d\d)[._-](L|R)(?:\.\d+)?$", re.I)
_RIGIFY_WRIST = re.compile(r"^(?:DEF-)?hand[._-](L|R)$", re.I)
_PALM_FINGER = {1: "index", 2: "middle", 3: "ring", 4: "pinky"}


def _rigify(raw: str) -> BoneName | None:
    n = _strip(raw)
    if re.match(r"^(ORG|MCH|VIS|WGT|tweak|ik|fk)[-_]", n, re.I):
        return None
    m = _RIGIFY_WRIST.match(n)
    if m:
        return BoneName("rigify", _side(m.group(1)), None, "wrist")
    m = _RIGIFY_PALM.match(n)
    if m and int(m.group(1)) in _PALM_FINGER:
        return BoneName("rigify", _side(m.group(2)), _PALM_FINGER[int(m.group(1))], "meta", 0)
    m = _RIGIFY.match(n)
    if not m:
        return None
    k = int(m.group(2))
    finger = _FINGER_WORD[m.group(1).lower()]
    role: Role = "tip" if k >= 4 else "joint"
    return BoneName("rigify", _side(m.group(3)), finger, role, k)


_MH = re.compile(r"^finger([1-5])-([1-4])[._-](L|R)$", re.I)
_MH_META = re.compile(r"^metacarpal([1-4])[._-](L|R)$", re.I)
_MH_WRIST = re.compile(r"^(?:wrist|hand)[._-]([LR])$")  # lower case: "Wrist_L" is OpenXR
_MH_FINGER = {1: "thumb", 2: "index", 3: "middle", 4: "ring", 5: "pinky"}


def _makehuman(raw: str) -> BoneName | None:
    n = _strip(raw)
    m = _MH_WRIST.match(n)
    if m:
        return BoneName("makehuman", _side(m.group(1)), None, "wrist")
    m = _MH_META.match(n)
    if m:
        return BoneName("makehuman", _side(m.group(2)), _PALM_FINGER[int(m.group(1))], "meta", 0)
    m = _MH.match(n)
    if not m:
        return None
    k = int(m.group(2))
    role: Role = "tip" if k >= 4 else "joint"
    return BoneName("makehuman", _side(m.group(3)), _MH_FINGER[int(m.group(1))], role, k)


_WEBXR = re.compile(
    r"^(?:(left|right)[-_])?(thumb|index-finger|middle-finger|ring-finger|pinky-finger)-"
    r"(metacarpal|phalanx-proximal|phalanx-intermediate|phalanx-distal|tip)$",
    re.I,
)
_WEBXR_WRIST = re.compile(r"^(?:(left|right)[-_])?wrist$", re.I)
_WEBXR_PART = {
    "metacarpal": 0,
    "phalanx-proximal": 1,
    "phalanx-intermediate": 2,
    "phalanx-distal": 3,
    "tip": 4,
}


def _webxr(raw: str) -> BoneName | None:
    n = _strip(raw)
    m = _WEBXR_WRIST.match(n)
    if m:
        return BoneName("webxr", _side(m.group(1)) if m.group(1) else None, None, "wrist")
    m = _WEBXR.match(n)
    if not m:
        return None
    side = _side(m.group(1)) if m.group(1) else None
    finger = _FINGER_WORD[m.group(2).split("-")[0].lower()]
    k = _WEBXR_PART[m.group(3).lower()]
    if k == 4:
        return BoneName("webxr", side, finger, "tip", 4)
    if k == 0 and finger != "thumb":
        return BoneName("webxr", side, finger, "meta", 0)
    return BoneName("webxr", side, finger, "joint", k)


_OPENXR = re.compile(
    r"^(?:xr_hand_joint_)?(?:(left|right|l|r)_)?(thumb|index|middle|ring|little|pinky)_"
    r"(metacarpal|proximal|intermediate|distal|tip)(?:_ext)?(?:[._-](l|r|left|right))?$",
    re.I,
)
_OPENXR_WRIST = re.compile(
    r"^(?:xr_hand_joint_)?(?:(left|right|l|r)_)?wrist(?:_ext)?(?:[._-](l|r|left|right))?$", re.I
)
_PART = {"metacarpal": 0, "proximal": 1, "intermediate": 2, "distal": 3, "tip": 4}


def _openxr(raw: str) -> BoneName | None:
    n = _strip(raw)
    m = _OPENXR_WRIST.match(n)
    if m:
        tok = m.group(1) or m.group(2)
        return BoneName("openxr", _side(tok) if tok else None, None, "wrist")
    m = _OPENXR.match(n)
    if not m:
        return None
    tok = m.group(1) or m.group(4)
    side = _side(tok) if tok else None
    finger = _FINGER_WORD[m.group(2).lower()]
    k = _PART[m.group(3).lower()]
    if k == 4:
        return BoneName("openxr", side, finger, "tip", 4)
    if k == 0 and finger != "thumb":
        return BoneName("openxr", side, finger, "meta", 0)
    return BoneName("openxr", side, finger, "joint", k)


_LEAP = re.compile(r"^(L|R)_(thumb|index|middle|ring|pinky)_(meta|a|b|c|end)$", re.I)
_LEAP_WRIST = re.compile(r"^(L|R)_wrist$", re.I)
_LEAP_PART = {"meta": 0, "a": 1, "b": 2, "c": 3, "end": 4}


def _ultraleap(raw: str) -> BoneName | None:
    n = _strip(raw)
    m = _LEAP_WRIST.match(n)
    if m:
        return BoneName("ultraleap", _side(m.group(1)), None, "wrist")
    m = _LEAP.match(n)
    if not m:
        return None
    side = _side(m.group(1))
    finger = _FINGER_WORD[m.group(2).lower()]
    k = _LEAP_PART[m.group(3).lower()]
    if k == 4:
        return BoneName("ultraleap", side, finger, "tip", 4)
    if k == 0 and finger != "thumb":
        return BoneName("ultraleap", side, finger, "meta", 0)
    return BoneName("ultraleap", side, finger, "joint", k)


_BIPED = re.compile(r"^(?:.*\s)?(L|R)\s+Finger([0-4])([0-9])?(nub)?$", re.I)
_BIPED_WRIST = re.compile(r"^(?:.*\s)?(L|R)\s+Hand$", re.I)
_BIPED_FINGER = {0: "thumb", 1: "index", 2: "middle", 3: "ring", 4: "pinky"}


def _biped(raw: str) -> BoneName | None:
    n = raw.strip()
    m = _BIPED_WRIST.match(n)
    if m:
        return BoneName("biped", _side(m.group(1)), None, "wrist")
    m = _BIPED.match(n)
    if not m:
        return None
    side = _side(m.group(1))
    finger = _BIPED_FINGER[int(m.group(2))]
    if m.group(4):
        return BoneName("biped", side, finger, "tip", 9)
    k = int(m.group(3)) if m.group(3) else 0
    if k >= 3:
        return BoneName("biped", side, finger, "tip", k)
    return BoneName("biped", side, finger, "joint", k)


_HUMANOID = re.compile(
    r"^(left|right)[ _]?(thumb|index|middle|ring|little)[ _]?(metacarpal|proximal|intermediate|distal)$", re.I
)
_HUMANOID_WRIST = re.compile(r"^(left|right)[ _]?hand$", re.I)


def _humanoid(raw: str) -> BoneName | None:
    n = _strip(raw)
    m = _HUMANOID_WRIST.match(n)
    if m:
        return BoneName("humanoid", _side(m.group(1)), None, "wrist")
    m = _HUMANOID.match(n)
    if not m:
        return None
    side = _side(m.group(1))
    finger = _FINGER_WORD[m.group(2).lower()]
    k = _PART[m.group(3).lower()]
    if k == 0 and finger != "thumb":
        return BoneName("humanoid", side, finger, "meta", 0)
    return BoneName("humanoid", side, finger, "joint", k)


_PARSERS: tuple[Callable[[str], BoneName | None], ...] = (
    _mixamo,
    _ue,
    _biped,
    _ultraleap,
    _makehuman,
    _webxr,
    _openxr,
    _humanoid,
    _rigify,
)


def parse_bone(name: str) -> BoneName | None:
    """The first convention whose table matches ``name`` (see the module docstring), else None."""
    if not name or "$AssimpFbx$" in name:
        return None
    for parser in _PARSERS:
        hit = parser(name)
        if hit is not None:
            return hit
    return None


_END_WORDS = re.compile(r"(end|nub|tip|leaf)(_\d+)?$", re.I)


def looks_like_end(name: str) -> bool:
    """Names such as ``…4_end``, ``…Nub``, ``…_tip``, ``…_leaf`` (tip candidates among unmapped children)."""
    return bool(_END_WORDS.search(_strip(name)))


_SIDE_HINT = re.compile(r"(?:^|[^a-z])(l|r|left|right)(?:[^a-z]|$)|^(left|right)|(left|right)$", re.I)


def side_hint(name: str) -> SideName | None:
    """A side suggested by a free-form name (``l_handMeshNode``, ``Hand_Left``), or None."""
    n = _strip(name)
    m = _SIDE_HINT.search(n)
    if not m:
        low = n.lower()
        if "left" in low and "right" not in low:
            return "left"
        if "right" in low and "left" not in low:
            return "right"
        return None
    tok = next(g for g in m.groups() if g)
    return _side(tok)
