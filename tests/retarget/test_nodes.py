import numpy as np
import pytest

from service.geometry.hand import ROTATED
from service.retarget.nodes import hand_local_rotations, node_rotations, node_translations
from tests.geometry.hands import random_local, random_pose
from tests.retarget.rigs import hand_rig, node_fk


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("metacarpals", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_node_rotations_pose_the_rig_like_hand_fk(seed: int, metacarpals: bool, side: str) -> None:
    rng = np.random.default_rng(seed)
    rig, local_t = hand_rig(rng, side, metacarpals=metacarpals)
    hand = rig.hands[side]
    L = random_pose(rng, hand.model, (5,))
    node_rot = node_rotations(rig.tree, hand.nodes, L)
    assert sorted(node_rot) == sorted(int(hand.nodes.joint_nodes[h]) for h in ROTATED)
    world = node_fk(rig.tree, local_t, node_rot, 5)  # (T, N, 3)
    joints = world[:, hand.nodes.joint_nodes] - world[:, hand.nodes.joint_nodes[:1]]
    # hand FK works in world-aligned frames with the wrist at rest: the same positions in the rig's axes
    _, expected = hand.model.fk(L)
    np.testing.assert_allclose(joints, expected, atol=1e-9 * hand.model.sigma)


@pytest.mark.parametrize("metacarpals", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_hand_local_and_node_rotations_are_inverse(seed: int, metacarpals: bool) -> None:
    rng = np.random.default_rng(seed)
    rig, _ = hand_rig(rng, "right", metacarpals=metacarpals)
    hand = rig.hands["right"]
    L = random_local(rng, (3,))
    back = hand_local_rotations(rig.tree, hand.nodes, node_rotations(rig.tree, hand.nodes, L), 3)
    np.testing.assert_allclose(back, L, atol=1e-12)


def test_rest_pose_is_identity() -> None:
    rig, _ = hand_rig(np.random.default_rng(7), "left", metacarpals=True)
    hand = rig.hands["left"]
    L = hand_local_rotations(rig.tree, hand.nodes, {}, 2)
    np.testing.assert_allclose(L, np.broadcast_to(np.eye(3), L.shape), atol=1e-12)


def test_metacarpal_motion_is_folded_into_the_mcp() -> None:
    rng = np.random.default_rng(3)
    rig, local_t = hand_rig(rng, "right", metacarpals=True)
    hand = rig.hands["right"]
    meta = rig.tree.names.index("meta0")
    node_rot = {meta: np.array([[0.0, 0.0, np.sin(0.2), np.cos(0.2)]])}
    L = hand_local_rotations(rig.tree, hand.nodes, node_rot, 1)
    assert not np.allclose(L[0, 1], np.eye(3))
    # the MCP cannot move in the method's hand (its offset from the wrist is fixed), but the finger's shape
    # and direction, seen from its MCP, follow the metacarpal exactly
    world = node_fk(rig.tree, local_t, node_rot, 1)
    finger = hand.nodes.joint_nodes[1:5]
    _, expected = hand.model.fk(L)
    np.testing.assert_allclose(
        world[:, finger] - world[:, finger[:1]],
        expected[:, 1:5] - expected[:, 1:2],
        atol=1e-9 * hand.model.sigma,
    )


def test_flat_hand_translations_pose_the_joints() -> None:
    rng = np.random.default_rng(11)
    rig, local_t = hand_rig(rng, "right", flat=True)
    hand = rig.hands["right"]
    L = random_pose(rng, hand.model, (4,))
    _, pos = hand.model.fk(L)
    trans = node_translations(rig.tree, hand.nodes, pos)
    moved = local_t.copy()
    for t in range(4):
        for node, value in trans.items():
            moved[node] = value[t]
        world = node_fk(rig.tree, moved, node_rotations(rig.tree, hand.nodes, L[t : t + 1]), 1)[0]
        joints = world[hand.nodes.joint_nodes] - world[hand.nodes.joint_nodes[0]]
        np.testing.assert_allclose(joints, pos[t], atol=1e-9 * hand.model.sigma)


@pytest.mark.parametrize("flat", [False, True])
def test_the_motion_of_the_wrist_and_above_cancels(flat: bool) -> None:
    rng = np.random.default_rng(5)
    rig, _ = hand_rig(rng, "left", metacarpals=not flat, flat=flat)
    hand = rig.hands["left"]
    frames = 4
    fingers = {int(n): rng.normal(size=(frames, 4)) for n in hand.nodes.joint_nodes[1:] if n >= 0}
    above = {
        n: rng.normal(size=(frames, 4))
        for n in (rig.tree.names.index("root"), int(hand.nodes.joint_nodes[0]))
    }
    L = hand_local_rotations(rig.tree, hand.nodes, fingers, frames)
    assert not np.allclose(L[:, ROTATED], np.eye(3))
    np.testing.assert_allclose(
        hand_local_rotations(rig.tree, hand.nodes, {**fingers, **above}, frames), L, atol=1e-12
    )
