"""Small glTF-style node trees around random hands, with arbitrary rest node orientations (test helpers)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from service.geometry.hand import FINGER_JOINTS, HAND_PARENTS, HandModel
from service.geometry.quat import matrix_to_quat, quat_to_matrix
from service.retarget.nodes import HandNodes, NodeTree
from service.retarget.rig import Rig, RigHand
from tests.geometry.hands import random_hand, random_rotation


def hand_rig(
    rng: np.random.Generator, side: str = "right", metacarpals: bool = False, flat: bool = False
) -> tuple[Rig, np.ndarray]:
    """A rig: root → wrist → (metacarpal →) finger chains, random rest rotations on every node.

    Returns the rig and the (N, 3) rest local translations (node-local, for the node-tree FK below).
    """
    pos, bend = random_hand(rng, side)
    pos = pos + rng.normal(size=3)  # the wrist is not at the origin
    names = ["root", "wrist"]
    parents = [-1, 0]
    world_pos = [pos[0] + rng.normal(size=3), pos[0]]
    joint_nodes = np.full(21, -1, dtype=np.int64)
    joint_nodes[0] = 1
    for f in range(5):
        parent = 1
        if metacarpals and not flat:
            names.append(f"meta{f}")
            parents.append(1)
            world_pos.append(0.5 * (pos[0] + pos[FINGER_JOINTS[f, 0]]))
            parent = len(names) - 1
        for j in range(4):
            h = int(FINGER_JOINTS[f, j])
            names.append(f"f{f}j{j}")
            parents.append(parent)
            world_pos.append(pos[h])
            joint_nodes[h] = len(names) - 1
            if not flat:
                parent = len(names) - 1
    n = len(names)
    world_rot = random_rotation(rng, (n,))
    par = np.array(parents)
    local_rot = np.array(
        [world_rot[i] if par[i] < 0 else world_rot[par[i]].T @ world_rot[i] for i in range(n)]
    )
    wp = np.array(world_pos)
    local_t = np.array(
        [wp[i] if par[i] < 0 else world_rot[par[i]].T @ (wp[i] - wp[par[i]]) for i in range(n)]
    )
    world = np.zeros((n, 4, 4))
    world[:, :3, :3], world[:, :3, 3], world[:, 3, 3] = world_rot, wp, 1.0
    tree = NodeTree(tuple(names), par, matrix_to_quat(local_rot), world)
    model = HandModel.build(pos, bend, side)
    return Rig(tree, {side: RigHand(model, HandNodes(joint_nodes, flat=flat))}), local_t


def node_fk(tree: NodeTree, local_t: np.ndarray, node_rot: dict[int, np.ndarray], frames: int) -> np.ndarray:
    """glTF FK of positions: (T, N, 3) world positions for node-local rotations (others at rest)."""
    n = len(tree.names)
    g = np.zeros((frames, n, 3, 3))
    p = np.zeros((frames, n, 3))
    for i in range(n):  # parents come first in these trees
        r = quat_to_matrix(node_rot[i]) if i in node_rot else quat_to_matrix(tree.rest_rotation[i])
        par = int(tree.parents[i])
        if par < 0:
            g[:, i], p[:, i] = r, local_t[i]
        else:
            g[:, i] = g[:, par] @ r
            p[:, i] = p[:, par] + np.einsum("tij,j->ti", g[:, par], local_t[i])
    return p


__all__ = ["HAND_PARENTS", "hand_rig", "node_fk"]


def assert_scores_close(a: dict[str, Any], b: dict[str, Any], tol: float) -> None:
    """Two retarget results' scores agree: every number to ``tol``, the same contacts with close values."""
    assert a.keys() == b.keys()
    for key, value in b.items():
        if key == "contacts":
            assert [c["pair"] for c in a[key]] == [c["pair"] for c in value]
            for got, want in zip(a[key], value, strict=True):
                numbers = {k: v for k, v in want.items() if k != "pair"}
                assert {k: got[k] for k in numbers} == pytest.approx(numbers, rel=0.0, abs=tol), got["pair"]
        else:
            assert a[key] == pytest.approx(value, rel=0.0, abs=tol), key
