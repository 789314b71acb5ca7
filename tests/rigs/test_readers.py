"""The glTF/GLB/VRM reader on the fixture rigs (fixtures/rigs) and on small rigs built in code."""

from __future__ import annotations

import copy
import struct
from pathlib import Path

import numpy as np
import pytest
from gltf_factory import _Bin, minimal_gltf_json, minimal_rig, pack_glb

from service.rigs.readers import read_rig, sniff_format
from service.rigs.scene import Scene

# same location as tests/conftest.py's FIXTURES (not imported: conftest modules share one name)
FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"
RIGS = FIXTURES / "rigs"

#: fixture → (format, node count, skin joints, mesh vertices in total, world box half-size in file units)
GLTF_FIXTURES = {
    "godot-xr-hand/hand_l.gltf": ("gltf", 28, [26], 1764, 0.5),
    "godot-xr-hand/hand_r.gltf": ("gltf", 28, [26], 1764, 0.5),
    "quaternius-superhero-male/Superhero_Male_FullBody.glb": ("glb", 69, [65], 646 + 556 + 7281, 2.5),
    "rocketbox-male-adult-01/Male_Adult_01.assimp.glb": ("glb", 84, [80], 2599 + 1662 + 427, 250.0),
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb": ("glb", 28, [25], 549, 50.0),
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb": ("glb", 28, [25], 549, 50.0),
    "webxr-generic-hand/left.glb": ("glb", 30, [25], 1360, 0.5),
    "webxr-generic-hand/right.glb": ("glb", 27, [25], 1360, 0.5),
}

EXPECTED_NAMES = {
    "godot-xr-hand/hand_l.gltf": ["Index_Proximal_L", "Thumb_Metacarpal_L", "Palm_L"],
    "quaternius-superhero-male/Superhero_Male_FullBody.glb": ["index_01_l", "index_04_leaf_l", "hand_r"],
    "rocketbox-male-adult-01/Male_Adult_01.assimp.glb": [
        "Bip01 L Hand",
        "Bip01 L Finger0",
        "Bip01 R Finger42",
    ],
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb": ["L_Wrist", "L_index_a", "L_thumb_meta"],
    "webxr-generic-hand/right.glb": ["wrist", "thumb-metacarpal", "index-finger-tip"],
}


def read_fixture(rel: str) -> Scene:
    path = RIGS / rel
    return read_rig(path.read_bytes(), path.name)


def check_scene_invariants(scene: Scene) -> None:
    n = len(scene.names)
    assert len(set(scene.names)) == n
    assert scene.parents.shape == (n,) and scene.rest_translation.shape == (n, 3)
    assert scene.rest_rotation.shape == (n, 4) and scene.rest_scale.shape == (n, 3)
    assert scene.world_rest.shape == (n, 4, 4)
    np.testing.assert_allclose(np.linalg.norm(scene.rest_rotation, axis=1), 1.0, atol=1e-9)
    order = scene.topological_order()
    assert sorted(order) == list(range(n))
    pos_in_order = {node: k for k, node in enumerate(order)}
    for i, p in enumerate(scene.parents.tolist()):
        if p >= 0:
            assert pos_in_order[p] < pos_in_order[i]
            np.testing.assert_allclose(
                scene.world_rest[i], scene.world_rest[p] @ scene.local_matrices()[i], atol=1e-6 * max(1, n)
            )
    for m in scene.meshes:
        v = len(m.vertices)
        assert m.vertices.shape == (v, 3) and m.joints.shape == (v, 4) and m.weights.shape == (v, 4)
        assert m.faces.ndim == 2 and m.faces.shape[1] == 3 and m.faces.max() < v and m.faces.min() >= 0
        assert m.joints.min() >= 0 and m.joints.max() < n
        np.testing.assert_allclose(m.weights.sum(axis=1), 1.0, atol=1e-9)
        assert np.all(np.isfinite(m.vertices))
        if m.normals is not None:
            np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-6)
    for w in scene.warnings:
        assert "/work" not in w and "Traceback" not in w


@pytest.mark.parametrize("rel", sorted(GLTF_FIXTURES))
def test_fixture_rig_reads(rel: str) -> None:
    fmt, n_nodes, skin_sizes, n_verts, box = GLTF_FIXTURES[rel]
    scene = read_fixture(rel)
    check_scene_invariants(scene)
    assert scene.format == fmt
    assert len(scene.names) == n_nodes
    assert [len(s.joints) for s in scene.skins] == skin_sizes
    assert sum(len(m.vertices) for m in scene.meshes) == n_verts
    for m in scene.meshes:
        assert np.abs(m.vertices).max() < box
    assert np.abs(scene.world_positions).max() < box
    for name in EXPECTED_NAMES.get(rel, []):
        assert scene.names[scene.node_index(name)] == name


