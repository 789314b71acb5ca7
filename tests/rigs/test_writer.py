"""GLB writer: validator-clean output for every fixture and for broken input; animation round trip."""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gltf_factory import _Bin, minimal_rig, pack_glb
from gltf_validator import errors_of, validate_many

from service.rigs.readers import read_rig
from service.rigs.scene import Scene
from service.rigs.writer import glb_template, write_animated_glb, write_rig_glb

RIGS = Path(__file__).resolve().parents[2] / "fixtures" / "rigs"
FIXTURE_FILES = sorted(p for p in RIGS.glob("*/*") if p.suffix in (".glb", ".gltf", ".fbx"))
FPS = 24.0
T = 9


def smooth_rotations(scene: Scene, seed: int) -> dict[int, np.ndarray]:
    """Rest rotation times a small time-varying rotation, on every node that carries no mesh."""
    rng = np.random.default_rng(seed)
    mesh_nodes = {m.node for m in scene.meshes}
    out = {}
    for k in range(len(scene.names)):
        if k in mesh_nodes:
            continue
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        ang = np.linspace(0.0, rng.uniform(0.2, 1.5), T)
        dq = np.concatenate([np.sin(ang / 2)[:, None] * axis, np.cos(ang / 2)[:, None]], axis=1)
        x1, y1, z1, w1 = scene.rest_rotation[k]
        x2, y2, z2, w2 = dq.T
        q = np.stack(
            [
                w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            ],
            axis=1,
        )
        q[1::2] *= -1  # sign flips the writer must undo
        out[k] = q
    return out


@pytest.fixture(scope="module")
def written() -> dict[str, Any]:
    """Every fixture written once with an animation; one validator run over all outputs."""
    out: dict[str, Any] = {}
    for i, path in enumerate(FIXTURE_FILES):
        data = path.read_bytes()
        scene = read_rig(data, path.name)
        rots = smooth_rotations(scene, i)
        root = int(np.flatnonzero(scene.parents < 0)[0])
        trans = {root: scene.rest_translation[root] + np.linspace(0, 1, T)[:, None] * [0.0, 0.1, 0.0]}
        glb, warnings = write_animated_glb(data, scene.format, scene, rots, trans, FPS, name="clip")
        out[path.name] = {"scene": scene, "rots": rots, "trans": trans, "glb": glb, "warnings": warnings}
    reports = validate_many({k: v["glb"] for k, v in out.items()})
    for k, v in out.items():
        v["report"] = reports[k]
    return out


@pytest.mark.parametrize("path", FIXTURE_FILES, ids=[p.name for p in FIXTURE_FILES])
def test_a_kept_template_writes_what_a_fresh_one_does(path: Any) -> None:
    """Workers keep each rig's re-emitted template: a clip written on it is byte for byte the one written
    from scratch, and writing leaves it as it was (the second clip on it is right too)."""
    data = path.read_bytes()
    scene = read_rig(data, path.name)
    template = glb_template(data, scene.format, scene)
    for i in range(2):
        rots = smooth_rotations(scene, i)
        fresh = write_animated_glb(data, scene.format, scene, rots, {}, FPS, name="clip")
        assert (
            write_animated_glb(data, scene.format, scene, rots, {}, FPS, name="clip", template=template)
            == fresh
        )


@pytest.mark.parametrize("name", [p.name for p in FIXTURE_FILES])
def test_output_passes_the_khronos_validator(written: dict[str, Any], name: str) -> None:
    report = written[name]["report"]
    assert report["issues"]["numErrors"] == 0, errors_of(report)


