"""The pipeline on every fixture rig: its node-local output poses the rig like the method's hand FK."""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from service.geometry.quat import quat_to_matrix
from service.retarget import Motion, retarget, rig_from_record
from service.retarget.nodes import node_rotations, node_translations
from service.rigs.register import RigRecord, register_rig
from tests.conftest import FIXTURES
from tests.geometry.hands import random_pose

RIGS = [
    "godot-xr-hand/hand_l.gltf",
    "godot-xr-hand/hand_r.gltf",
    "quaternius-superhero-male/Superhero_Male_FullBody.glb",
    "rocketbox-male-adult-01/Male_Adult_01.fbx",
    "rocketbox-male-adult-01/Male_Adult_01.assimp.glb",
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.fbx",
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb",
    "webxr-generic-hand/left.glb",
    "webxr-generic-hand/right.glb",
]
POSES = FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json"


@cache
def record(rel: str) -> RigRecord:
    path = FIXTURES / "rigs" / rel
    return register_rig(Path(path).read_bytes(), path.name)


def gltf_world_positions(
    rec: RigRecord, rotations: dict[int, np.ndarray], translations: dict[int, np.ndarray]
):
    """Full glTF FK (TRS, scale included) of one frame: (N, 3) world positions."""
    nodes = rec.nodes
    n = len(nodes.names)
    world = [None] * n
    order = sorted(range(n), key=lambda i: _depth(nodes.parents, i))
    for i in order:
        m = np.eye(4)
        m[:3, :3] = quat_to_matrix(rotations.get(i, nodes.rotation[i])) * nodes.scale[i]
        m[:3, 3] = translations.get(i, nodes.translation[i])
        p = nodes.parents[i]
        world[i] = m if p < 0 else world[p] @ m
    return np.array([w[:3, 3] for w in world])


def _depth(parents, i: int) -> int:
    d = 0
    while parents[i] >= 0:
        i, d = parents[i], d + 1
    return d


@pytest.mark.parametrize("rel", RIGS)
def test_node_rotations_pose_each_fixture_like_hand_fk(rel: str) -> None:
    rec = record(rel)
    np.testing.assert_allclose(
        gltf_world_positions(rec, {}, {}),
        rec.nodes.world[:, :3, 3],
        atol=1e-6 * np.abs(rec.nodes.world).max(),
    )
    rig = rig_from_record(rec)
    rng = np.random.default_rng(0)
    for hand in rig.hands.values():
        L = random_pose(rng, hand.model, (1,))
        rot = {k: v[0] for k, v in node_rotations(rig.tree, hand.nodes, L).items()}
        _, expected = hand.model.fk(L)
        trans = {}
        if hand.nodes.flat:
            trans = {k: v[0] for k, v in node_translations(rig.tree, hand.nodes, expected).items()}
        world = gltf_world_positions(rec, rot, trans)
        has_node = hand.nodes.joint_nodes >= 0
        got = world[hand.nodes.joint_nodes[has_node]] - world[hand.nodes.joint_nodes[0]]
        np.testing.assert_allclose(got, expected[0][has_node], atol=1e-6 * hand.model.sigma)


def godot_motion(side: str) -> Motion:
    poses = json.loads(POSES.read_text())["poses"][side]
    names = sorted({n for pose in poses.values() for n in pose})
    frames = [
        [pose.get(n, None) for n in names] for pose in poses.values()
    ]  # one frame per pose; missing nodes are filled from the rig's rest rotation below
    rec = record("godot-xr-hand/hand_l.gltf" if side == "left" else "godot-xr-hand/hand_r.gltf")
    rest = {n: rec.nodes.rotation[rec.nodes.names.index(n)].tolist() for n in names}
    rotations = {n: [f[i] if f[i] is not None else rest[n] for f in frames] for i, n in enumerate(names)}
    return Motion.parse(30.0, rotations)


@pytest.mark.parametrize("mode", ["copy", "tbs_copy"])
@pytest.mark.parametrize("rel", RIGS)
def test_godot_poses_retarget_onto_every_fixture(rel: str, mode: str) -> None:
    source = record("godot-xr-hand/hand_l.gltf")
    target = record(rel)
    result = retarget(source, target, godot_motion("left"), mode=mode)
    n_hands = len(result.scores)
    assert n_hands == 1
    assert len(result.rotations) == 15
    for q in result.rotations.values():
        assert q.shape == (result.frames, 4)
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-9)
    scores = next(iter(result.scores.values()))
    assert 0.0 < scores["s_finger"] <= 0.95 + 1e-9
    assert scores["s_finger_offdiag"] == pytest.approx(scores["s_finger"] * 400 / 380)
    if rel == "godot-xr-hand/hand_l.gltf":
        assert scores["s_finger_offdiag"] == pytest.approx(1.0)
    if target.hands.get("left") is not None and next(iter(target.hands.values())).flat:
        assert result.translations
