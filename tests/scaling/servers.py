"""Real service replicas (``python -m service serve``) on loopback ports sharing one PostgreSQL database."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from tests.servers import free_port, service_env, spawn_service, wait_ready

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "fixtures"
GODOT_L = FIXTURES / "rigs" / "godot-xr-hand" / "hand_l.gltf"
WEBXR_L = FIXTURES / "rigs" / "webxr-generic-hand" / "left.glb"
KEY = "scaling-secret-key"
AUTH = {"Authorization": f"Bearer {KEY}"}


@dataclass
class Replica:
    name: str
    database_url: str
    model: Path
    workdir: Path
    lease_s: float = 2.0
    workers: int = 1
    port: int = field(default_factory=free_port)
    proc: subprocess.Popen[bytes] | None = None

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def log(self) -> Path:
        return self.workdir / f"{self.name}.log"

    def client(self, timeout: float = 60) -> httpx.Client:
        return httpx.Client(base_url=self.base, headers=AUTH, timeout=timeout)

    def start(self, *, wait: bool = True) -> Replica:
        env = service_env(
            S2H_DATABASE_URL=self.database_url,
            S2H_DATA_DIR=str(self.workdir / f"{self.name}-data"),
            S2H_MODEL=str(self.model),
            S2H_WORKERS=str(self.workers),
            S2H_WORKER_NICENESS="0",  # the tests tell the busy replica by its workers' CPU, on a busy box
            S2H_API_KEYS=f"alice:{KEY}",
            S2H_JOB_LEASE_S=str(self.lease_s),
            S2H_MAX_UPLOAD_MB="64",
        )
        with self.log.open("ab") as log:
            self.proc = spawn_service(self.port, env, log, start_new_session=True)
        if wait:
            self.wait_ready()
        return self

    def wait_ready(self, timeout_s: float = 120) -> None:
        assert self.proc is not None
        wait_ready(self.base, self.proc, self.log.read_text, timeout_s=timeout_s)

    def worker_pids(self) -> list[int]:
        """The pool's spawned worker processes (children running multiprocessing's spawn_main)."""
        assert self.proc is not None
        out = []
        for child in _children(self.proc.pid):
            try:
                cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
            except OSError:
                continue
            if b"spawn_main" in cmdline:
                out.append(child)
        return out

    def kill(self) -> None:
        """SIGKILL the whole replica (server and its workers): no shutdown code runs."""
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(30)

    def stop(self) -> None:
        """Graceful stop (SIGTERM), as an orchestrator does."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:  # pragma: no cover
                self.kill()


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out.extend(int(c) for c in (task / "children").read_text().split())
        except OSError:
            continue
    return out


def cpu_ticks(pid: int) -> int:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime + stime


def godot_clip(frames: int) -> dict[str, object]:
    """Alternates two real godot poses ('Default pose', 'Pinch Tight'), node-local xyzw."""
    poses = json.loads((FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json").read_text())
    left = poses["poses"]["left"]
    a, b = left["Default pose"], left["Pinch Tight"]
    names = sorted(set(a) & set(b))
    return {
        "fps": 30,
        "rotations": {n: [a[n] if (k // 15) % 2 == 0 else b[n] for k in range(frames)] for n in names},
    }


def register(client: httpx.Client, path: Path) -> httpx.Response:
    return client.post("/v1/rigs", files={"file": (path.name, path.read_bytes())})


def wait_job(
    client: httpx.Client,
    job_id: str,
    timeout_s: float = 120,
    until: tuple[str, ...] = ("succeeded", "failed"),
) -> dict[str, object]:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            body: dict[str, object] = client.get(f"/v1/jobs/{job_id}").json()
            if body["status"] in until:
                return body
        except httpx.TransportError:
            pass
        assert time.monotonic() < deadline, f"job {job_id} not {until} in time"
        time.sleep(0.1)