def test_skinned_mesh_surrounds_its_joints() -> None:
    """Vertices weighted mostly to a finger joint lie near it (the mesh lines up with the skeleton)."""
    scene = read_fixture("godot-xr-hand/hand_l.gltf")
    mesh = scene.meshes[0]
    j = scene.node_index("Index_Intermediate_L")
    mask = (mesh.joints[:, 0] == j) & (mesh.weights[:, 0] > 0.9)
    assert mask.sum() > 5
    d = np.linalg.norm(mesh.vertices[mask] - scene.world_positions[j], axis=1)
    assert d.max() < 0.05  # within 5 cm of the joint on a ~19 cm hand


def test_rocketbox_assimp_glb_warns_about_images_without_paths() -> None:
    scene = read_fixture("rocketbox-male-adult-01/Male_Adult_01.assimp.glb")
    image_warnings = [w for w in scene.warnings if w.startswith("image ")]
    assert len(image_warnings) == 7
    assert all("temp" not in w and "\\" not in w for w in image_warnings)
    assert "Take 001" in scene.animations


def test_helpers_children_and_node_index() -> None:
    scene = read_rig(minimal_gltf_json(), "rig.gltf")
    assert scene.format == "gltf"
    assert scene.children(scene.node_index("root")) == [scene.node_index("a")]
    assert list(scene.descendants(0)) == [1, 2]
    with pytest.raises(KeyError, match="nope"):
        scene.node_index("nope")


def test_minimal_rig_rest_and_skin() -> None:
    scene = read_rig(pack_glb(*minimal_rig()), "rig.glb")
    check_scene_invariants(scene)
    np.testing.assert_allclose(scene.world_positions[2], [0, 1.5, 0])
    assert scene.warnings == []
    mesh = scene.meshes[0]
    assert mesh.skin == 0 and mesh.node == 3
    np.testing.assert_allclose(mesh.vertices[-1], [0.1, 2.0, 0.0], atol=1e-6)


def test_matrix_nodes_are_decomposed() -> None:
    gltf, data = minimal_rig()
    angle = np.pi / 3
    c, s = np.cos(angle), np.sin(angle)
    m = np.array([[c * 2, -s * 2, 0, 0.1], [s * 2, c * 2, 0, 0.75], [0, 0, 2, 0.3], [0, 0, 0, 1]])
    del gltf["nodes"][1]["translation"]
    gltf["nodes"][1]["matrix"] = m.T.reshape(-1).tolist()  # column-major
    scene = read_rig(pack_glb(gltf, data))
    i = scene.node_index("a")
    np.testing.assert_allclose(scene.rest_translation[i], [0.1, 0.75, 0.3], atol=1e-12)
    np.testing.assert_allclose(scene.rest_scale[i], [2, 2, 2], atol=1e-12)
    np.testing.assert_allclose(
        scene.rest_rotation[i], [0, 0, np.sin(angle / 2), np.cos(angle / 2)], atol=1e-12
    )
    np.testing.assert_allclose(scene.local_matrices()[i], m, atol=1e-12)


def test_names_unnamed_and_duplicates() -> None:
    gltf, data = minimal_rig()
    del gltf["nodes"][0]["name"]
    gltf["nodes"][2]["name"] = "a"
    scene = read_rig(pack_glb(gltf, data))
    assert scene.names[:3] == ["node0", "a", "a.1"]
    assert any("duplicate node name 'a'" in w for w in scene.warnings)
    again = read_rig(pack_glb(gltf, data))
    assert again.names == scene.names


def _rig_with_extra_accessors() -> tuple[dict, bytes, _Bin]:
    gltf, data = minimal_rig()
    b = _Bin()
    b.data = bytearray(data)
    b.views = gltf["bufferViews"]
    b.accessors = gltf["accessors"]
    return gltf, data, b