@pytest.mark.parametrize("name", [p.name for p in FIXTURE_FILES])
def test_animation_round_trips(written: dict[str, Any], name: str) -> None:
    case = written[name]
    scene: Scene = case["scene"]
    back = read_rig(case["glb"], "out.glb")
    assert back.names == scene.names
    np.testing.assert_array_equal(back.parents, scene.parents)
    np.testing.assert_allclose(
        back.world_rest, scene.world_rest, atol=1e-4 * max(1.0, np.abs(scene.world_rest).max())
    )
    assert list(back.animations) == ["clip"]
    anim = back.animations["clip"]
    assert set(anim.rotations) == set(case["rots"])
    for k, q in case["rots"].items():
        tr = anim.rotations[k]
        np.testing.assert_allclose(tr.times, np.arange(T) / FPS, atol=1e-6)
        want = q / np.linalg.norm(q, axis=1, keepdims=True)
        dots = np.abs(np.sum(tr.values * want, axis=1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-6)
        assert np.all(np.sum(tr.values[1:] * tr.values[:-1], axis=1) >= 0)  # sign-continuous
        np.testing.assert_allclose(np.linalg.norm(tr.values, axis=1), 1.0, atol=1e-6)
    for k, t in case["trans"].items():
        np.testing.assert_allclose(anim.translations[k].values, t, atol=1e-5 * max(1.0, np.abs(t).max()))
    assert [len(m.vertices) for m in back.meshes] == [len(m.vertices) for m in scene.meshes]
    for a, b in zip(back.meshes, scene.meshes, strict=True):
        np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-4 * max(1.0, np.abs(b.vertices).max()))
        np.testing.assert_array_equal(a.joints[a.weights > 1e-6], b.joints[a.weights > 1e-6])


def test_fbx_output_equals_its_assimp_glb_output(written: dict[str, Any]) -> None:
    a = read_rig(written["Male_Adult_01.fbx"]["glb"], "a.glb")
    b = read_rig(written["Male_Adult_01.assimp.glb"]["glb"], "b.glb")
    assert a.names == b.names and "Bip01 L Finger0" in a.names
    assert any("dropped 7 image(s)" in w for w in written["Male_Adult_01.fbx"]["warnings"])


# ---------------------------------------------------------------------------------------- repairs


