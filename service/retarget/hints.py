"""What to tell a client whose motion cannot do what it meant: a pose for the other hand, a clip that moves
no finger. The pipeline calls these; each returns text for an error or a warning and changes nothing."""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence

from service.retarget.errors import RetargetInputError
from service.retarget.rig import Rig

#: left ↔ right spellings in node names: ``_L``/``_R``, ``.L``, ``l_``/``r_``, ``Left``/``Right``, `` L ``
_SIDE_TOKENS = [
    (re.compile(r"(?<=[_.\-])([LlRr])$"), {"L": "R", "R": "L", "l": "r", "r": "l"}),
    (re.compile(r"^([LlRr])(?=[_.\- ])"), {"L": "R", "R": "L", "l": "r", "r": "l"}),
    (re.compile(r"(?<=\s)([LR])(?=\s)"), {"L": "R", "R": "L"}),
    (re.compile(r"(Left|Right|left|right|LEFT|RIGHT)"), {
        "Left": "Right", "Right": "Left", "left": "right", "right": "left", "LEFT": "RIGHT", "RIGHT": "LEFT",
    }),
]  # fmt: skip


def other_side(name: str) -> str | None:
    """``name`` with its side swapped (``Index_Proximal_L`` → ``Index_Proximal_R``), or None without one."""
    for pattern, swap in _SIDE_TOKENS:
        m = pattern.search(name)
        if m:
            return name[: m.start(1)] + swap[m.group(1)] + name[m.end(1) :]
    return None


def other_hand_hint(rig: Rig, unknown: Sequence[str]) -> str:
    """For nodes the source rig lacks: a hint when most of them are the other hand's spelling of its nodes
    (a right-hand pose sent for a left-hand rig), else ''."""
    names = set(rig.tree.names)
    swapped = [other_side(n) for n in unknown]
    if not unknown or sum(1 for n in swapped if n in names) * 2 < len(unknown):
        return ""
    sides = sorted(rig.hands)
    has = f"its {' and '.join(sides)} hand{'s' if len(sides) > 1 else ''}" if sides else "no registered hand"
    example = next(n for n in swapped if n in names)
    return (
        f"; they are the other hand's names of this rig's nodes ({unknown[0]!r} ↔ {example!r}): the pose is "
        f"for the other hand, and this rig has {has}; send the pose for that side (for a pose file such as "
        "motions/godot-xr-hand-poses, poses[side][name]), or mirror with 'hands'"
    )


def finger_nodes(rig: Rig, side: str) -> set[str]:
    """Names of the nodes whose rotation moves a finger of ``side``: each finger joint and the nodes between
    it and the wrist (metacarpals, palm nodes), the wrist itself excluded (it moves the whole hand)."""
    hand = rig.hands[side]
    parents, names = rig.tree.parents, rig.tree.names
    wrist = int(hand.nodes.joint_nodes[0])
    out: set[str] = set()
    for node in hand.nodes.joint_nodes[1:]:
        m = int(node)
        while m >= 0 and m != wrist and names[m] not in out:
            out.add(names[m])
            m = int(parents[m])
    return out


def check_motion(source: Rig, moved: Iterable[str], pairs: Sequence[tuple[str, str]]) -> list[str]:
    """Check the motion's node names (``moved``) against the source rig before any work.

    :class:`RetargetInputError` for names the rig lacks (with :func:`other_hand_hint`) and for a motion that
    moves no finger of any source hand retargeted (nothing to do); returns a warning for each source hand
    whose fingers it does not move while it moves another's."""
    moved = set(moved)
    index = set(source.tree.names)
    unknown = sorted(n for n in moved if n not in index)
    if unknown:
        shown = ", ".join(repr(n) for n in unknown[:10])
        raise RetargetInputError(
            f"rotations name nodes the source rig does not have: {shown}" + other_hand_hint(source, unknown)
        )
    idle = [s for s, _ in dict.fromkeys(pairs) if not moved & finger_nodes(source, s)]
    if not idle:
        return []
    named = ", ".join(repr(n) for n in sorted(moved)[:5]) or "no node"
    if len(idle) == len({s for s, _ in pairs}):
        hands = " and ".join(idle)
        raise RetargetInputError(
            f"the motion moves no finger of the source's {hands} hand (it animates {named}): "
            "there is nothing to retarget; name the finger joints' nodes in motion.rotations "
            f"(GET /v1/rigs/<source> lists them under hands.{idle[0]}.fingers)"
        )
    return [f"the motion moves no finger of the source's {s} hand: its fingers stay at rest" for s in idle]
