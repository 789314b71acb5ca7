"""One real server process (`python -m service serve`) on loopback: probes, auth, an error body."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_real_server_on_loopback(tmp_path: Path, tiny_model: Path) -> None:
    port = _free_port()
    env = {
        **os.environ,
        "S2H_DATA_DIR": str(tmp_path / "data"),
        "S2H_MODEL": str(tiny_model),
        "S2H_WORKERS": "1",
        "S2H_API_KEYS": "alice:uvicorn-secret-key",
    }
    log = (tmp_path / "server.log").open("w+")
    proc = subprocess.Popen(
        [sys.executable, "-m", "service", "serve", "--port", str(port)],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                if httpx.get(f"{base}/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert proc.poll() is None, "server exited early"
            assert time.monotonic() < deadline, "server not ready in time"
            time.sleep(0.3)
        assert httpx.get(f"{base}/healthz").json() == {"status": "ok"}
        denied = httpx.get(f"{base}/v1/rigs")
        assert denied.status_code == 401 and denied.headers["content-type"].startswith(
            "application/problem+json"
        )
        listed = httpx.get(f"{base}/v1/rigs", headers={"Authorization": "Bearer uvicorn-secret-key"})
        assert listed.status_code == 200 and listed.json() == {"data": [], "count": 0}
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:  # pragma: no cover
            proc.kill()
    log.seek(0)
    text = log.read()
    log.close()
    assert "uvicorn-secret-key" not in text  # keys are never logged


def test_open_mode_refuses_a_public_bind(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("S2H_")}
    env["S2H_DATA_DIR"] = str(tmp_path)
    done = subprocess.run(
        [sys.executable, "-m", "service", "serve", "--host", "0.0.0.0", "--port", str(_free_port())],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "S2H_API_KEYS" in done.stderr
