"""The fast body parser (service/api/body.py) behaves exactly like a declared ``body: RetargetRequest``.

A reference app declares the body the FastAPI way; the fast route parses it with ``retarget_body``. Both
use the service's error handlers, so for every body below the status and the problem+json must be equal
(field paths, messages, counts), and for every valid body the validated request must be equal (arrays
compared as lists). Then the real endpoints: a bad track still names its field on ``/v1/retarget`` and
``/v1/jobs``, a clip at the sync limit works, and every request field reaches the worker's task.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
from collections.abc import AsyncIterator
from typing import Any

import httpx
import numpy as np
import pytest
from fastapi import FastAPI, Request

from service.api.body import RetargetBody, parse_fast, retarget_body
from service.api.errors import install_error_handlers
from service.api.schemas import RetargetRequest
from service.app.retarget import task_arguments
from service.store import RigRow
from service.tasks.retarget import RetargetTask
from tests.api.api_support import SYNC_MAX_FRAMES, assert_problem

pytestmark = pytest.mark.anyio

Q = [0.0, 0.0, 0.2588, 0.9659]


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


@pytest.fixture(scope="module")
def reference_app() -> FastAPI:
    app = FastAPI()
    install_error_handlers(app)

    @app.post("/ref")
    async def ref(body: RetargetRequest) -> dict[str, Any]:
        return body.model_dump(mode="json", exclude_none=True)

    @app.post("/fast")
    async def fast(request: Request) -> dict[str, Any]:
        parsed: RetargetBody = await retarget_body(request)
        rotations = parsed.request["motion"].get("rotations")
        if rotations is not None:  # the fast path's promise: float64 (T, 4) arrays, T = frames
            assert all(isinstance(q, np.ndarray) and q.dtype == np.float64 for q in rotations.values())
            assert {q.shape for q in rotations.values()} == {(parsed.frames, 4)}
            assert parsed.nodes == len(rotations)
        return {"request": _plain(parsed.request), "json_request": parsed.json_request()}

    return app


@pytest.fixture
async def client(reference_app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    transport = httpx.ASGITransport(app=reference_app, raise_app_exceptions=False)
    async with httpx.AsyncClient(transport=transport, base_url="http://test") as c:
        yield c


def body(**motion: Any) -> dict[str, Any]:
    return {"source_rig": "a", "target_rig": "b", "motion": motion or {"fps": 30, "rotations": {"n": [Q]}}}


J = {"content-type": "application/json"}
VALID: list[tuple[str, bytes, dict[str, str]]] = [
    ("minimal", json.dumps(body()).encode(), J),
    ("ints", json.dumps(body(fps=24, rotations={"a": [[0, 0, 0, 1]] * 3, "b": [Q] * 3})).encode(), J),
    ("bools", json.dumps(body(fps=30, rotations={"a": [[False, False, False, True]]})).encode(), J),
    ("numeric strings", json.dumps(body(fps=30, rotations={"a": [["0", "0", "0", "1"]]})).encode(), J),
    ("big int", json.dumps(body(fps=30, rotations={"a": [[0, 0, 3**70, 2**70 + 1]]})).encode(), J),
    (
        "unnormalised",
        json.dumps(body(fps=30, rotations={"a": [[0, 0, 0, 7.5], [1e-3, 0, 0, 0]]})).encode(),
        J,
    ),
    (
        "every field",
        json.dumps(
            {
                **body(fps=30.5, rotations={"a": [Q, Q]}),
                "mode": "tbs_copy",
                "frame_policy": "resample",
                "anatomical_clamp": False,
                "keep_contacts": False,
                "hands": {"left": "right"},
            }
        ).encode(),
        J,
    ),
    ("hands null", json.dumps({**body(), "hands": None}).encode(), J),
    ("animation by name", json.dumps(body(animation="Walk")).encode(), J),
    ("animation by index", json.dumps(body(animation=2)).encode(), J),
    ("+json media type", json.dumps(body()).encode(), {"content-type": "application/vnd.s2h+json"}),
    ("charset", json.dumps(body()).encode(), {"content-type": "application/json; charset=utf-8"}),
    ("unicode names", json.dumps(body(fps=30, rotations={"Hand_Ä_指": [Q]})).encode(), J),
]
INVALID: list[tuple[str, bytes, dict[str, str]]] = [
    ("not json", b"{not json", J),
    ("NaN literal", json.dumps(body()).replace("0.0,", "NaN,", 1).encode(), J),
    ("Infinity fps", json.dumps(body()).replace('"fps": 30', '"fps": Infinity').encode(), J),
    ("1e400", json.dumps(body()).replace("0.9659", "1e400").encode(), J),
    ("empty", b"", J),
    ("text/plain", json.dumps(body()).encode(), {"content-type": "text/plain"}),
    ("no content type", json.dumps(body()).encode(), {}),
    ("top-level list", b"[1, 2]", J),
    ("empty object", b"{}", J),
    ("no motion", json.dumps({"source_rig": "a", "target_rig": "b"}).encode(), J),
    ("empty motion", json.dumps(body(**{"": None}) | {"motion": {}}).encode(), J),
    ("no rotations", json.dumps(body(fps=30)).encode(), J),
    ("empty rotations", json.dumps(body(fps=30, rotations={})).encode(), J),
    ("rotations list", json.dumps(body(fps=30, rotations=[[Q]])).encode(), J),
    ("empty track", json.dumps(body(fps=30, rotations={"a": []})).encode(), J),
    ("track dict", json.dumps(body(fps=30, rotations={"a": {"0": Q}})).encode(), J),
    ("flat track", json.dumps(body(fps=30, rotations={"a": Q})).encode(), J),
    ("3 components", json.dumps(body(fps=30, rotations={"a": [Q, [0, 0, 1]]})).encode(), J),
    ("5 components", json.dumps(body(fps=30, rotations={"a": [[0, 0, 0, 1, 0]]})).encode(), J),
    ("too deep", json.dumps(body(fps=30, rotations={"a": [[Q]]})).encode(), J),
    ("a word", json.dumps(body(fps=30, rotations={"a": [[0, 0, "x", 1]]})).encode(), J),
    ("null", json.dumps(body(fps=30, rotations={"a": [[0, 0, None, 1]]})).encode(), J),
    ("zero quaternion", json.dumps(body(fps=30, rotations={"a": [Q, [0, 0, 0, 0]]})).encode(), J),
    ("ragged nodes", json.dumps(body(fps=30, rotations={"a": [Q, Q], "b": [Q]})).encode(), J),
    ("fps 0", json.dumps(body(fps=0, rotations={"a": [Q]})).encode(), J),
    ("fps word", json.dumps(body(fps="fast", rotations={"a": [Q]})).encode(), J),
    ("extra motion field", json.dumps(body(fps=30, rotations={"a": [Q]}, loop=True)).encode(), J),
    ("extra field", json.dumps({**body(), "colour": "red"}).encode(), J),
    ("bad mode", json.dumps({**body(), "mode": "magic"}).encode(), J),
    ("bad hands", json.dumps({**body(), "hands": {"left": "middle"}}).encode(), J),
    ("empty rig id", json.dumps({**body(), "source_rig": ""}).encode(), J),
    (
        "envelope and track",
        json.dumps({**body(fps=30, rotations={"a": [[0, 0, 0]]}), "mode": "x"}).encode(),
        J,
    ),
    ("animation -1", json.dumps(body(animation=-1)).encode(), J),
    ("animation and rotations", json.dumps(body(animation="a", rotations={"a": [Q]})).encode(), J),
    ("deep nesting", b"[" * 5000 + b"]" * 5000, J),
    ("not utf-8", b'{"source_rig": "\xff\xfe"}', J),
]


@pytest.mark.parametrize("name,raw,headers", VALID, ids=[c[0] for c in VALID])
async def test_valid_bodies_give_the_same_request(
    client: httpx.AsyncClient, name: str, raw: bytes, headers: dict[str, str]
) -> None:
    ref = await client.post("/ref", content=raw, headers=headers)
    fast = await client.post("/fast", content=raw, headers=headers)
    assert ref.status_code == fast.status_code == 200, (ref.text, fast.text)
    assert fast.json()["request"] == ref.json()
    assert fast.json()["json_request"] == ref.json()


@pytest.mark.parametrize("name,raw,headers", INVALID, ids=[c[0] for c in INVALID])
async def test_invalid_bodies_give_the_same_problem(
    client: httpx.AsyncClient, name: str, raw: bytes, headers: dict[str, str]
) -> None:
    ref = await client.post("/ref", content=raw, headers=headers)
    fast = await client.post("/fast", content=raw, headers=headers)
    assert ref.status_code in (400, 415, 422), ref.text
    assert fast.status_code == ref.status_code, (ref.text, fast.text)
    assert fast.headers["content-type"] == ref.headers["content-type"]
    problem, expected = fast.json(), ref.json()
    assert problem.pop("instance") == "/fast" and expected.pop("instance") == "/ref"
    assert problem == expected


# -- the real endpoints --------------------------------------------------------------------------------
def _clip(names: list[str], frames: int) -> dict[str, Any]:
    t = np.linspace(0.0, 1.0, frames)
    angle = 0.5 * np.sin(2 * np.pi * t)
    q = np.stack([np.zeros_like(t), np.zeros_like(t), np.sin(angle / 2), np.cos(angle / 2)], axis=1)
    return {"fps": 30, "rotations": {n: q.tolist() for n in names}}


async def _rig(client: httpx.AsyncClient) -> tuple[str, list[str]]:
    from test_retarget_basic import GODOT_L

    response = await client.post("/v1/rigs", files={"file": (GODOT_L.name, GODOT_L.read_bytes())})
    assert response.status_code in (200, 201), response.text
    rig = response.json()
    names = [n for n in rig["hands"]["left"]["fingers"]["index"][:3] if n]
    return str(rig["id"]), names


@pytest.mark.parametrize("path", ["/v1/retarget", "/v1/jobs"])
async def test_a_bad_track_is_a_422_naming_the_field(alice: httpx.AsyncClient, path: str) -> None:
    rig, names = await _rig(alice)
    clip = _clip(names, 5)
    clip["rotations"][names[1]][3] = [0.0, 0.0, 0.0, 0.0]
    r = await alice.post(path, json={"source_rig": rig, "target_rig": rig, "mode": "copy", "motion": clip})
    problem = assert_problem(r, 422, slug="validation")
    assert problem["detail"] == (
        f"motion.rotations: Value error, rotations[{names[1]!r}][3] is a zero-length quaternion"
    )
    clip = _clip(names, 5)
    clip["rotations"][names[0]][2] = [0.0, "x", 0.0, 1.0]
    r = await alice.post(path, json={"source_rig": rig, "target_rig": rig, "mode": "copy", "motion": clip})
    problem = assert_problem(r, 422, slug="validation")
    assert problem["errors"] == [
        {
            "field": f"motion.rotations.{names[0]}.2.1",
            "message": "Input should be a valid number, unable to parse string as a number",
        }
    ]


async def test_a_clip_at_the_sync_limit_and_a_long_job(alice: httpx.AsyncClient) -> None:
    rig, names = await _rig(alice)
    body = {"source_rig": rig, "target_rig": rig, "mode": "copy", "motion": _clip(names, SYNC_MAX_FRAMES)}
    r = await alice.post("/v1/retarget", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["frames"] == SYNC_MAX_FRAMES
    over = {**body, "motion": _clip(names, SYNC_MAX_FRAMES + 1)}
    assert_problem(await alice.post("/v1/retarget", json=over), 413)
    long = {**body, "motion": _clip(names, 20 * SYNC_MAX_FRAMES)}
    created = await alice.post("/v1/jobs", json=long, headers={"Idempotency-Key": "fast-body-long"})
    assert created.status_code == 202, created.text
    again = await alice.post("/v1/jobs", json=long, headers={"Idempotency-Key": "fast-body-long"})
    assert again.status_code == 202 and again.json()["id"] == created.json()["id"]  # same stored request
    job = created.json()["id"]
    for _ in range(600):
        state = (await alice.get(f"/v1/jobs/{job}")).json()
        if state["status"] in ("succeeded", "failed"):
            break
        await asyncio.sleep(0.05)
    assert state["status"] == "succeeded", state
    result = (await alice.get(f"/v1/jobs/{job}/result")).json()
    assert result["frames"] == 20 * SYNC_MAX_FRAMES
    sync = (await alice.post("/v1/retarget", json={**body, "motion": _clip(names, SYNC_MAX_FRAMES)})).json()
    assert result["rotations"].keys() == sync["rotations"].keys()


class _Store:
    def get_rig(self, tenant: str, rig_id: str) -> RigRow:
        return RigRow(
            tenant=tenant,
            id=rig_id,
            name="r",
            format="glb",
            created_at="2026-01-01T00:00:00Z",
            content_sha256="0" * 64,
            size=1,
            filename=None,
            media_type="model/gltf-binary",
            record_text='{"r": 1}',
            etag="e",
        )


def test_every_request_field_reaches_the_task() -> None:
    """Each RetargetRequest field is a RetargetTask field (or names the rigs and the motion, which the task
    carries as keys and arrays): a field added to the schema cannot be dropped on its way to the worker."""
    carried = {f.name for f in dataclasses.fields(RetargetTask)}
    assert set(RetargetRequest.model_fields) - {"source_rig", "target_rig"} <= carried


def test_task_arguments_carry_the_request() -> None:
    request = {
        "source_rig": "s",
        "target_rig": "t",
        "mode": "tbs_copy",
        "motion": {"fps": 30.0, "rotations": {"a": [Q, Q]}},
        "keep_contacts": False,
    }
    task, source, target, source_file, target_file = task_arguments(
        _Store(),  # type: ignore[arg-type]
        "x",
        request,
        outputs=("json",),
        max_frames=10,
        sync=True,
    )
    assert source.load() == {"r": 1} and target.key == ("record", "t", "e")
    assert source_file is None and target_file is None  # no animation motion, no GLB output
    assert task.keep_contacts is False and task.semantic_refinement is True  # sent, and defaulted
    assert task.mode == "tbs_copy" and task.source.key == ("s", "e") and task.max_frames == 10
    rotations = task.motion["rotations"]
    assert isinstance(rotations["a"], np.ndarray) and rotations["a"].tolist() == [Q, Q]


@pytest.mark.parametrize("name,raw,headers", VALID, ids=[c[0] for c in VALID])
def test_plain_valid_bodies_take_the_fast_path(name: str, raw: bytes, headers: dict[str, str]) -> None:
    # numeric strings are valid, but only pydantic's lax rules accept them (orjson reads 2**70 as a float)
    expected_fast = name != "numeric strings"
    assert (parse_fast(raw, headers.get("content-type")) is not None) == expected_fast
