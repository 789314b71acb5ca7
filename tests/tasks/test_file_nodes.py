"""Answers pose the uploaded file's own nodes: FBX pivot nodes (``$AssimpFbx$``) are collapsed inside the
service only.

A real pose ("Pinch Tight" of the godot-xr left hand) goes through the worker task onto every fixture rig.
The JSON rotations, applied to the nodes of the file that was uploaded (for an FBX upload, the fixture's own
assimp conversion of it, the node tree an engine importing the FBX sees) and posed by the minimal glTF
reader below (node TRS or matrix, children; world = parent @ T R S: nothing of the service's readers), put
every hand joint where the service's own forward kinematics on its collapsed node tree does, to 1e-4 σ.
Before the conversion, the Ultraleap hands were off by up to 0.40 σ on their own files (0.27 σ in TBS Copy).
"""

from __future__ import annotations

import json
import struct
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from service.retarget import Motion, rig_from_record
from service.retarget import retarget as run_retarget
from service.rigs.register import RigRecord, register_rig
from service.tasks.retarget import RetargetTask, RigRef, retarget
from service.tasks.state import WorkerState
from tests.conftest import FIXTURE_TARGETS, FIXTURES, REPO

RIGS = FIXTURES / "rigs"
SOURCE = "godot-xr-hand/hand_l.gltf"
TARGETS = FIXTURE_TARGETS
PIVOTED = [t for t in TARGETS if "ultraleap" in t or "rocketbox" in t]
TOL = 1e-4  # σ


# ------------------------------------------------------------------------- a minimal, independent glTF reader
def gltf_of(data: bytes) -> tuple[dict[str, Any], bytes]:
    """(JSON, BIN chunk) of a GLB, or (JSON, b"") of a glTF text file."""
    if data[:4] != b"glTF":
        return json.loads(data), b""
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    at = 20 + length
    blob = data[at + 8 : at + 8 + struct.unpack_from("<I", data, at)[0]] if at < len(data) else b""
    return doc, blob


def uploaded_file(rel: str) -> dict[str, Any]:
    """The glTF whose nodes the user poses: the upload itself, or for FBX the fixture's assimp conversion."""
    path = RIGS / rel
    if path.suffix == ".fbx":
        path = path.with_name(path.stem + ".assimp.glb")
    return gltf_of(path.read_bytes())[0]


def matrix(q: Any) -> np.ndarray:
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose(nodes: list[dict[str, Any]], rotations: dict[str, Any], translations: dict[str, Any]) -> dict:
    """World positions by node name, with node-local ``rotations`` / ``translations`` by name replacing the
    nodes' own (the first frame of each track)."""
    parent = {int(c): i for i, nd in enumerate(nodes) for c in nd.get("children", [])}
    world: dict[int, np.ndarray] = {}

    def at(i: int) -> np.ndarray:
        if i not in world:
            nd = nodes[i]
            name = nd.get("name")
            if "matrix" in nd:
                m = np.asarray(nd["matrix"], dtype=np.float64).reshape(4, 4).T
                t, s = m[:3, 3], np.linalg.norm(m[:3, :3], axis=0)
                s[0] *= np.sign(np.linalg.det(m[:3, :3]))
                r = m[:3, :3] / s
            else:
                t = np.asarray(nd.get("translation", [0.0, 0.0, 0.0]), dtype=np.float64)
                r = matrix(nd.get("rotation", [0.0, 0.0, 0.0, 1.0]))
                s = np.asarray(nd.get("scale", [1.0, 1.0, 1.0]), dtype=np.float64)
            if name in rotations:
                r = matrix(np.asarray(rotations[name])[0])
            if name in translations:
                t = np.asarray(translations[name], dtype=np.float64)[0]
            local = np.eye(4)
            local[:3, :3], local[:3, 3] = r * s, t
            world[i] = local if i not in parent else at(parent[i]) @ local
        return world[i]

    return {nd.get("name"): at(i)[:3, 3] for i, nd in enumerate(nodes)}


