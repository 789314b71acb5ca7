"""The pipeline's view of a rig: its node tree and its hands (from a stored rig record)."""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from service.geometry.canonical import static_input
from service.geometry.hand import HandModel
from service.retarget.nodes import HandNodes, NodeTree

if TYPE_CHECKING:
    from service.rigs.register import RigRecord


@dataclass(frozen=True)
class RigHand:
    """One registered hand: the method's cached model and where its joints are in the rig's nodes."""

    model: HandModel
    nodes: HandNodes

    @cached_property
    def static(self) -> NDArray[np.float32]:
        """(243,) float32: the network's static input for this hand as a target (§10.2), computed once."""
        out: NDArray[np.float32] = static_input(self.model).astype(np.float32)
        out.flags.writeable = False
        return out


@dataclass(frozen=True)
class Rig:
    """What the pipeline needs of a registered rig: its node tree and its hands by side."""

    tree: NodeTree
    hands: dict[str, RigHand]


#: id(record) -> (weak reference to the record, its Rig); entries go when the record is collected
_CACHE: dict[int, tuple[weakref.ref[RigRecord], Rig]] = {}
_LOCK = threading.RLock()  # re-entrant: a weakref callback may run (GC) while a thread holds it


def rig_from_record(record: RigRecord) -> Rig:
    """Node tree and per-side hands (HandModel + joint nodes) of a registered rig; nothing is re-annotated.

    The result is cached for as long as ``record`` is alive (records are treated as immutable: a changed rig
    is a new record, as :func:`service.rigs.register.apply_override` returns one), so a worker that keeps
    its parsed records builds each rig's hand models once, not once per request.
    """
    key = id(record)
    with _LOCK:
        hit = _CACHE.get(key)
        if hit is not None and hit[0]() is record:
            return hit[1]
    rig = _build(record)
    try:
        ref = weakref.ref(record, _forgetter(key))
    except TypeError:  # not weak-referenceable: no caching
        return rig
    with _LOCK:
        _CACHE[key] = (ref, rig)
    return rig


def _forgetter(key: int) -> Callable[[weakref.ref[RigRecord]], None]:
    def forget(_: weakref.ref[RigRecord]) -> None:
        with _LOCK:
            hit = _CACHE.get(key)
            if hit is not None and hit[0]() is None:
                del _CACHE[key]

    return forget


def _build(record: RigRecord) -> Rig:
    names = tuple(record.nodes.names)
    tree = NodeTree(
        names=names,
        parents=np.asarray(record.nodes.parents, dtype=np.int64),
        rest_rotation=np.asarray(record.nodes.rotation, dtype=np.float64),
        world_rest=np.asarray(record.nodes.world, dtype=np.float64),
    )
    index = {name: i for i, name in enumerate(names)}
    hands = {}
    for side, hand in record.hands.items():
        joints = np.array([-1 if n is None else index[n] for n in hand.joint_names()], dtype=np.int64)
        model = HandModel.build(hand.rest_pos, hand.bend_axes, hand.side)
        hands[side] = RigHand(model, HandNodes(joints, flat=hand.flat))
    return Rig(tree, hands)