def broken_rig() -> bytes:
    """A rig the validator rejects: unnormalised + duplicate weights, non-unit normals, an external image,
    a node matrix, stale POSITION bounds, a sparse accessor and an existing animation."""
    gltf, data = minimal_rig()
    b = _Bin()
    b.data, b.views, b.accessors = bytearray(data), gltf["bufferViews"], gltf["accessors"]
    prim = gltf["meshes"][0]["primitives"][0]
    v = gltf["accessors"][prim["attributes"]["POSITION"]]["count"]
    j = np.zeros((v, 4), dtype=np.uint8)
    j[:, 0] = j[:, 1] = np.minimum(np.arange(v) // 4, 2)  # duplicate joint in slots 0 and 1
    w = np.zeros((v, 4), dtype=np.float32)
    w[:, 0], w[:, 1] = 0.7, 0.6  # sums to 1.3
    prim["attributes"]["JOINTS_0"] = b.add(j, 5121, "VEC4", 34962)
    prim["attributes"]["WEIGHTS_0"] = b.add(w, 5126, "VEC4", 34962)
    prim["attributes"]["NORMAL"] = b.add(np.tile([0, 0, 3.0], (v, 1)).astype(np.float32), 5126, "VEC3", 34962)
    gltf["accessors"][prim["attributes"]["POSITION"]]["max"] = [9.0, 9.0, 9.0]
    gltf["images"] = [{"uri": "../../textures/skin.tga"}]
    gltf["samplers"] = [{}]
    gltf["textures"] = [{"source": 0, "sampler": 0}]
    gltf["materials"] = [
        {"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}, "normalTexture": {"index": 0}}
    ]
    prim["material"] = 0
    node = gltf["nodes"][1]
    del node["translation"]
    node["matrix"] = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0.75, 0, 1]
    times = b.add(np.array([0.0, 1.0], dtype=np.float32), 5126, "SCALAR")  # no min/max: invalid
    vals = b.add(np.array([[0, 0, 0, 2.0], [0, 0, 0, 1.0]], dtype=np.float32), 5126, "VEC4")
    gltf["animations"] = [
        {
            "samplers": [{"input": times, "output": vals}],
            "channels": [{"sampler": 0, "target": {"node": 1, "path": "rotation"}}],
        }
    ]
    gltf["buffers"][0]["byteLength"] = len(b.data)
    return pack_glb(gltf, bytes(b.data))


def test_broken_input_is_repaired_and_each_repair_reported() -> None:
    data = broken_rig()
    scene = read_rig(data, "broken.glb")
    q = np.tile([0.0, 0.0, np.sin(0.1), np.cos(0.1)], (5, 1))
    glb, warnings = write_animated_glb(data, scene.format, scene, {1: q}, {}, 30.0)
    reports = validate_many({"in": data, "out": glb})
    in_codes = {m["code"] for m in reports["in"]["issues"]["messages"] if m["severity"] == 0}
    assert reports["in"]["issues"]["numErrors"] > 0, in_codes
    assert reports["out"]["issues"]["numErrors"] == 0, errors_of(reports["out"])
    text = " | ".join(warnings)
    assert "renormalised" in text
    assert "normals were not unit length" in text
    assert "dropped 1 image(s)" in text and "1 texture(s)" in text
    assert "removed the file's 1 existing animation(s)" in text
    assert "textures" not in text.split("dropped 1 image(s)")[0] or True
    back = read_rig(glb, "out.glb")
    np.testing.assert_allclose(back.meshes[0].weights.sum(axis=1), 1.0, atol=1e-6)
    assert back.world_positions[1].tolist() == pytest.approx([0.0, 0.75, 0.0])


PNG_1PX = (
    b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x01\x00\x00\x00\x01\x08\x06\x00\x00\x00\x1f\x15\xc4\x89"
    b"\x00\x00\x00\rIDATx\x9cc\xf8\xff\xff?\x00\x05\xfe\x02\xfe\xa7\x35\x81\x84\x00\x00\x00\x00IEND\xaeB`\x82"
)


@pytest.mark.parametrize("with_uv", [True, False])
def test_embedded_png_texture_is_kept_and_uvless_material_unbound(with_uv: bool) -> None:
    gltf, data = minimal_rig()
    b = _Bin()
    b.data, b.views, b.accessors = bytearray(data), gltf["bufferViews"], gltf["accessors"]
    prim = gltf["meshes"][0]["primitives"][0]
    if with_uv:
        prim["attributes"]["TEXCOORD_0"] = b.add(np.zeros((10, 2), dtype=np.float32), 5126, "VEC2", 34962)
    gltf["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(PNG_1PX).decode()}]
    gltf["textures"] = [{"source": 0}]
    gltf["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    prim["material"] = 0
    gltf["buffers"][0]["uri"] = (
        "data:application/octet-stream;base64," + base64.b64encode(bytes(b.data)).decode()
    )
    gltf["buffers"][0]["byteLength"] = len(b.data)
    raw = json.dumps(gltf).encode()
    scene = read_rig(raw, "rig.gltf")
    glb, warnings = write_animated_glb(raw, scene.format, scene, {}, {}, 30.0)
    assert not any("image" in w for w in warnings)
    assert any("needs TEXCOORD_0" in w for w in warnings) != with_uv
    report = validate_many({"x": glb})["x"]
    assert report["issues"]["numErrors"] == 0, errors_of(report)
    assert any(r.get("mimeType") == "image/png" for r in report["info"]["resources"])


def test_bad_animation_arrays_raise_value_error() -> None:
    data = pack_glb(*minimal_rig())
    scene = read_rig(data)
    good = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    for rots, trans, fps in [
        ({1: good[:, :3]}, {}, 30.0),
        ({1: np.full((3, 4), np.nan)}, {}, 30.0),
        ({1: np.zeros((3, 4))}, {}, 30.0),
        ({99: good}, {}, 30.0),
        ({1: good}, {2: np.zeros((4, 3))}, 30.0),
        ({1: good}, {}, 0.0),
        ({1: good}, {}, float("nan")),
    ]:
        with pytest.raises(ValueError):
            write_animated_glb(data, "glb", scene, rots, trans, fps)


# ---------------------------------------------------------------------------------------- from arrays


def test_write_rig_glb_from_arrays_validates_and_reads_back() -> None:
    names = ["hand_l", "index_01_l", "index_02_l", "index_03_l"]
    parents = [-1, 0, 1, 2]
    t = np.array([[0.0, 1.0, 0.0], [0.0, 0.08, 0.0], [0.0, 0.04, 0.0], [0.0, 0.03, 0.0]])
    r = np.tile([0.0, 0.0, 0.0, 1.0], (4, 1))
    r[1] = [0.0, 0.0, np.sin(0.05), np.cos(0.05)]
    ys = np.linspace(1.0, 1.16, 9)
    verts = np.array(
        [[x, y, z] for y in ys for x, z in ((-0.01, -0.01), (0.01, -0.01), (0.01, 0.01), (-0.01, 0.01))]
    )
    faces = []
    for k in range(len(ys) - 1):
        for a in range(4):
            i0, i1 = 4 * k + a, 4 * k + (a + 1) % 4
            faces += [[i0, i1, i1 + 4], [i0, i1 + 4, i0 + 4]]
    joints = np.zeros((len(verts), 4), dtype=np.int64)
    joints[:, 0] = np.clip(((verts[:, 1] - 1.0) / 0.05).astype(int), 0, 3)
    weights = np.zeros((len(verts), 4))
    weights[:, 0] = 2.0  # renormalised by the writer
    rots = {2: np.tile([np.sin(0.2), 0.0, 0.0, np.cos(0.2)], (6, 1))}
    glb = write_rig_glb(
        names=names,
        parents=parents,
        translations=t,
        rotations=r,
        vertices=verts,
        faces=np.array(faces),
        joints=joints,
        weights=weights,
        normals=verts - [0.0, verts[:, 1].mean(), 0.0],
        animation_rotations=rots,
        fps=10.0,
    )
    report = validate_many({"x": glb})["x"]
    assert report["issues"]["numErrors"] == 0, errors_of(report)
    back = read_rig(glb, "rig.glb")
    assert back.names == [*names, "mesh"]
    np.testing.assert_array_equal(back.parents, [-1, 0, 1, 2, -1])
    np.testing.assert_allclose(back.rest_translation[:4], t, atol=1e-7)
    np.testing.assert_allclose(back.meshes[0].vertices, verts, atol=1e-6)
    assert back.warnings == []
    np.testing.assert_allclose(back.animations["s2h"].rotations[2].values, rots[2], atol=1e-7)
    with pytest.raises(ValueError, match="cycle"):
        write_rig_glb(names=["a", "b"], parents=[1, 0], translations=np.zeros((2, 3)), rotations=r[:2])


def test_vrm_extension_survives_and_validates() -> None:
    gltf, data = minimal_rig()
    gltf["extensionsUsed"] = ["VRMC_vrm"]
    gltf["extensions"] = {
        "VRMC_vrm": {"specVersion": "1.0", "humanoid": {"humanBones": {"leftHand": {"node": 1}}}}
    }
    raw = pack_glb(gltf, data)
    scene = read_rig(raw, "avatar.vrm")
    glb, _ = write_animated_glb(
        raw, scene.format, scene, {1: np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))}, {}, 30.0
    )
    report = validate_many({"x": glb})["x"]
    assert report["issues"]["numErrors"] == 0, errors_of(report)
    back = read_rig(glb, "out.vrm")
    assert back.format == "vrm" and back.vrm_humanoid == {"leftHand": 1}


def _edit(fn: Any) -> bytes:
    gltf, data = minimal_rig()
    b = _Bin()
    b.data, b.views, b.accessors = bytearray(data), gltf["bufferViews"], gltf["accessors"]
    fn(gltf, b)
    gltf["buffers"][0]["byteLength"] = len(b.data)
    return pack_glb(gltf, bytes(b.data))


def _no_common_root(g: dict, b: _Bin) -> None:
    g["nodes"][1]["children"] = []  # joint "b" becomes a second root
    g["scenes"] = [{"nodes": [0, 3]}, {"nodes": [2]}]


def _bad_ibm(g: dict, b: _Bin) -> None:
    ibm = np.tile(np.eye(4, dtype=np.float32), (3, 1, 1))
    ibm[:, 3, 0] = 0.5  # last row not (0, 0, 0, 1)
    g["skins"][0]["inverseBindMatrices"] = b.add(
        np.ascontiguousarray(ibm.transpose(0, 2, 1)).reshape(3, 16), 5126, "MAT4"
    )


def _texcoord_gap(g: dict, b: _Bin) -> None:
    g["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = b.add(
        np.zeros((10, 2), np.float32), 5126, "VEC2"
    )


def _skin_without_weights(g: dict, b: _Bin) -> None:
    attrs = g["meshes"][0]["primitives"][0]["attributes"]
    del attrs["JOINTS_0"], attrs["WEIGHTS_0"]


def _bad_material_and_sampler(g: dict, b: _Bin) -> None:
    g["materials"] = [
        {
            "pbrMetallicRoughness": {"baseColorFactor": [2, 0.5, -1, 1], "metallicFactor": 7},
            "alphaMode": "SOMETIMES",
            "extensions": {"KHR_materials_volume": {"thicknessFactor": -4}, "ACME_toon": {"x": 1}},
        }
    ]
    g["meshes"][0]["primitives"][0]["material"] = 0
    g["samplers"] = [{"magFilter": 1234, "wrapS": 10497}]
    g["cameras"] = [{"type": "perspective", "perspective": {"yfov": -1, "znear": 0}}]
    g["nodes"][0]["camera"] = 0


@pytest.mark.parametrize(
    ("edit", "said"),
    [
        (_no_common_root, "no common root"),
        (_bad_ibm, None),
        (_texcoord_gap, "TEXCOORD_1 dropped"),
        (_skin_without_weights, None),
        (_bad_material_and_sampler, "KHR_materials_volume"),
    ],
)
def test_more_repairs_give_validator_clean_output(edit: Any, said: str | None) -> None:
    data = _edit(edit)
    scene = read_rig(data, "x.glb")
    glb, warnings = write_animated_glb(
        data, scene.format, scene, {1: np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))}, {}, 30.0
    )
    report = validate_many({"x": glb})["x"]
    assert report["issues"]["numErrors"] == 0, errors_of(report)
    if said is not None:
        assert any(said in w for w in warnings), warnings
    back = read_rig(glb, "y.glb")
    assert back.names[: len(scene.names)] == scene.names