def test_interleaved_stride_normalized_weights_and_missing_byte_offset() -> None:
    gltf, _, b = _rig_with_extra_accessors()
    prim = gltf["meshes"][0]["primitives"][0]
    pos = np.frombuffer(bytes(b.data), dtype=np.float32, count=30).reshape(10, 3).copy()
    # interleave POSITION (12 B) with normalised u8 weights (4 B) in one bufferView, stride 16
    w8 = np.zeros((10, 4), dtype=np.uint8)
    w8[:, 0] = 200  # not normalised to 255 on purpose: the reader renormalises and says so
    w8[:, 1] = 55
    rec = np.zeros(10, dtype=[("p", "<f4", 3), ("w", "u1", 4)])
    rec["p"], rec["w"] = pos, w8
    b.data += b"\x00" * (-len(b.data) % 4)
    start = len(b.data)
    b.data += rec.tobytes()
    b.views.append({"buffer": 0, "byteOffset": start, "byteLength": rec.nbytes, "byteStride": 16})
    v = len(b.views) - 1
    b.accessors.append({"bufferView": v, "componentType": 5126, "count": 10, "type": "VEC3"})  # no byteOffset
    prim["attributes"]["POSITION"] = len(b.accessors) - 1
    b.accessors.append(
        {
            "bufferView": v,
            "byteOffset": 12,
            "componentType": 5121,
            "normalized": True,
            "count": 10,
            "type": "VEC4",
        }
    )
    prim["attributes"]["WEIGHTS_0"] = len(b.accessors) - 1
    gltf["buffers"][0]["byteLength"] = len(b.data)
    scene = read_rig(pack_glb(gltf, bytes(b.data)))
    mesh = scene.meshes[0]
    split = mesh.weights[:, 1] > 0  # JOINTS_0 slot 1 is joint 0: vertices bound to joint 0 get it merged
    assert 0 < split.sum() < len(split)
    np.testing.assert_allclose(mesh.weights[split, 0], 200 / 255, atol=1e-9)
    np.testing.assert_allclose(mesh.weights[split, 1], 55 / 255, atol=1e-9)
    np.testing.assert_allclose(mesh.weights[~split, 0], 1.0, atol=1e-9)
    assert not any("renormalised" in w for w in scene.warnings)  # 200 + 55 = 255: already normalised
    assert mesh.vertices.shape == (10, 3)


