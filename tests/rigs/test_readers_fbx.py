"""FBX through assimp: pivot collapse, names, units, agreement with the fixtures' assimp GLB files."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_readers import check_scene_invariants

from service.rigs.errors import RigConversionError, RigError, RigFormatError
from service.rigs.fbx_reader import fbx_global_settings, read_fbx
from service.rigs.gltf_reader import read_gltf
from service.rigs.limits import ReadLimits
from service.rigs.pivots import PIVOT_MARK
from service.rigs.readers import read_rig

RIGS = Path(__file__).resolve().parents[2] / "fixtures" / "rigs"

FBX = {
    "rocketbox-male-adult-01/Male_Adult_01.fbx": (
        84,
        ["Bip01 L Hand", "Bip01 L Finger0", "Bip01 L Finger02", "Bip01 R Finger4", "Bip01 R Finger42"],
    ),
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.fbx": (
        28,
        ["L_Wrist", "L_thumb_meta", "L_thumb_a", "L_index_a", "L_index_c", "L_pinky_end"],
    ),
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.fbx": (
        28,
        ["R_Wrist", "R_thumb_meta", "R_thumb_a", "R_index_a", "R_index_c", "R_pinky_end"],
    ),
}


@pytest.fixture(scope="module", params=sorted(FBX))
def fbx_case(request: pytest.FixtureRequest) -> tuple[str, object, object]:
    rel = request.param
    path = RIGS / rel
    return rel, read_rig(path.read_bytes(), path.name), path


def test_fbx_reads_with_artist_names(fbx_case: tuple) -> None:
    rel, scene, _ = fbx_case
    n_nodes, hand_joints = FBX[rel]
    check_scene_invariants(scene)
    assert scene.format == "fbx"
    assert len(scene.names) == n_nodes
    assert not any(PIVOT_MARK in n for n in scene.names)
    for name in hand_joints:
        scene.node_index(name)
    assert scene.meshes and all(len(m.vertices) > 100 for m in scene.meshes)
    assert scene.unit_to_metres == pytest.approx(0.01)
    assert scene.up_axis == "y"
    assert all("/" not in w and "\\" not in w for w in scene.warnings)


def test_fbx_matches_its_assimp_glb(fbx_case: tuple) -> None:
    """Names = the .assimp.glb's minus its pivot nodes; same world rest positions of the hand joints."""
    rel, scene, path = fbx_case
    glb_bytes = path.with_name(path.stem + ".assimp.glb").read_bytes()
    raw = read_gltf(glb_bytes)
    assert any(PIVOT_MARK in n for n in raw.names)
    assert scene.names == [n for n in raw.names if PIVOT_MARK not in n]
    glb = read_rig(glb_bytes, "x.glb")
    assert glb.names == scene.names
    for name in FBX[rel][1]:
        a = scene.world_positions[scene.node_index(name)] * scene.unit_to_metres
        b = raw.world_positions[raw.node_index(name)] * glb.unit_to_metres * 0.01  # the GLB holds centimetres
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_collapsed_local_transforms_reproduce_world_rest(fbx_case: tuple) -> None:
    _, scene, _ = fbx_case
    local = scene.local_matrices()
    for i in scene.topological_order():
        p = int(scene.parents[i])
        world = local[i] if p < 0 else scene.world_rest[p] @ local[i]
        np.testing.assert_allclose(world, scene.world_rest[i], atol=1e-4)


def test_fbx_hands_and_skin_line_up(fbx_case: tuple) -> None:
    rel, scene, _ = fbx_case
    name = FBX[rel][1][2]
    j = scene.node_index(name)
    verts = np.concatenate(
        [m.vertices[((m.joints == j) & (m.weights > 0.5)).any(axis=1)] for m in scene.meshes]
    )
    assert len(verts) > 3
    bone = np.linalg.norm(scene.world_positions[j] - scene.world_positions[int(scene.parents[j])])
    d = np.linalg.norm(verts - scene.world_positions[j], axis=1)
    assert np.median(d) < 2.5 * bone


def test_rocketbox_units_and_authoring_axis() -> None:
    data = (RIGS / "rocketbox-male-adult-01/Male_Adult_01.fbx").read_bytes()
    gs = fbx_global_settings(data)
    assert gs["UnitScaleFactor"] == 1.0 and gs["UpAxis"] == 1 and gs["OriginalUpAxis"] == 2
    scene = read_fbx(data)
    assert any("authored Z-up" in w for w in scene.warnings)
    height_m = np.ptp(scene.world_positions[:, 1]) * scene.unit_to_metres
    assert 1.5 < height_m < 2.0


def test_ascii_fbx_settings() -> None:
    gs = fbx_global_settings((RIGS / "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.fbx").read_bytes())
    assert gs["UnitScaleFactor"] == 1.0 and gs["UpAxis"] == 1


def test_broken_fbx_is_a_typed_error() -> None:
    data = (RIGS / "rocketbox-male-adult-01/Male_Adult_01.fbx").read_bytes()
    with pytest.raises(RigError) as info:
        read_rig(data[:5000], "x.fbx")
    assert 400 <= info.value.status < 500
    with pytest.raises(RigConversionError, match="could not read"):
        read_rig(data[:27] + b"\xff" * 4000, "x.fbx")
    with pytest.raises(RigFormatError):
        read_fbx(b"hello")
    assert fbx_global_settings(data[:3000]) == {} or isinstance(fbx_global_settings(data[:3000]), dict)


def test_fbx_converter_timeout() -> None:
    data = (RIGS / "rocketbox-male-adult-01/Male_Adult_01.fbx").read_bytes()
    with pytest.raises(RigConversionError, match="did not finish"):
        read_fbx(data, ReadLimits(fbx_timeout_s=0.001))


FUZZ_FBX = [
    (RIGS / "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.fbx").read_bytes(),
    (RIGS / "rocketbox-male-adult-01/Male_Adult_01.fbx").read_bytes(),
]


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    which=st.integers(0, len(FUZZ_FBX) - 1),
    edits=st.lists(
        st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=16
    ),
    cut=st.one_of(st.none(), st.floats(0.05, 1)),
)
def test_fuzz_fbx_bytes_only_raise_rig_errors(which: int, edits: list, cut: float | None) -> None:
    data = bytearray(FUZZ_FBX[which])
    for where, byte in edits:
        data[int(where * len(data))] = byte
    if cut is not None:
        data = data[: int(cut * len(data))]
    t0 = time.perf_counter()
    try:
        read_rig(bytes(data), "fuzz.fbx", ReadLimits(fbx_timeout_s=10.0))
    except RigError as exc:
        assert 400 <= exc.status < 500 and "/tmp" not in str(exc)
    assert time.perf_counter() - t0 < 15.0
