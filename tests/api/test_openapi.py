"""The committed OpenAPI snapshot (clients/openapi.json) matches the app; `make openapi` regenerates it."""

from __future__ import annotations

import json
from pathlib import Path

from service.cli.main import openapi_text
from service.main import create_app
from service.settings import Settings

SNAPSHOT = Path(__file__).resolve().parents[2] / "clients" / "openapi.json"


def test_snapshot_has_not_drifted() -> None:
    current = openapi_text(create_app(Settings()).openapi())
    assert SNAPSHOT.read_text(encoding="utf-8") == current, (
        "clients/openapi.json is stale: run `make openapi`"
    )


def test_contract_names_are_in_the_schema() -> None:
    schema = json.loads(SNAPSHOT.read_text(encoding="utf-8"))
    paths = schema["paths"]
    for path, methods in {
        "/v1/rigs": {"get", "post"},
        "/v1/rigs/{rig_id}": {"get", "patch", "delete"},
        "/v1/rigs/{rig_id}/file": {"get"},
        "/v1/retarget": {"post"},
        "/v1/jobs": {"post"},
        "/v1/jobs/{job_id}": {"get"},
        "/v1/jobs/{job_id}/result": {"get"},
        "/healthz": {"get"},
        "/readyz": {"get"},
        "/metrics": {"get"},
    }.items():
        assert methods <= set(paths[path]), path
    rig = schema["components"]["schemas"]["Rig"]["properties"]
    assert set(rig) == {"id", "name", "format", "created_at", "hands", "animations", "warnings"}
    tracks = schema["components"]["schemas"]["MotionTracks"]["properties"]
    assert "x, y, z, w" in tracks["rotations"]["description"]
    assert "glTF node-local" in tracks["rotations"]["description"]
