"""Conversions between a rig's glTF node-local rotations and the method's hand-local rotations.

The method (spec §0.2, §2.7) works with *hand-local* rotations ``L_h``: the rotation of hand joint ``h``
relative to its rest pose, in world-aligned (BVH-style) frames, relative to its hand parent, with the wrist
forced to the identity. A glTF rig stores node-local rotations ``q_n`` whose rest values are arbitrary. With
``W_n`` the rest world rotation of node ``n`` and ``A_n = G_n W_nᵀ`` its world rotation delta from rest:

    L_h = A_{node(parent(h))}ᵀ A_{node(h)}         (A of the wrist := I)
    q_n = W_pᵀ A_pᵀ A_n W_n                        (p = the node parent of n)

Nodes that are not hand joints (metacarpals, helper bones) inherit the delta of their parent, so for the long
fingers' MCP the metacarpal's motion is folded into the MCP, as §1.1 prescribes. Tips never rotate.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from service.geometry import native
from service.geometry.hand import HAND_PARENTS, ROTATED
from service.geometry.quat import matrix_to_quat, quat_to_matrix

Array = NDArray[np.float64]


@dataclass(frozen=True)
class NodeTree:
    """A rig's node hierarchy at rest.

    ``names``: (N,) str; ``parents``: (N,) int, −1 for roots (any order, no cycles);
    ``rest_rotation``: (N, 4) float64 xyzw node-local rest rotations; ``world_rest``: (N, 4, 4) float64 rest
    world matrices (file units and axes, column vectors).
    """

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    rest_rotation: Array
    world_rest: Array

    def rest_world_rotations(self) -> Array:
        """(N, 3, 3) rest world rotations composed from node-local rest rotations (scale ignored).

        Computed once per tree (read-only array)."""
        return self._rest_world

    @cached_property
    def _rest_world(self) -> Array:
        local = quat_to_matrix(self.rest_rotation)
        world = np.zeros_like(local)
        done = np.zeros(len(self.names), dtype=bool)
        for n in range(len(self.names)):
            chain = []
            m = n
            while m >= 0 and not done[m]:
                chain.append(m)
                m = int(self.parents[m])
            for c in reversed(chain):
                p = int(self.parents[c])
                world[c] = local[c] if p < 0 else world[p] @ local[c]
                done[c] = True
        world.flags.writeable = False
        return world


@dataclass(frozen=True)
class HandNodes:
    """Where the 21 hand-order joints (spec §1.1) of one hand live in the node tree.

    ``joint_nodes``: (21,) int node index per hand joint, −1 for a tip with no node (synthesised), a virtual
    joint and every joint of an absent finger (neither is ever rotated: hand-local identity on a source, no
    output on a target); ``flat``: the finger joints are not parented along the finger (WebXR-style), so
    poses need translations; ``held``: nodes of zero-length bones merged into their neighbour, written at
    their rest rotation in every answer (the neighbour carries the motion).
    """

    joint_nodes: NDArray[np.int64]
    flat: bool = False
    held: tuple[int, ...] = ()


def _parent_joint(hand: HandNodes, h: int) -> int:
    """The nearest hand-order ancestor of joint ``h`` that has a node (the wrist at worst)."""
    p = int(HAND_PARENTS[h])
    while p > 0 and hand.joint_nodes[p] < 0:
        p = int(HAND_PARENTS[p])
    return p


def at_rest(L: Array, fingers: tuple[int, ...]) -> Array:
    """``L (T, 21, 3, 3)`` with the joints of ``fingers`` (hand order) at the identity (a copy if any)."""
    if not fingers:
        return L
    out = L.copy()
    for f in fingers:
        out[:, 1 + 4 * f : 5 + 4 * f] = np.eye(3)
    return out


def fold_virtual(L: Array, hand: HandNodes, rest_offsets: Array, absent: tuple[int, ...] = ()) -> Array:
    """``L (T, 21, 3, 3)`` as the rig's nodes can pose it: each virtual last joint (a present finger's DIP/IP
    without a node, ``joint_nodes`` −1) at the identity, its parent turned by the least rotation that keeps
    the direction from the parent to the fingertip (``rest_offsets (21, 3)``, the model's). A copy if any."""
    virtual = [
        int(h) for h in ROTATED if hand.joint_nodes[h] < 0 and (h - 1) // 4 not in absent and (h - 1) % 4 == 2
    ]
    if not virtual:
        return L
    out = L.copy()
    for h in virtual:
        p = int(HAND_PARENTS[h])
        u = rest_offsets[h] + rest_offsets[h + 1]  # (3,): parent → tip, the joint straight
        v = rest_offsets[h] + L[:, h] @ rest_offsets[h + 1]  # (T, 3): parent → tip, the joint bent
        un = u / np.linalg.norm(u)
        vn = v / np.linalg.norm(v, axis=-1, keepdims=True)
        q = np.concatenate([np.cross(un, vn), (1.0 + vn @ un)[:, None]], axis=-1)  # half-way: u → v
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        out[:, p] = L[:, p] @ quat_to_matrix(q)
        out[:, h] = np.eye(3)
    return out


def _chain_nodes(tree: NodeTree, hand: HandNodes) -> list[int]:
    """The hand's joint nodes and all their ancestors, parents before children."""
    depth: dict[int, int] = {}
    for node in hand.joint_nodes[hand.joint_nodes >= 0]:
        chain: list[int] = []
        m = int(node)
        while m >= 0 and m not in depth:
            chain.append(m)
            m = int(tree.parents[m])
        base = -1 if m < 0 else depth[m]
        for i, c in enumerate(reversed(chain)):
            depth[c] = base + 1 + i
    return sorted(depth, key=lambda c: depth[c])


def hand_local_rotations(tree: NodeTree, hand: HandNodes, node_rot: dict[int, Array], frames: int) -> Array:
    """Hand-local rotations of one hand from node-local rotations.

    ``node_rot``: node index → (T, 4) float64 xyzw node-local rotations (missing nodes stay at rest); the
    motion of the wrist and of the nodes above it cancels out. Returns ``L``: (T, 21, 3, 3) float64; the
    wrist and the tips are the identity. Frame by frame in the compiled kernel (:func:`service.geometry.
    native.hand_local`: along the chain of the hand's nodes and their ancestors, ``G_n = G_p q_n`` and
    ``A_n = G_n W_nᵀ``, then ``L_h`` as above).
    """
    chain = _chain_nodes(tree, hand)
    position = {n: i for i, n in enumerate(chain)}
    animated = [n for n in chain if n in node_rot]
    slot = {n: i for i, n in enumerate(animated)}
    posed = np.stack([node_rot[n] for n in animated]) if animated else np.zeros((0, frames, 4))
    L = np.zeros((frames, 21, 3, 3))
    L[:] = np.eye(3)
    joints = [h for h in ROTATED if hand.joint_nodes[h] >= 0]  # virtual and absent joints stay I
    L[:, joints] = native.hand_local(
        frames,
        np.array([position.get(int(tree.parents[n]), -1) for n in chain]),
        np.array([slot.get(n, -1) for n in chain]),
        posed,
        quat_to_matrix(tree.rest_rotation[chain]),
        tree.rest_world_rotations()[chain],
        np.array([position[int(hand.joint_nodes[_parent_joint(hand, h)])] for h in joints]),
        np.array([position[int(hand.joint_nodes[h])] for h in joints]),
    )
    return L


def node_rotations(tree: NodeTree, hand: HandNodes, L: Array) -> dict[int, Array]:
    """Node-local rotations that pose one hand with hand-local rotations ``L`` (inverse of the above).

    ``L``: (T, 21, 3, 3) float64. Returns node index → (T, 4) float64 xyzw (C-contiguous) for the rotated
    finger joints that have nodes (15 on a five-fingered hand) and, at their rest rotation, the ``held``
    nodes; every other node (wrist and the nodes above it, metacarpals, tips) stays at rest. All joints at
    once, joint-major: the deltas level by level along the fingers, then one product chain.
    """
    rest_world = tree.rest_world_rotations()
    frames = L.shape[0]
    by_joint = np.swapaxes(L, 0, 1)  # (21, T, 3, 3) view
    delta = np.zeros((21, frames, 3, 3))  # each joint's world delta from rest; the wrist's is I
    delta[0] = np.eye(3)
    for level in range(4):  # the joints `level` steps from the wrist along the fingers (HAND_PARENTS)
        joints = slice(1 + level, 21, 4)
        delta[joints] = (delta[0:1] if level == 0 else delta[level:21:4]) @ by_joint[joints]
    nodes, ancestors = _rotated_nodes(tree, hand)
    with_nodes = np.asarray(ROTATED)[hand.joint_nodes[ROTATED] >= 0]
    parents = tree.parents[nodes]
    local = (
        np.swapaxes(rest_world[parents], -1, -2)[:, None]
        @ np.swapaxes(delta[ancestors], -1, -2)
        @ delta[with_nodes]
        @ rest_world[nodes][:, None]
    )  # (15, T, 3, 3)
    quats = matrix_to_quat(local)  # (15, T, 4): each joint's quaternions contiguous
    out = {int(node): quats[i] for i, node in enumerate(nodes)}
    for node in hand.held:
        out[int(node)] = np.ascontiguousarray(np.broadcast_to(tree.rest_rotation[node], (frames, 4)))
    return out


def _rotated_nodes(tree: NodeTree, hand: HandNodes) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The nodes of the 15 rotated joints, and for each the hand joint whose delta its node parent carries:
    helper nodes inherit the nearest joint's, and nodes above the hand (the common parent of a flat hand)
    stay at rest like the wrist (joint 0)."""
    joint_of_node = {int(n): h for h, n in enumerate(hand.joint_nodes) if n >= 0}
    nodes = hand.joint_nodes[ROTATED].astype(np.int64)
    nodes = nodes[nodes >= 0]
    ancestors = []
    for node in nodes:
        ancestor = int(tree.parents[node])
        while ancestor >= 0 and ancestor not in joint_of_node:
            ancestor = int(tree.parents[ancestor])
        ancestors.append(joint_of_node[ancestor] if ancestor >= 0 else 0)
    return nodes, np.array(ancestors, dtype=np.int64)


def node_translations(tree: NodeTree, hand: HandNodes, pos: Array) -> dict[int, Array]:
    """Node-local translations of a flat hand's joint nodes for hand positions ``pos``.

    ``pos``: (T, 21, 3) float64 hand-FK positions relative to the wrist, in the rig's world axes and units.
    Each joint node's parent must be unanimated (it stays at rest). Returns node → (T, 3) float64.
    """
    out: dict[int, Array] = {}
    wrist = int(hand.joint_nodes[0])
    wrist_pos = tree.world_rest[wrist, :3, 3]
    for h in range(1, 21):
        node = int(hand.joint_nodes[h])
        if node < 0:
            continue
        parent_inv = np.linalg.inv(tree.world_rest[int(tree.parents[node])])
        world = wrist_pos + pos[:, h]  # (T, 3)
        out[node] = world @ parent_inv[:3, :3].T + parent_inv[:3, 3]
    return out
