"""Retarget over HTTP with the shipped ASRN model: the godot-xr poses onto every fixture rig, every mode,
JSON and GLB. Every GLB passes the Khronos validator and carries exactly the JSON's rotations."""

from __future__ import annotations

import json
from collections.abc import AsyncIterator

import httpx
import numpy as np
import pytest
from fastapi import FastAPI

from service.main import create_app
from service.rigs.gltf_reader import read_gltf
from service.settings import Settings
from tests.api.api_support import client_for
from tests.conftest import FIXTURE_TARGETS, FIXTURES, REPO
from tests.rigs.gltf_validator import errors_of, validate_many

pytestmark = pytest.mark.anyio

SOURCE = "godot-xr-hand/hand_l.gltf"
TARGETS = FIXTURE_TARGETS
MODES = ["asrn", "tbs_copy", "copy", "direction_copy"]


def godot_poses() -> dict[str, object]:
    """The 12 real left-hand poses as 12 frames (node-local xyzw; a node missing from a pose keeps the value
    it has in 'Default pose')."""
    poses = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"]["left"]
    default = poses["Default pose"]
    return {"fps": 30, "rotations": {n: [p.get(n, q) for p in poses.values()] for n, q in default.items()}}


@pytest.fixture(scope="module")
async def app(tmp_path_factory: pytest.TempPathFactory) -> AsyncIterator[FastAPI]:
    settings = Settings(data_dir=tmp_path_factory.mktemp("data"), model=REPO / "models" / "asrn.onnx")
    app = create_app(settings)
    async with app.router.lifespan_context(app):
        yield app


@pytest.fixture(scope="module")
async def rig_ids(app: FastAPI) -> dict[str, str]:
    async with client_for(app, None) as client:
        ids = {}
        for rel in sorted({SOURCE, *TARGETS}):
            path = FIXTURES / "rigs" / rel
            response = await client.post("/v1/rigs", files={"file": (path.name, path.read_bytes())})
            assert response.status_code == 201, response.text
            ids[rel] = response.json()["id"]
        return ids


async def _answers(
    app: FastAPI, rig_ids: dict[str, str], target: str, mode: str
) -> tuple[dict, dict, httpx.Response]:
    """The rig record, the JSON answer and the GLB answer of the godot poses onto ``target`` in ``mode``."""
    body = {
        "source_rig": rig_ids[SOURCE],
        "target_rig": rig_ids[target],
        "motion": godot_poses(),
        "mode": mode,
    }
    async with client_for(app, None) as client:
        rig = (await client.get(f"/v1/rigs/{rig_ids[target]}")).json()
        response = await client.post("/v1/retarget", json=body)
        assert response.status_code == 200, response.text
        glb = await client.post("/v1/retarget", json=body, headers={"Accept": "model/gltf-binary"})
    assert glb.status_code == 200, glb.text
    return rig, response.json(), glb


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("target", TARGETS)
async def test_retarget_json_and_glb(app: FastAPI, rig_ids: dict[str, str], target: str, mode: str) -> None:
    rig, result, glb = await _answers(app, rig_ids, target, mode)

    (side,) = result["scores"]
    finger_nodes = {n for chain in rig["hands"][side]["fingers"].values() for n in chain[:3]}
    assert set(result["rotations"]) == finger_nodes
    assert result["frames"] == 12 and result["mode"] == mode
    scores = result["scores"][side]
    assert 0.0 <= scores["s_finger"] <= 0.95 + 1e-9 and 0.0 <= scores["s_palm"] <= 1.0
    if target == SOURCE and mode in ("copy", "tbs_copy"):  # direction copy drops the twist
        assert scores["s_finger_offdiag"] == pytest.approx(1.0)
    # the GLB answer carries the JSON's summary scores in a header
    summary = json.loads(glb.headers["S2H-Scores"])
    assert summary.keys() == result["scores"].keys()
    for key, value in summary[side].items():
        assert value == pytest.approx(scores[key], abs=1e-4)

    # the GLB's one animation holds the JSON's rotations (float32) on the same nodes: the file's own, FBX
    # pivot nodes included (read as they are, not collapsed)
    scene = read_gltf(glb.content)
    (animation,) = scene.animations.values()
    for name, track in result["rotations"].items():
        values = animation.rotations[scene.node_index(name)].values
        expected = np.asarray(track)
        np.testing.assert_allclose(np.abs(np.sum(values * expected, axis=-1)), 1.0, atol=1e-5)
    for name, track in result.get("translations", {}).items():
        np.testing.assert_allclose(animation.translations[scene.node_index(name)].values, track, atol=1e-5)