def glb_animation(data: bytes) -> tuple[list[dict[str, Any]], dict[str, Any], dict[str, Any]]:
    """(nodes, rotations, translations) of a GLB with one animation: tracks by target node name."""
    doc, blob = gltf_of(data)

    def values(index: int) -> np.ndarray:
        acc = doc["accessors"][index]
        view = doc["bufferViews"][acc["bufferView"]]
        width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}[acc["type"]]
        assert acc["componentType"] == 5126 and "byteStride" not in view
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        flat = np.frombuffer(blob, "<f4", acc["count"] * width, start)
        return flat.reshape(acc["count"], width).astype(np.float64)

    (animation,) = doc["animations"]
    tracks: dict[str, dict[str, Any]] = {"rotation": {}, "translation": {}}
    for channel in animation["channels"]:
        sampler = animation["samplers"][channel["sampler"]]
        name = doc["nodes"][channel["target"]["node"]]["name"]
        tracks[channel["target"]["path"]][name] = values(sampler["output"])
    return doc["nodes"], tracks["rotation"], tracks["translation"]


def tree_nodes(record: RigRecord) -> list[dict[str, Any]]:
    """The record's (collapsed) node tree as glTF nodes, for the same forward kinematics."""
    tree = record.nodes
    return [
        {
            "name": name,
            "translation": tree.translation[i].tolist(),
            "rotation": tree.rotation[i].tolist(),
            "scale": tree.scale[i].tolist(),
            "children": [j for j, p in enumerate(tree.parents) if p == i],
        }
        for i, name in enumerate(tree.names)
    ]


# ------------------------------------------------------------------------------------------- the service
@cache
def registered(rel: str) -> tuple[RigRecord, bytes]:
    data = (RIGS / rel).read_bytes()
    return register_rig(data, Path(rel).name), data


def pinch() -> dict[str, Any]:
    poses = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]
    return {"fps": 30, "rotations": {n: [q] for n, q in poses["left"]["Pinch Tight"].items()}}


@pytest.fixture(scope="module")
def state() -> WorkerState:
    return WorkerState(str(REPO / "models" / "asrn.onnx"), 1)


def run_task(
    state: WorkerState,
    source: str,
    target: str,
    motion: dict[str, Any],
    mode: str = "asrn",
    outputs: tuple[str, ...] = ("json", "glb"),
    source_bytes: tuple[RigRecord, bytes] | None = None,
) -> tuple[dict[str, Any], bytes | None]:
    (src, src_file), (dst, dst_file) = source_bytes or registered(source), registered(target)
    task = RetargetTask(
        source=RigRef((source, "etag"), Path(source).name),
        target=RigRef((target, "etag"), Path(target).name),
        motion=motion,
        outputs=outputs,
        max_frames=100,
        mode=mode,
    )
    out = retarget(state, task, src.to_json(), dst.to_json(), src_file, dst_file)
    return json.loads(out["json"]), out["glb"]


def service_fk(target: str, mode: str = "asrn", state: WorkerState | None = None) -> dict[str, np.ndarray]:
    """Where the service means the joints to be: its own result on its own (collapsed) node tree."""
    src, dst = registered(SOURCE)[0], registered(target)[0]
    motion = Motion.parse(30, pinch()["rotations"])
    model = None if state is None else state.model
    result = run_retarget(rig_from_record(src), rig_from_record(dst), motion, mode=mode, model=model)
    return pose(tree_nodes(dst), result.rotations, result.translations)


def assert_same_rotations(a: Any, b: Any, atol: float) -> None:
    """(T, 4) quaternion tracks equal up to sign."""
    np.testing.assert_allclose(np.abs(np.sum(np.asarray(a) * np.asarray(b), axis=-1)), 1.0, atol=atol)