def test_sparse_accessor_overrides_positions() -> None:
    gltf, _, b = _rig_with_extra_accessors()
    prim = gltf["meshes"][0]["primitives"][0]
    base = gltf["accessors"][prim["attributes"]["POSITION"]]
    idx = np.array([9], dtype=np.uint16)
    val = np.array([[0.2, 2.5, 0.0]], dtype=np.float32)
    ai = b.add(idx, 5123, "SCALAR")
    vi = b.add(val, 5126, "VEC3")
    sparse_acc = dict(base)
    sparse_acc["sparse"] = {
        "count": 1,
        "indices": {"bufferView": b.accessors[ai]["bufferView"], "componentType": 5123},
        "values": {"bufferView": b.accessors[vi]["bufferView"]},
    }
    sparse_acc.pop("min", None)
    sparse_acc.pop("max", None)
    b.accessors.append(sparse_acc)
    prim["attributes"]["POSITION"] = len(b.accessors) - 1
    gltf["buffers"][0]["byteLength"] = len(b.data)
    scene = read_rig(pack_glb(gltf, bytes(b.data)))
    np.testing.assert_allclose(scene.meshes[0].vertices[9], [0.2, 2.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(scene.meshes[0].vertices[8], [-0.1, 2.0, 0.0], atol=1e-6)


def test_sparse_accessor_without_buffer_view_is_zeros_plus_overrides() -> None:
    gltf, _, b = _rig_with_extra_accessors()
    idx = np.array([1], dtype=np.uint8)
    val = np.array([[1.0, 2.0, 3.0]], dtype=np.float32)
    ai = b.add(idx, 5121, "SCALAR")
    vi = b.add(val, 5126, "VEC3")
    b.accessors.append(
        {
            "componentType": 5126,
            "count": 3,
            "type": "VEC3",
            "sparse": {
                "count": 1,
                "indices": {"bufferView": b.accessors[ai]["bufferView"], "componentType": 5121},
                "values": {"bufferView": b.accessors[vi]["bufferView"]},
            },
        }
    )
    t = np.zeros(3, dtype=np.float32)
    ti = b.add(np.array([0.0, 1.0, 2.0], dtype=np.float32), 5126, "SCALAR", minmax=True)
    gltf["animations"] = [
        {
            "name": "move",
            "samplers": [{"input": ti, "output": len(b.accessors) - 2}],
            "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}],
        }
    ]
    del t
    gltf["buffers"][0]["byteLength"] = len(b.data)
    scene = read_rig(pack_glb(gltf, bytes(b.data)))
    track = scene.animations["move"].translations[1]
    np.testing.assert_allclose(track.values, [[0, 0, 0], [1, 2, 3], [0, 0, 0]])
    np.testing.assert_allclose(track.times, [0, 1, 2])


def test_animation_rotation_track_is_read() -> None:
    gltf, _, b = _rig_with_extra_accessors()
    times = np.array([0.0, 0.5], dtype=np.float32)
    q = np.array([[0, 0, 0, 1], [0, 0, np.sin(0.25), np.cos(0.25)]], dtype=np.float32)
    ti = b.add(times, 5126, "SCALAR", minmax=True)
    qi = b.add(q, 5126, "VEC4")
    gltf["animations"] = [
        {
            "samplers": [{"input": ti, "output": qi, "interpolation": "LINEAR"}],
            "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}}],
        }
    ]
    gltf["buffers"][0]["byteLength"] = len(b.data)
    scene = read_rig(pack_glb(gltf, bytes(b.data)))
    anim = scene.animations["animation0"]
    np.testing.assert_allclose(anim.rotations[2].values, q, atol=1e-7)
    assert anim.duration == pytest.approx(0.5)
    times, rots, trans = anim.sample(4.0)
    np.testing.assert_allclose(times, [0.0, 0.25, 0.5])
    assert trans == {}
    np.testing.assert_allclose(rots[2][1], [0, 0, np.sin(0.125), np.cos(0.125)], atol=1e-6)  # slerp halfway
    np.testing.assert_allclose(rots[2][2], q[1], atol=1e-6)


def test_vrm_0x_and_1_0_humanoid_maps() -> None:
    gltf, data = minimal_rig()
    g0 = copy.deepcopy(gltf)
    g0["extensionsUsed"] = ["VRM"]
    g0["extensions"] = {
        "VRM": {
            "humanoid": {
                "humanBones": [{"bone": "leftHand", "node": 1}, {"bone": "leftThumbProximal", "node": 2}]
            }
        }
    }
    s0 = read_rig(pack_glb(g0, data), "avatar.vrm")
    assert s0.format == "vrm" and s0.vrm_version == "0.x"
    assert s0.vrm_humanoid == {"leftHand": 1, "leftThumbProximal": 2}
    g1 = copy.deepcopy(gltf)
    g1["extensionsUsed"] = ["VRMC_vrm"]
    g1["extensions"] = {
        "VRMC_vrm": {
            "humanoid": {"humanBones": {"leftHand": {"node": 1}, "leftThumbMetacarpal": {"node": 2}}}
        }
    }
    s1 = read_rig(pack_glb(g1, data), "avatar.glb")
    assert s1.format == "vrm" and s1.vrm_version == "1.0"
    assert s1.vrm_humanoid == {"leftHand": 1, "leftThumbMetacarpal": 2}


def test_non_triangle_primitives_are_skipped_with_warning() -> None:
    gltf, data = minimal_rig()
    prim = copy.deepcopy(gltf["meshes"][0]["primitives"][0])
    prim["mode"] = 1
    gltf["meshes"][0]["primitives"].append(prim)
    scene = read_rig(pack_glb(gltf, data))
    assert len(scene.meshes) == 1
    assert any("mode 1" in w for w in scene.warnings)


def test_sniff_format() -> None:
    assert sniff_format(pack_glb(*minimal_rig()), "x.vrm") == "vrm"
    assert sniff_format(pack_glb(*minimal_rig()), None) == "glb"
    assert sniff_format(b'  {"asset": {}}', None) == "gltf"
    assert sniff_format(b"Kaydara FBX Binary  \x00\x1a\x00" + struct.pack("<I", 7400), "a.fbx") == "fbx"


def test_vrma_humanoid_map_is_read() -> None:
    path = FIXTURES / "motions/three-vrm-test/test.vrma"
    scene = read_rig(path.read_bytes(), path.name)
    assert scene.format == "glb" and scene.vrm_version is None
    assert scene.vrm_humanoid["hips"] == 0 and "leftThumbMetacarpal" in scene.vrm_humanoid
    assert scene.animations and all(0 <= v < len(scene.names) for v in scene.vrm_humanoid.values())


def test_rest_pose_differs_from_bind_pose_mesh_follows_the_skeleton() -> None:
    gltf, data = minimal_rig()
    # joint b bent 90° about z
    gltf["nodes"][2]["rotation"] = [0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)]
    scene = read_rig(pack_glb(gltf, data))
    assert any("not saved in bind pose" in w for w in scene.warnings)
    mesh = scene.meshes[0]
    tip = mesh.vertices[(mesh.joints[:, 0] == 2) & (np.abs(mesh.weights[:, 0] - 1) < 1e-9)]
    b = scene.world_positions[2]
    # bind-pose offsets of the last row (+0.5 in y from b) now point along -x from b
    np.testing.assert_allclose(tip[-1], b + np.array([-0.5, 0.1, 0.0]), atol=1e-6)
