"""Fault injection: a worker SIGKILLed mid-request, the service SIGKILLed during rig registration, a full
data directory (a read-only one: ``test_storage.py``). After each: clean answers (503 + Retry-After,
problem+json), a replaced worker, a store that passes the integrity check, and nothing lost that was
acknowledged."""

from __future__ import annotations

import asyncio
import hashlib
import os
import random
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import AsyncIterator
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI

from service.main import create_app
from tests.reliability.conftest import rel_settings
from tests.reliability.support import (
    KEYS,
    RIGS,
    Server,
    asgi_client,
    check_error_body,
    fixture_files,
    store_integrity,
)

KILL_ROUNDS = int(os.environ.get("REL_KILL_ROUNDS", "3"))
AUTH = {"Authorization": f"Bearer {KEYS['alice']}"}
FBX = RIGS / "rocketbox-male-adult-01" / "Male_Adult_01.fbx"


# ---------------------------------------------------------------------------------- worker killed mid-task
@pytest.fixture
async def fault_app(tmp_path: Path, tiny_model: Path) -> AsyncIterator[FastAPI]:
    app = create_app(rel_settings(tmp_path / "data", tiny_model, max_upload_mb=8))
    async with app.router.lifespan_context(app):
        yield app


@pytest.mark.anyio
async def test_worker_killed_mid_request(fault_app: FastAPI) -> None:
    pool = fault_app.state.pool
    crashed = 0
    async with asgi_client(fault_app) as client:
        for attempt in range(3):
            data = FBX.read_bytes() + b"\0" * (attempt + 1)  # new bytes each time: a real registration
            pids = pool.pids()
            task = asyncio.create_task(client.post("/v1/rigs", files={"file": (FBX.name, data)}))
            deadline = time.monotonic() + 10
            while pool.busy == 0:
                assert time.monotonic() < deadline
                await asyncio.sleep(0.005)
            os.kill(pids[0], signal.SIGKILL)
            r = await task
            if r.status_code == 503:
                crashed += 1
                assert r.json()["type"] == "urn:s2h:problem:worker-crashed" and r.headers["retry-after"]
            else:  # the task finished before the signal landed
                assert r.status_code == 201, r.text
            assert await asyncio.to_thread(pool.wait_ready, 60)
            assert pool.pids() != pids, "the killed worker was not replaced"
            retry = await client.post("/v1/rigs", files={"file": (FBX.name, data)})
            assert retry.status_code in (200, 201), retry.text  # the client's retry succeeds
    assert crashed >= 2 and pool.restarts >= crashed
    store_integrity(fault_app.state.settings.data_dir)


# ------------------------------------------------------------------------- service killed mid-registration
def _variant(path: Path, n: int) -> bytes:
    """Distinct bytes of the same rig: trailing whitespace (glTF JSON) or zeros (GLB); FBX as is."""
    data = path.read_bytes()
    if n == 0 or path.suffix.lower() == ".fbx":
        return data
    return data + (b" " if path.suffix.lower() == ".gltf" else b"\0") * (4 * n)


def _upload_all(
    base: str, files: list[Path], salt: int, sent: dict[str, Path], acked: set[str], stop: threading.Event
) -> None:
    """Register fresh variants of ``files`` until the server dies (each one is a real registration)."""
    with httpx.Client(base_url=base, headers=AUTH, timeout=30) as client:
        for n in range(1000):
            path = files[n % len(files)]
            data = _variant(path, salt * 1000 + n)
            digest = hashlib.sha256(data).hexdigest()
            sent[digest] = path
            if stop.is_set():
                return
            try:
                r = client.post("/v1/rigs", files={"file": (path.name, data)})
            except httpx.HTTPError:
                return
            if r.status_code in (200, 201):
                acked.add(digest)


def _verify(base: str, sent: dict[str, Path], acked: set[str]) -> int:
    """Every listed rig's file is byte-identical to an upload, and every acknowledged upload is listed."""
    with httpx.Client(base_url=base, headers=AUTH, timeout=30) as client:
        present = set()
        for rig in client.get("/v1/rigs").json()["data"]:
            body = client.get(f"/v1/rigs/{rig['id']}/file").content
            digest = hashlib.sha256(body).hexdigest()
            assert digest in sent, "a stored file matches no upload"
            present.add(digest)
    missing = acked - present
    assert not missing, f"{len(missing)} acknowledged rigs lost"
    return len(present)