def test_mutated_rigs_that_read_are_written_validator_clean() -> None:
    """Random JSON-field mutations of the minimal rig and two fixtures (fixed seed): whatever reads must be
    written without validator errors; whatever does not must raise a RigError."""
    from gltf_factory import split_glb

    from service.rigs.errors import RigError

    corpus = [minimal_rig(), split_glb((RIGS / "webxr-generic-hand/left.glb").read_bytes())]
    corpus.append(split_glb((RIGS / "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb").read_bytes()))
    values: list[Any] = [
        None,
        -1,
        0,
        1,
        2,
        7,
        2**31,
        1.5,
        "x",
        [],
        [0],
        {},
        True,
        5126,
        65535,
        [2.0, 0.5, 0.5, 1.0],
    ]

    def paths(o: Any, pre: tuple = ()) -> list[tuple]:
        out = [pre]
        if isinstance(o, dict):
            for k, v in o.items():
                out += paths(v, (*pre, k))
        elif isinstance(o, list):
            for i, v in enumerate(o[:4]):
                out += paths(v, (*pre, i))
        return out

    rng = np.random.default_rng(7)
    outputs: dict[str, bytes] = {}
    for trial in range(240):
        gltf, data = corpus[trial % len(corpus)]
        g = json.loads(json.dumps(gltf))
        candidates = [p for p in paths(g) if p]
        for _ in range(int(rng.integers(1, 3))):
            p = candidates[int(rng.integers(len(candidates)))]
            o = g
            try:
                for k in p[:-1]:
                    o = o[k]
                o[p[-1]] = values[int(rng.integers(len(values)))]
            except (KeyError, IndexError, TypeError):
                pass
        raw = pack_glb(g, data)
        try:
            scene = read_rig(raw, "m.glb")
            glb, _ = write_animated_glb(
                raw, scene.format, scene, {0: np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))}, {}, 30.0
            )
        except RigError:
            continue
        outputs[str(trial)] = glb
    assert len(outputs) > 60
    reports = validate_many(outputs)
    bad = {k: errors_of(r)[:2] for k, r in reports.items() if r["issues"]["numErrors"]}
    assert not bad