async def test_every_glb_passes_the_khronos_validator(app: FastAPI, rig_ids: dict[str, str]) -> None:
    glbs = {
        f"{target} {mode}": (await _answers(app, rig_ids, target, mode))[2].content
        for target in TARGETS
        for mode in MODES
    }
    reports = validate_many(glbs)
    failures = {name: errors_of(r) for name, r in reports.items() if r["issues"]["numErrors"]}
    assert not failures, failures


async def test_asrn_keeps_semantics_at_least_as_well_as_copy_on_average(
    app: FastAPI, rig_ids: dict[str, str]
) -> None:
    """Averaged over the real rigs, the network is no worse than the naive copy at keeping S_finger."""
    totals = {mode: [] for mode in ("asrn", "copy")}
    async with client_for(app, None) as client:
        for target in TARGETS[1:]:
            for mode in totals:
                body = {"source_rig": rig_ids[SOURCE], "target_rig": rig_ids[target], "motion": godot_poses()}
                result = (await client.post("/v1/retarget", json={**body, "mode": mode})).json()
                (scores,) = result["scores"].values()
                totals[mode].append(scores["s_finger_offdiag"])
    assert np.mean(totals["asrn"]) >= np.mean(totals["copy"]) - 0.01, totals


async def test_the_semantic_pass_raises_s_finger_on_the_real_poses(
    app: FastAPI, rig_ids: dict[str, str]
) -> None:
    """On by default; off (the faster setting), every real target rig's S_finger (the scores the service
    itself reports) is lower."""
    async with client_for(app, None) as client:
        for target in TARGETS[1:]:
            body = {"source_rig": rig_ids[SOURCE], "target_rig": rig_ids[target], "motion": godot_poses()}
            runs = {
                name: (await client.post("/v1/retarget", json={**body, **fields})).json()
                for name, fields in (
                    ("default", {}),
                    ("on", {"semantic_refinement": True}),
                    ("off", {"semantic_refinement": False}),
                )
            }
            assert runs["default"]["rotations"] == runs["on"]["rotations"]
            (on,), (off,) = runs["on"]["scores"].values(), runs["off"]["scores"].values()
            assert on["s_finger_offdiag"] > off["s_finger_offdiag"] + 0.005, (target, off, on)


@pytest.mark.parametrize(("field", "value"), [("anatomical_clamp", True), ("keep_contacts", True)])
async def test_the_decode_side_switches_reach_the_network_output(
    app: FastAPI, rig_ids: dict[str, str], field: str, value: bool
) -> None:
    body = {
        "source_rig": rig_ids[SOURCE],
        "target_rig": rig_ids["quaternius-superhero-male/Superhero_Male_FullBody.glb"],
        "motion": godot_poses(),
    }
    async with client_for(app, None) as client:
        default = (await client.post("/v1/retarget", json=body)).json()
        explicit = (await client.post("/v1/retarget", json={**body, field: value})).json()  # the default
        other = (await client.post("/v1/retarget", json={**body, field: not value})).json()
        tbs = (await client.post("/v1/retarget", json={**body, "mode": "tbs_copy", field: False})).json()
        plain_tbs = (await client.post("/v1/retarget", json={**body, "mode": "tbs_copy"})).json()
    assert default["rotations"] == explicit["rotations"]
    assert default["rotations"].keys() == other["rotations"].keys()
    assert any(not np.allclose(default["rotations"][n], other["rotations"][n]) for n in other["rotations"])
    assert tbs["rotations"] == plain_tbs["rotations"]  # both are for the network's output only