def test_sigkill_during_registration_leaves_every_rig_whole_or_absent(
    tmp_path: Path, tiny_model: Path
) -> None:
    """Three uploaders register fresh rigs until the server is SIGKILLed at a random instant; after each
    restart: integrity check, every stored upload byte-identical to one sent, every 200/201 still there."""
    data_dir = tmp_path / "data"
    files = [p for p in fixture_files() if p.suffix.lower() != ".fbx"]
    rng = random.Random(8)
    sent: dict[str, Path] = {}
    acked: set[str] = set()
    figures = []
    for round_ in range(KILL_ROUNDS):
        server = Server(data_dir, tiny_model, tmp_path / f"server-{round_}.log")
        server.wait_ready()
        present = _verify(server.base, sent, acked)  # after the previous kill: nothing acked lost
        acked_before, sent_before = len(acked), len(sent)
        stop = threading.Event()
        threads = [
            threading.Thread(
                target=_upload_all, args=(server.base, files[k::3], round_ * 3 + k, sent, acked, stop)
            )
            for k in range(3)
        ]
        for t in threads:
            t.start()
        time.sleep(rng.uniform(0.3, 1.5))
        server.kill()  # SIGKILL: no shutdown, no flush, workers killed too
        stop.set()
        for t in threads:
            t.join(30)
        counts = store_integrity(data_dir)
        figures.append(
            {
                "present": present,
                "sent": len(sent) - sent_before,
                "acked": len(acked) - acked_before,
                "stored_after_kill": counts["rigs"],
            }
        )
        # in flight at the kill = sent - acked: those are either whole or absent (checked at the next start)
    print(f"\nSIGKILL rounds: {figures}")
    server = Server(data_dir, tiny_model, tmp_path / "server-final.log")
    try:
        server.wait_ready()
        total = _verify(server.base, sent, acked)
        with httpx.Client(base_url=server.base, headers=AUTH, timeout=60) as client:
            for path in files:  # the service registers normally after all the kills
                r = client.post("/v1/rigs", files={"file": (path.name, _variant(path, 999_999))})
                assert r.status_code == 201, r.text
    finally:
        server.stop()
    assert store_integrity(data_dir)["rigs"] == total + len(files)
    assert sum(f["sent"] - f["acked"] for f in figures) >= 1, "no kill landed during a registration"


# ------------------------------------------------------------------------------ disk full and read-only
def _mount_tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    if shutil.which("mount") is None:
        return False
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True
    )
    return done.returncode == 0


def _remount(path: Path, mode: str) -> None:
    subprocess.run(["mount", "-o", f"remount,{mode}", str(path)], check=True, capture_output=True)


def _assert_store_503(r: httpx.Response) -> None:
    assert r.status_code == 503, r.text
    body = r.json()
    assert body["type"] == "urn:s2h:problem:store-unavailable" and int(r.headers["retry-after"]) >= 1, body
    assert r.headers["content-type"].startswith("application/problem+json")
    check_error_body(r.status_code, r.headers, r.content, context="store")  # no path, no traceback


def _fill_until_503(client: httpx.Client, files: list[Path]) -> tuple[list[str], httpx.Response]:
    stored: list[str] = []
    for k in range(200):
        path = files[k % len(files)]
        data = path.read_bytes() + k.to_bytes(4, "little")  # distinct bytes each time
        r = client.post("/v1/rigs", files={"file": (path.name, data)})
        if r.status_code == 503:
            return stored, r
        assert r.status_code == 201, r.text
        stored.append(r.json()["id"])
    raise AssertionError("the data directory never filled up")


def test_disk_full_and_read_only_data_dir(tmp_path: Path, tiny_model: Path) -> None:
    mnt = tmp_path / "small"
    files = [RIGS / "webxr-generic-hand" / "right.glb", RIGS / "webxr-generic-hand" / "left.glb"]
    if os.environ.get("REL_NO_MOUNT") != "1" and _mount_tmpfs(mnt, "2m"):
        mounted = True
        server = Server(mnt / "data", tiny_model, tmp_path / "server.log")
    else:  # no mount privilege: a file-size limit on the server process plays the full disk
        mounted = False
        server = Server(mnt / "data", tiny_model, tmp_path / "server.log", fsize_limit=1_500_000)
    try:
        server.wait_ready()
        with httpx.Client(base_url=server.base, headers=AUTH, timeout=60) as client:
            stored, full = _fill_until_503(client, files)
            _assert_store_503(full)
            assert stored, "nothing fit before the disk was full"
            assert client.get("/healthz").status_code == 200
            for rig_id in stored:  # what was stored is still served
                assert client.get(f"/v1/rigs/{rig_id}").status_code == 200
            assert client.get("/v1/rigs").json()["count"] == len(stored)
            r = client.delete(f"/v1/rigs/{stored[0]}")  # even a delete needs journal space
            assert r.status_code in (204, 503), r.text
            if r.status_code == 204:
                stored = stored[1:]
            else:
                _assert_store_503(r)
            if mounted:  # the disk grows again → writes work again, no restart needed
                _remount(mnt, "size=8m")
                r = client.post("/v1/rigs", files={"file": (files[0].name, files[0].read_bytes() + b"more")})
                assert r.status_code == 201, r.text
                stored.append(r.json()["id"])
                assert client.get("/v1/rigs").json()["count"] == len(stored)
        server.stop()
        counts = store_integrity(mnt / "data")
        assert counts["rigs"] == len(stored)
        print(
            f"\ndisk full ({'tmpfs 2 MiB' if mounted else 'RLIMIT_FSIZE'}): {len(stored)} rigs fit, "
            f"then {full.status_code}; store intact with {counts['rigs']} rigs"
        )
    finally:
        if server.proc.poll() is None:
            server.kill()
        if mounted:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True)