def joint_error(record: RigRecord, got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> float:
    """Largest hand-joint position difference, in units of the hand's size σ."""
    worst = 0.0
    for hand in record.hands.values():
        names = [n for n in hand.joint_names() if n is not None]
        worst = max(worst, max(float(np.linalg.norm(got[n] - want[n])) for n in names) / hand.hand_size)
    return worst


# ------------------------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("target", TARGETS)
def test_json_rotations_pose_the_uploaded_files_own_nodes(state: WorkerState, target: str) -> None:
    answer, glb = run_task(state, SOURCE, target, pinch())
    record = registered(target)[0]
    want = service_fk(target, state=state)
    got = pose(uploaded_file(target)["nodes"], answer["rotations"], answer.get("translations", {}))
    assert joint_error(record, got, want) < TOL

    # the GLB answer: the upload's nodes (the pivots too), posed by its animation as the JSON says
    assert glb is not None
    nodes, rotations, translations = glb_animation(glb)
    assert [n["name"] for n in nodes] == [n["name"] for n in uploaded_file(target)["nodes"]]
    assert set(rotations) == set(answer["rotations"])
    for name, q in answer["rotations"].items():
        assert_same_rotations(rotations[name], q, 1e-6)
    assert joint_error(record, pose(nodes, rotations, translations), want) < TOL


@pytest.mark.parametrize("target", PIVOTED)
def test_a_motion_on_the_files_nodes_comes_back_unchanged(state: WorkerState, target: str) -> None:
    """The answer above, sent back as a motion of the same rig (mode copy, same hand): the same rotations.
    The way in is the inverse of the way out (the test above pins the way out)."""
    answer, _ = run_task(state, SOURCE, target, pinch(), mode="tbs_copy", outputs=("json",))
    motion = {"fps": 30, "rotations": answer["rotations"]}
    back, _ = run_task(state, target, target, motion, mode="copy", outputs=("json",))
    assert back["rotations"].keys() >= answer["rotations"].keys()  # a body's other hand comes back at rest
    for name, q in answer["rotations"].items():
        assert_same_rotations(back["rotations"][name], q, 1e-9)


@pytest.mark.parametrize("target", ["ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb"])
def test_a_stored_animation_is_not_converted_twice(state: WorkerState, target: str) -> None:
    """The GLB answer (the file's nodes, pivots included, animated) uploaded as a source: its stored
    animation and the same rotations sent as a wire motion give one answer."""
    answer, glb = run_task(state, SOURCE, target, pinch(), mode="tbs_copy")
    assert glb is not None
    source = (register_rig(glb, "answer.glb"), glb)
    stored, _ = run_task(state, "answer.glb", target, {"animation": 0}, "copy", ("json",), source)
    wire = {"fps": 30, "rotations": answer["rotations"]}
    sent, _ = run_task(state, "answer.glb", target, wire, "copy", ("json",), source)
    for name, q in sent["rotations"].items():
        assert_same_rotations(stored["rotations"][name], q, 1e-6)  # float32 keys
        assert_same_rotations(answer["rotations"][name], q, 1e-6)


def test_a_record_stored_before_pivots_were_kept_reads_as_identity_and_says_so(state: WorkerState) -> None:
    rel = "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb"
    record = registered(rel)[0]
    assert record.nodes.pivots is not None and "pivots" in record.to_json()["nodes"]
    old = record.to_json()
    del old["nodes"]["pivots"]
    assert RigRecord.from_json(old).nodes.pivots is None
    assert "pivots" not in registered(SOURCE)[0].to_json()["nodes"]  # other rigs' records are unchanged
    task = RetargetTask(
        source=RigRef(("godot", "etag"), "hand_l.gltf"),
        target=RigRef(("stored-before", "etag"), Path(rel).name),
        motion=pinch(),
        outputs=("json",),
        max_frames=100,
        mode="tbs_copy",
    )
    answer = json.loads(retarget(state, task, registered(SOURCE)[0].to_json(), old)["json"])
    assert any("registered before the service kept its FBX pivot nodes" in w for w in answer["warnings"])
    fresh, _ = run_task(state, SOURCE, rel, pinch(), mode="tbs_copy", outputs=("json",))
    assert not any("pivot" in w for w in fresh["warnings"])
