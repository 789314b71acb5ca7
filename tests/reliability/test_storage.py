"""Storage on a real server (issue 23): per-tenant quotas, idempotency keys that expire, and a registry on a
read-only data directory that is served instead of refusing to start."""

from __future__ import annotations

import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.reliability.motion import clip
from tests.reliability.support import RIGS, Server, http_client, ready_server, store_integrity

GODOT_R, GODOT_L = RIGS / "godot-xr-hand" / "hand_r.gltf", RIGS / "godot-xr-hand" / "hand_l.gltf"
BIG = RIGS / "rocketbox-male-adult-01" / "Male_Adult_01.assimp.glb"
MAX_STORED_MB = 0.5


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[Server]:
    env = {
        "S2H_TENANT_MAX_RIGS": "2",
        "S2H_TENANT_MAX_STORED_MB": str(MAX_STORED_MB),
        "S2H_IDEMPOTENCY_KEY_TTL_S": "1",
    }
    with ready_server(tmp_path_factory.mktemp("rel-storage"), tiny_model, env) as srv:
        yield srv


def _upload(client: httpx.Client, path: Path, data: bytes | None = None) -> httpx.Response:
    return client.post("/v1/rigs", files={"file": (path.name, path.read_bytes() if data is None else data)})


def test_the_rig_count_quota_and_delete_frees_it(server: Server) -> None:
    with http_client(server.base, "alice") as alice:
        first, second = _upload(alice, GODOT_R), _upload(alice, GODOT_L)
        assert (first.status_code, second.status_code) == (201, 201), second.text
        third = _upload(alice, GODOT_R, GODOT_R.read_bytes() + b" ")  # other bytes: a new rig
        assert third.status_code == 409, third.text
        problem = third.json()
        assert problem["type"] == "urn:s2h:problem:storage-quota-exceeded"
        assert (problem["quota"], problem["limit"], problem["used"]) == ("rigs", 2, 2)
        assert "S2H_TENANT_MAX_RIGS" in problem["detail"]
        assert _upload(alice, GODOT_R).status_code == 200  # the same bytes again: the stored rig
        assert alice.delete(f"/v1/rigs/{second.json()['id']}").status_code == 204
        assert _upload(alice, GODOT_R, GODOT_R.read_bytes() + b" ").status_code == 201


def test_the_stored_bytes_quota_is_per_tenant(server: Server) -> None:
    with http_client(server.base, "bob") as bob:
        assert _upload(bob, BIG).status_code == 201
        r = _upload(bob, GODOT_R)
        assert r.status_code == 409, r.text
        problem = r.json()
        assert problem["quota"] == "stored-bytes" and problem["limit"] == int(MAX_STORED_MB * 2**20)
        assert problem["used"] == BIG.stat().st_size


def test_idempotency_keys_expire(server: Server) -> None:
    with http_client(server.base, "alice") as alice:
        rig: dict[str, Any] = alice.get("/v1/rigs").json()["data"][0]
        body = {"source_rig": rig["id"], "target_rig": rig["id"], "mode": "copy", "motion": clip(rig, 3)}
        key = {"Idempotency-Key": "order-42"}
        first = alice.post("/v1/jobs", json=body, headers=key)
        again = alice.post("/v1/jobs", json=body, headers=key)
        assert first.status_code == again.status_code == 202, again.text
        assert again.headers["location"] == first.headers["location"]
        reused = alice.post("/v1/jobs", json={**body, "mode": "tbs_copy"}, headers=key)
        assert reused.status_code == 422  # within its lifetime, another body is refused
        time.sleep(1.3)  # S2H_IDEMPOTENCY_KEY_TTL_S = 1
        later = alice.post("/v1/jobs", json={**body, "mode": "tbs_copy"}, headers=key)
        assert later.status_code == 202, later.text
        assert later.headers["location"] != first.headers["location"]  # expired: a new job


def test_a_read_only_data_directory_serves_reads_and_refuses_writes(tmp_path: Path, tiny_model: Path) -> None:
    """The data directory bind-mounted read-only: the server starts, ``/readyz`` is 200 and says the store
    is read-only, every read answers as before, every write is a 503 ``store-unavailable`` naming the cause
    (no path), and the files on it are byte-identical afterwards. Before: the server exited at startup."""
    src, ro = tmp_path / "src", tmp_path / "ro"
    first = Server(src, tiny_model, tmp_path / "first.log")
    first.wait_ready()
    with http_client(first.base) as client:
        rig = _upload(client, GODOT_R).json()
        job = client.post(
            "/v1/jobs",
            json={"source_rig": rig["id"], "target_rig": rig["id"], "mode": "copy", "motion": clip(rig, 3)},
        )
        assert job.status_code == 202, job.text
        deadline = time.monotonic() + 60
        while client.get(job.headers["location"]).json()["status"] != "succeeded":
            assert time.monotonic() < deadline
            time.sleep(0.1)
    first.stop()
    ro.mkdir()
    if (
        shutil.which("mount") is None
        or subprocess.run(["mount", "--bind", str(src), str(ro)], capture_output=True).returncode != 0
    ):
        pytest.skip("no mount privilege for a read-only bind mount")
    try:
        subprocess.run(["mount", "-o", "remount,bind,ro", str(ro)], check=True, capture_output=True)
        before = {p.name: p.read_bytes() for p in src.iterdir()}
        server = Server(ro, tiny_model, tmp_path / "ro.log")
        try:
            server.wait_ready()
            with http_client(server.base) as client:
                ready = client.get("/readyz").json()
                assert "read-only" in ready["store"], ready
                assert client.get("/v1/rigs").json()["count"] == 1
                assert client.get(f"/v1/rigs/{rig['id']}").status_code == 200
                assert client.get(f"/v1/rigs/{rig['id']}/file").content == GODOT_R.read_bytes()
                assert client.get(job.headers["location"]).json()["status"] == "succeeded"
                assert client.get(job.headers["location"] + "/result").status_code == 200
                body = {
                    "source_rig": rig["id"],
                    "target_rig": rig["id"],
                    "mode": "copy",
                    "motion": clip(rig, 3),
                }
                assert client.post("/v1/retarget", json=body).status_code == 200  # computing needs no write
                writes = [
                    _upload(client, GODOT_L),
                    client.delete(f"/v1/rigs/{rig['id']}"),
                    client.patch(
                        f"/v1/rigs/{rig['id']}",
                        json={"overrides": {"right": {"index": {"splay_rotation_deg": 5}}}},
                    ),
                    client.post("/v1/jobs", json=body),
                ]
                for r in writes:
                    assert r.status_code == 503, (r.request.method, r.text)
                    problem = r.json()
                    assert problem["type"] == "urn:s2h:problem:store-unavailable", problem
                    assert "read-only" in problem["detail"] and int(r.headers["retry-after"]) >= 1
        finally:
            server.stop()
        assert "Traceback" not in server.log_text()
        assert {p.name: p.read_bytes() for p in src.iterdir()} == before
        assert store_integrity(src)["rigs"] == 1
    finally:
        subprocess.run(["umount", "-l", str(ro)], capture_output=True)
