"""Real server processes (`python -m service serve`) on loopback: probes, auth, SIGKILL mid-registration."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx

from service.store import SQLiteStore
from tests.servers import free_port, service_env, spawn_service, wait_ready

REPO = Path(__file__).resolve().parents[2]
FBX = REPO / "fixtures" / "rigs" / "rocketbox-male-adult-01" / "Male_Adult_01.fbx"
KEY = "uvicorn-secret-key"
AUTH = {"Authorization": f"Bearer {KEY}"}


@contextmanager
def server(data_dir: Path, model: Path, log_path: Path) -> Iterator[tuple[str, subprocess.Popen[bytes]]]:
    port = free_port()
    env = service_env(
        S2H_DATA_DIR=str(data_dir), S2H_MODEL=str(model), S2H_WORKERS="1", S2H_API_KEYS=f"alice:{KEY}"
    )
    with log_path.open("ab") as log:
        proc = spawn_service(port, env, log, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_ready(base, proc, log_path.read_text, poll_s=0.3)
        yield base, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:  # pragma: no cover
                proc.kill()


def test_real_server_on_loopback(tmp_path: Path, tiny_model: Path) -> None:
    log = tmp_path / "server.log"
    with server(tmp_path / "data", tiny_model, log) as (base, _):
        assert httpx.get(f"{base}/healthz").json() == {"status": "ok"}
        denied = httpx.get(f"{base}/v1/rigs")
        assert denied.status_code == 401 and denied.headers["content-type"].startswith(
            "application/problem+json"
        )
        listed = httpx.get(f"{base}/v1/rigs", headers=AUTH)
        assert listed.status_code == 200 and listed.json() == {"data": [], "count": 0}
        httpx.get(f"{base}/v1/rigs", headers={"Authorization": "Bearer not-the-key"})
    assert KEY not in log.read_text() and "not-the-key" not in log.read_text()  # keys are never logged


def test_sigkill_during_registration_leaves_rigs_whole(tmp_path: Path, tiny_model: Path) -> None:
    data = FBX.read_bytes()
    log = tmp_path / "server.log"
    with server(tmp_path / "data", tiny_model, log) as (base, proc):
        small = httpx.post(
            f"{base}/v1/rigs",
            content=(REPO / "fixtures/rigs/webxr-generic-hand/left.glb").read_bytes(),
            headers={**AUTH, "Content-Type": "model/gltf-binary"},
            timeout=60,
        )
        assert small.status_code == 201

        def upload() -> None:
            try:
                httpx.post(
                    f"{base}/v1/rigs",
                    content=data,
                    headers={**AUTH, "Content-Type": "application/octet-stream"},
                    timeout=60,
                )
            except httpx.TransportError:
                pass

        thread = threading.Thread(target=upload)
        thread.start()
        time.sleep(0.15)
        os.killpg(proc.pid, signal.SIGKILL)  # the server and its worker, mid-registration
        proc.wait(30)
        thread.join(60)

    store = SQLiteStore(tmp_path / "data")
    assert store.integrity_check()
    store.close()
    with server(tmp_path / "data", tiny_model, log) as (base, _):
        rigs = httpx.get(f"{base}/v1/rigs", headers=AUTH).json()["data"]
        assert small.json()["id"] in {r["id"] for r in rigs}
        for rig in rigs:  # every rig listed is whole: its record and its original bytes
            assert httpx.get(f"{base}/v1/rigs/{rig['id']}", headers=AUTH).status_code == 200
            original = httpx.get(f"{base}/v1/rigs/{rig['id']}/file", headers=AUTH).content
            assert original in (data, small.request.content)
        again = httpx.post(
            f"{base}/v1/rigs",
            content=data,
            headers={**AUTH, "Content-Type": "application/octet-stream"},
            timeout=60,
        )
        assert again.status_code in (200, 201)


def test_open_mode_refuses_a_public_bind(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "service", "serve", "--host", "0.0.0.0", "--port", str(free_port())],
        cwd=REPO,
        env=service_env(S2H_DATA_DIR=str(tmp_path)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "S2H_API_KEYS" in done.stderr
