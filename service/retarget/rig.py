"""The pipeline's view of a rig: its node tree and its hands (from a stored rig record)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from service.geometry.canonical import static_input
from service.geometry.hand import FINGERS, HandModel
from service.retarget.nodes import HandNodes, NodeTree, at_rest, fold_virtual
from service.rigs.pivots import COLLAPSED
from service.rigs.scene import Pivots

Array = NDArray[np.float64]

if TYPE_CHECKING:
    from service.rigs.register import RigRecord


@dataclass(frozen=True)
class RigHand:
    """One registered hand: the method's cached model and where its joints are in the rig's nodes;
    ``absent``: the hand-order indices of the fingers it lacks (rest stand-ins in ``model``, no nodes)."""

    model: HandModel
    nodes: HandNodes
    absent: tuple[int, ...] = ()

    @cached_property
    def static(self) -> NDArray[np.float32]:
        """(243,) float32: the network's static input for this hand as a target (§10.2), computed once."""
        out: NDArray[np.float32] = static_input(self.model).astype(np.float32)
        out.flags.writeable = False
        return out


@dataclass(frozen=True)
class Rig:
    """What the pipeline needs of a registered rig: its node tree and its hands by side; and how the tree's
    node-local rotations relate to the uploaded file's nodes (:mod:`service.retarget.file_nodes`):
    ``pivots`` (None: the tree is the file's), ``stale`` (a record stored before pivots were kept although
    the file had some: its rotations stay on the collapsed tree)."""

    tree: NodeTree
    hands: dict[str, RigHand]
    pivots: Pivots | None = None
    stale: bool = False

    @cached_property
    def node_index(self) -> dict[str, int]:
        """Node name → index in ``tree``, built once."""
        return {name: i for i, name in enumerate(self.tree.names)}


def rig_from_record(record: RigRecord) -> Rig:
    """Node tree and per-side hands (HandModel + joint nodes) of a registered rig; nothing is re-annotated.
    A worker keeps the result in its cache (:class:`service.tasks.state.WorkerState`), so each rig's hand
    models are built once per worker, not once per request."""
    return _build(record)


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
        held = tuple(index[n] for f in hand.fingers for n in f.merged)
        absent = tuple(f for f, finger in enumerate(hand.fingers) if finger.absent)
        hands[side] = RigHand(model, HandNodes(joints, flat=hand.flat, held=held), absent)
    pivots = record.nodes.pivots
    stale = pivots is None and any(
        w.startswith("collapsed ") and w.endswith(COLLAPSED) for w in record.warnings
    )
    return Rig(tree, hands, pivots, stale)


def as_posed(target: RigHand, L: Array, source: RigHand) -> Array:
    """A pair's result ``L (T, 21, 3, 3)`` as the target's nodes pose it: the fingers the source lacks at
    rest, virtual joints folded into their parents (:func:`~service.retarget.nodes.fold_virtual`), so that
    the scores measure what the answer shows."""
    return fold_virtual(at_rest(L, source.absent), target.nodes, target.model.rest_offsets, target.absent)


def absent_fingers(source: RigHand, target: RigHand) -> tuple[int, ...]:
    """The fingers (hand order) either hand of a pair lacks: the target's stay at rest, and the scores
    leave them out."""
    return tuple(sorted({*source.absent, *target.absent}))


def absent_warnings(source: RigHand, target: RigHand, sides: tuple[str, str]) -> list[str]:
    """What a pair's missing fingers do to the result, one warning each."""
    out = []
    for f in target.absent:
        out.append(
            f"the target's {sides[1]} hand has no {FINGERS[f]}: the source's {FINGERS[f]} motion is dropped"
        )
    for f in source.absent:
        if f not in target.absent:
            out.append(
                f"the source's {sides[0]} hand has no {FINGERS[f]}: the target's {FINGERS[f]} stays at rest"
            )
    return out
