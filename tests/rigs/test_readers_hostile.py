"""Hostile and broken uploads: the right typed error with a clear message, never a crash or a hang."""

from __future__ import annotations

import base64
import copy
import json
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gltf_factory import minimal_gltf_json, minimal_rig, pack_glb
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.rigs.errors import (
    ExternalReferenceError,
    RigError,
    RigFormatError,
    RigLimitError,
    UnsupportedExtensionError,
    UnsupportedFormatError,
)
from service.rigs.limits import ReadLimits
from service.rigs.readers import read_rig

RIGS = Path(__file__).resolve().parents[2] / "fixtures" / "rigs"


def expect(
    exc: type[RigError], data: bytes, match: str, filename: str | None = None, **limits: Any
) -> RigError:
    with pytest.raises(exc, match=match) as info:
        read_rig(data, filename, ReadLimits(**limits)) if limits else read_rig(data, filename)
    err = info.value
    assert 400 <= err.status < 500
    assert "/work" not in str(err) and "Traceback" not in str(err)
    return err


def mutated(fn: Any) -> bytes:
    gltf, data = minimal_rig()
    fn(gltf)
    return pack_glb(gltf, data)


# ---------------------------------------------------------------------------------------- container


def test_truncated_glb() -> None:
    glb = pack_glb(*minimal_rig())
    expect(RigFormatError, glb[: len(glb) // 2], "truncated")
    expect(RigFormatError, glb[:15], "truncated")


def test_wrong_magic_and_random_bytes() -> None:
    glb = pack_glb(*minimal_rig())
    err = expect(UnsupportedFormatError, b"glTX" + glb[4:], "not a GLB")
    assert err.status == 415
    expect(UnsupportedFormatError, b"\x00" * 100, "not a GLB", "x.glb")
    expect(UnsupportedFormatError, b"", "not a GLB")


def test_glb_version_and_chunk_lengths_beyond_file() -> None:
    glb = bytearray(pack_glb(*minimal_rig()))
    v1 = bytearray(glb)
    struct.pack_into("<I", v1, 4, 1)
    expect(RigFormatError, bytes(v1), "version 1")
    big = bytearray(glb)
    struct.pack_into("<I", big, 12, 10**9)
    expect(RigFormatError, bytes(big), "chunk 0 declares")
    bin_len_at = 20 + struct.unpack_from("<I", glb, 12)[0]
    bad_bin = bytearray(glb)
    struct.pack_into("<I", bad_bin, bin_len_at, 2**31)
    expect(RigFormatError, bytes(bad_bin), "chunk 1 declares")
    first_not_json = bytearray(glb)
    struct.pack_into("<I", first_not_json, 16, 0x004E4942)
    expect(RigFormatError, bytes(first_not_json), "first GLB chunk is not JSON")


def test_malformed_json() -> None:
    expect(RigFormatError, b'{"asset": {"version": "2.0"}, "nodes": [', "malformed")
    expect(RigFormatError, b'{"asset": {"version": "1.0"}}', "only glTF 2")
    expect(RigFormatError, b'{"asset": {"version": "2.0"}, "nodes": "x"}', "'nodes' must be an array")
    expect(RigLimitError, b'{"asset": {"version": "2.0"}, "x": ' + b"[" * 5000 + b"]" * 5000 + b"}", "nests")


# ---------------------------------------------------------------------------------------- references


@pytest.mark.parametrize(
    ("uri", "said"),
    [
        ("http://example.com/buf.bin", "external http: URI"),
        ("https://example.com/buf.bin", "external https: URI"),
        ("file:///etc/passwd", "external file: URI"),
        ("buf.bin", "relative file path"),
        ("../../../../etc/passwd", "climbs out"),
        ("..\\..\\windows\\system32\\config", "climbs out"),
        ("C:\\Windows\\win.ini", "relative file path"),
    ],
)
def test_external_buffer_uris_are_refused_without_echoing_them(uri: str, said: str) -> None:
    gltf, _ = minimal_rig()
    gltf["buffers"][0]["uri"] = uri
    err = expect(ExternalReferenceError, json.dumps(gltf).encode(), said, "rig.gltf")
    assert uri not in str(err) and "passwd" not in str(err) and "Windows" not in str(err)


def test_image_uris_are_never_opened_only_dropped_with_a_warning() -> None:
    gltf, data = minimal_rig()
    gltf["images"] = [{"uri": "../../secret.png"}, {"uri": "file:///etc/shadow"}]
    scene = read_rig(pack_glb(gltf, data), "rig.glb")
    assert len([w for w in scene.warnings if w.startswith("image")]) == 2
    assert not any("secret" in w or "shadow" in w for w in scene.warnings)


def test_huge_data_uri() -> None:
    gltf, _ = minimal_rig()
    payload = base64.b64encode(b"\x00" * 300_000).decode()
    gltf["buffers"][0]["uri"] = "data:application/octet-stream;base64," + payload
    expect(RigLimitError, json.dumps(gltf).encode(), "data: URI decodes to about", max_data_uri_bytes=100_000)


def test_data_uri_not_base64() -> None:
    gltf, _ = minimal_rig()
    gltf["buffers"][0]["uri"] = "data:application/octet-stream,hello"
    expect(RigFormatError, json.dumps(gltf).encode(), "not base64")


def test_buffer_shorter_than_declared() -> None:
    gltf, data = minimal_rig()
    gltf["buffers"][0]["byteLength"] = len(data) + 1000
    expect(RigFormatError, pack_glb(gltf, data), "declares")


# ---------------------------------------------------------------------------------------- counts


def test_absurd_accessor_count() -> None:
    def f(g: dict) -> None:
        g["accessors"][0]["count"] = 10**6

    expect(RigLimitError, mutated(f), "accessor 0 needs")

    def huge(g: dict) -> None:
        g["accessors"][0]["count"] = 10**12

    expect(RigLimitError, mutated(huge), "limit")


def test_buffer_view_beyond_buffer() -> None:
    def f(g: dict) -> None:
        g["bufferViews"][0]["byteOffset"] = 10**7

    expect(RigFormatError, mutated(f), "bufferView 0 spans")


def test_limits_on_nodes_vertices_faces_animations() -> None:
    glb = pack_glb(*minimal_rig())
    expect(RigLimitError, glb, "4 nodes; the limit is 2", max_nodes=2)
    expect(RigLimitError, glb, "vertices", max_vertices=5)
    expect(RigLimitError, glb, "faces", max_faces=3)

    def anims(g: dict) -> None:
        g["animations"] = [{"samplers": [], "channels": []}] * 3

    expect(RigLimitError, mutated(anims), "3 animations", max_animations=2)

    def skins(g: dict) -> None:
        g["skins"] = [copy.deepcopy(g["skins"][0]) for _ in range(50)]

    expect(RigLimitError, mutated(skins), "150 joints in all", max_skin_joints=100)


def test_index_out_of_range() -> None:
    def f(g: dict) -> None:
        g["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 99

    expect(RigFormatError, mutated(f), "accessor reference")

    def child(g: dict) -> None:
        g["nodes"][0]["children"] = [1, 42]

    expect(RigFormatError, mutated(child), "node 0 child is 42")

    def joint(g: dict) -> None:
        g["skins"][0]["joints"] = [0, 1, -1]

    expect(RigFormatError, mutated(joint), "skin 0 joint is -1")


# ---------------------------------------------------------------------------------------- values and graph


def test_nan_positions() -> None:
    gltf, data = minimal_rig()
    arr = bytearray(data)
    struct.pack_into("<f", arr, 4, float("nan"))
    expect(RigFormatError, pack_glb(gltf, bytes(arr)), "POSITION contains NaN")
    struct.pack_into("<f", arr, 4, float("inf"))
    expect(RigFormatError, pack_glb(gltf, bytes(arr)), "POSITION contains NaN or infinite")


def test_nan_in_node_transform_json() -> None:
    raw = minimal_gltf_json().replace(
        b'"translation": [0.0, 0.75, 0.0]', b'"translation": [NaN, 0.75, 0.0]', 1
    )
    expect(RigFormatError, raw, "NaN")


def test_node_cycles_and_multiple_parents() -> None:
    def cycle(g: dict) -> None:
        g["nodes"][2]["children"] = [1]
        g["nodes"][0]["children"] = []

    expect(RigFormatError, mutated(cycle), "cycle")

    def self_loop(g: dict) -> None:
        g["nodes"][2]["children"] = [2]

    expect(RigFormatError, mutated(self_loop), "itself")

    def two_parents(g: dict) -> None:
        g["nodes"][3]["children"] = [2]

    expect(RigFormatError, mutated(two_parents), "more than one parent")


@pytest.mark.parametrize("ext", ["KHR_draco_mesh_compression", "EXT_meshopt_compression", "ACME_teleport"])
def test_unsupported_required_extension(ext: str) -> None:
    def f(g: dict) -> None:
        g["extensionsUsed"] = [ext]
        g["extensionsRequired"] = [ext]

    err = expect(UnsupportedExtensionError, mutated(f), ext)
    assert isinstance(err, UnsupportedExtensionError) and err.extension == ext


def test_harmless_required_extension_is_accepted() -> None:
    def f(g: dict) -> None:
        g["extensionsUsed"] = ["KHR_mesh_quantization"]
        g["extensionsRequired"] = ["KHR_mesh_quantization"]

    assert len(read_rig(mutated(f)).names) == 4


def test_wrong_types_everywhere_stay_typed() -> None:
    variants = [
        lambda g: g["nodes"].__setitem__(0, "node"),
        lambda g: g["nodes"][1].__setitem__("translation", [0, "x", 0]),
        lambda g: g["nodes"][1].__setitem__("rotation", [0, 0, 0]),
        lambda g: g["accessors"][0].__setitem__("componentType", 1234),
        lambda g: g["accessors"][0].__setitem__("type", "VEC7"),
        lambda g: g["accessors"][0].__setitem__("count", -1),
        lambda g: g["accessors"][0].__setitem__("count", 1.5),
        lambda g: g["bufferViews"][0].__setitem__("byteStride", 2),
        lambda g: g["skins"][0].__setitem__("joints", []),
        lambda g: g["meshes"][0]["primitives"].__setitem__(0, None),
        lambda g: g.__setitem__("asset", []),
    ]
    for fn in variants:
        with pytest.raises(RigError):
            read_rig(mutated(fn))


# ---------------------------------------------------------------------------------------- fuzz


def _fuzz_corpus() -> list[bytes]:
    files = sorted(
        p for p in RIGS.glob("*/*") if p.suffix in (".glb", ".gltf") and p.stat().st_size < 200_000
    )
    return [pack_glb(*minimal_rig()), minimal_gltf_json(), *(p.read_bytes() for p in files)]


CORPUS = _fuzz_corpus()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    which=st.integers(min_value=0, max_value=len(CORPUS) - 1),
    edits=st.lists(
        st.tuples(
            st.floats(min_value=0, max_value=1, exclude_max=True), st.integers(0, 255), st.sampled_from("xdi")
        ),
        min_size=1,
        max_size=8,
    ),
    cut=st.one_of(st.none(), st.floats(min_value=0, max_value=1)),
)
def test_fuzz_byte_mutations_only_raise_rig_errors(which: int, edits: list, cut: float | None) -> None:
    data = bytearray(CORPUS[which])
    for where, byte, op in edits:
        at = int(where * len(data))
        if op == "x" and data:
            data[at] = byte
        elif op == "d" and data:
            del data[at]
        else:
            data.insert(at, byte)
    if cut is not None:
        data = data[: int(cut * len(data))]
    t0 = time.perf_counter()
    try:
        read_rig(bytes(data), "fuzz.glb", ReadLimits(max_vertices=200_000, max_accessor_elements=2_000_000))
    except RigError as exc:
        assert 400 <= exc.status < 500 and str(exc)
    assert time.perf_counter() - t0 < 5.0


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    path=st.sampled_from(
        [
            ("accessors", 0, "count"),
            ("accessors", 0, "byteOffset"),
            ("accessors", 4, "componentType"),
            ("bufferViews", 0, "byteLength"),
            ("bufferViews", 1, "byteStride"),
            ("nodes", 1, "children"),
            ("skins", 0, "inverseBindMatrices"),
            ("buffers", 0, "byteLength"),
        ]
    ),
    value=st.one_of(
        st.integers(-(2**40), 2**40),
        st.none(),
        st.text(max_size=5),
        st.lists(st.integers(-3, 10), max_size=4),
    ),
)
def test_fuzz_json_field_values_only_raise_rig_errors(path: tuple[str, int, str], value: Any) -> None:
    gltf, data = minimal_rig()
    g = copy.deepcopy(gltf)
    g[path[0]][path[1]][path[2]] = value
    t0 = time.perf_counter()
    try:
        scene = read_rig(pack_glb(g, data))
        assert np.all(np.isfinite(scene.world_rest))
    except RigError as exc:
        assert 400 <= exc.status < 500
    assert time.perf_counter() - t0 < 5.0
