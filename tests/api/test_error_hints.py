"""Errors that name the fix, for the commonest mistakes with curl and pose files (issue 19)."""

from __future__ import annotations

import json

import httpx
import pytest

from tests.api.api_support import assert_problem
from tests.conftest import FIXTURES

pytestmark = pytest.mark.anyio

GODOT_L = FIXTURES / "rigs" / "godot-xr-hand" / "hand_l.gltf"
SUPERHERO = FIXTURES / "rigs" / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"
POSES = json.loads((FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json").read_text())["poses"]
FORM = {"Content-Type": "application/x-www-form-urlencoded"}  # what curl -d sends without -H
JSON = {"Content-Type": "application/json"}


async def _register(client: httpx.AsyncClient, path: object) -> str:
    r = await client.post("/v1/rigs", files={"file": (path.name, path.read_bytes())})  # type: ignore[attr-defined]
    assert r.status_code in (200, 201), r.text
    return str(r.json()["id"])


def _body(rig: str, rotations: dict[str, object], target: str | None = None) -> dict[str, object]:
    motion = {"fps": 30, "rotations": rotations}
    return {"source_rig": rig, "target_rig": target or rig, "mode": "copy", "motion": motion}


def _pose(side: str, name: str) -> dict[str, list[list[float]]]:
    return {node: [q] for node, q in POSES[side][name].items()}


@pytest.mark.parametrize("path", ["/v1/retarget", "/v1/jobs"])
async def test_a_json_body_without_its_content_type_is_a_415_naming_the_header(
    alice: httpx.AsyncClient, path: str
) -> None:
    raw = json.dumps(_body("0" * 64, _pose("left", "OK"))).encode()
    for headers in (FORM, {"Content-Type": "text/plain"}, {}):
        problem = assert_problem(await alice.post(path, content=raw, headers=headers), 415)
        assert "Content-Type: application/json" in str(problem["detail"]), problem


async def test_patch_without_a_json_content_type_is_a_415(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, GODOT_L)
    raw = json.dumps({"overrides": {"left": {"index": {"splay_rotation_deg": 2}}}}).encode()
    problem = assert_problem(await alice.patch(f"/v1/rigs/{rig}", content=raw, headers=FORM), 415)
    assert "application/json" in str(problem["detail"])


@pytest.mark.parametrize("path", ["/v1/retarget", "/v1/jobs", "/v1/rigs/{rig}"])
async def test_malformed_json_is_a_400_with_line_and_column(alice: httpx.AsyncClient, path: str) -> None:
    rig = await _register(alice, GODOT_L)
    raw = b'{"source_rig": "abc",\n  "motion": {fps: 30}}'
    send = alice.patch if path.startswith("/v1/rigs") else alice.post
    r = await send(path.format(rig=rig), content=raw, headers=JSON)
    problem = assert_problem(r, 400, slug="malformed-json")
    assert (problem["line"], problem["column"]) == (2, 14), problem  # where {fps starts to go wrong
    assert "line 2, column 14" in str(problem["detail"])


async def test_field_paths_are_the_ones_sent(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, GODOT_L)
    body = _body(rig, {"Index_Proximal_L": [[0, 0, "x", 1]]})
    problem = assert_problem(await alice.post("/v1/retarget", json=body), 422, slug="validation")
    fields = [e["field"] for e in problem["errors"]]  # type: ignore[union-attr]
    assert fields == ["motion.rotations.Index_Proximal_L.0.2"], fields
    assert "tracks" not in str(problem["detail"])


async def test_an_unwrapped_pose_gets_the_shape_it_needs(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, GODOT_L)
    body = _body(rig, dict(POSES["left"]["OK"]))  # {node: [x, y, z, w]}, the shape of poses.json
    problem = assert_problem(await alice.post("/v1/retarget", json=body), 422, slug="validation")
    detail = str(problem["detail"])
    assert "one quaternion" in detail and "[[x, y, z, w]]" in detail, detail
    assert problem["errors"]


async def test_the_other_hands_pose_is_named_as_such(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, GODOT_L)
    problem = assert_problem(await alice.post("/v1/retarget", json=_body(rig, _pose("right", "OK"))), 422)
    detail = str(problem["detail"])
    assert "other hand" in detail and "left hand" in detail, detail


async def test_a_motion_that_moves_no_finger_is_a_422(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, GODOT_L)
    wrist_only = {"Wrist_L": [[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.38, 0.92]]}
    problem = assert_problem(await alice.post("/v1/retarget", json=_body(rig, wrist_only)), 422)
    assert "moves no finger" in str(problem["detail"]) and "Wrist_L" in str(problem["detail"])


async def test_a_hand_whose_fingers_do_not_move_is_a_warning(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, SUPERHERO)  # two hands; the motion moves the left index only
    body = _body(rig, {"index_01_l": [[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.26, 0.97]]})
    r = await alice.post("/v1/retarget", json=body)
    assert r.status_code == 200, r.text
    warnings = r.json()["warnings"]
    assert any("right hand" in w and "moves no finger" in w for w in warnings), warnings
    assert not any("left hand" in w and "moves no finger" in w for w in warnings), warnings
