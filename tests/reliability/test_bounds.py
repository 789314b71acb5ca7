"""Numbers that size an allocation are bounded before any work, on a real server (`s2h serve`).

The probe of issue 23 found ``motion.fps = 1e9`` on 30 frames costing the worker 4.5 GB and a 500 after
7–16 s (a smoothing window of ``seconds × fps`` frames), ``fps = 1e308`` a 500 at once and ``tbs_copy``
answering 200 to it. Each is now a 422 naming the bound, within a second, with the worker's peak memory
(``VmHWM``) unchanged; an animation whose keys span 10⁹ s is a 413 before it is sampled.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from service.retarget.errors import RetargetInputError
from service.retarget.motion import MAX_FPS, Motion
from tests.reliability.motion import clip
from tests.reliability.support import REPO, RIGS, Server, _children, http_client
from tests.rigs.gltf_factory import pack_glb, split_glb

GODOT_R = RIGS / "godot-xr-hand" / "hand_r.gltf"
ANIMATED = REPO / "fixtures" / "examples" / "hand_l_ok_pinch.glb"


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[Server]:
    tmp = tmp_path_factory.mktemp("rel-bounds")
    srv = Server(tmp / "data", tiny_model, tmp / "server.log", env={"S2H_REQUEST_TIMEOUT_S": "60"})
    try:
        srv.wait_ready()
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def client(server: Server) -> Iterator[httpx.Client]:
    with http_client(server.base) as c:
        yield c


def _peak_mb(pid: int) -> float:
    """The process's peak resident set (``VmHWM``), MiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return 0.0


def _worker_pid(server: Server) -> int:
    pids = _children(server.proc.pid)
    assert pids, "the server has no worker process"
    return max(pids, key=_peak_mb)


def _rig(client: httpx.Client, path: Path, data: bytes | None = None) -> dict[str, Any]:
    r = client.post("/v1/rigs", files={"file": (path.name, data if data is not None else path.read_bytes())})
    assert r.status_code in (200, 201), r.text
    body: dict[str, Any] = r.json()
    return body


@pytest.mark.parametrize("fps", [1e9, 1e308, MAX_FPS * 1.001])
@pytest.mark.parametrize("mode", ["asrn", "tbs_copy"])
@pytest.mark.parametrize("route", ["/v1/retarget", "/v1/jobs"])
def test_absurd_fps_is_a_422_within_a_second(
    server: Server, client: httpx.Client, fps: float, mode: str, route: str
) -> None:
    rig = _rig(client, GODOT_R)
    worker = _worker_pid(server)
    peak = _peak_mb(worker)
    body = {"source_rig": rig["id"], "target_rig": rig["id"], "mode": mode, "motion": clip(rig, 30, fps=fps)}
    t0 = time.monotonic()
    r = client.post(route, json=body)
    elapsed = time.monotonic() - t0
    assert r.status_code == 422, r.text
    assert "fps" in r.json()["detail"] and f"{MAX_FPS:g}" in r.json()["detail"], r.json()
    assert elapsed < 1.0, f"{elapsed:.2f} s"
    assert _peak_mb(worker) < peak + 50  # nothing of the clip's rate was allocated


def test_the_highest_fps_works(client: httpx.Client) -> None:
    rig = _rig(client, GODOT_R)
    for mode in ("asrn", "tbs_copy"):
        body = {"source_rig": rig["id"], "target_rig": rig["id"], "mode": mode}
        r = client.post("/v1/retarget", json={**body, "motion": clip(rig, 30, fps=MAX_FPS)})
        assert r.status_code == 200, r.text
        assert r.json()["fps"] == MAX_FPS


def _stretched(data: bytes, factor: float) -> bytes:
    """The GLB with every animation sampler's key times multiplied by ``factor`` (min/max too)."""
    gltf, bin_chunk = split_glb(data)
    assert bin_chunk is not None
    out = bytearray(bin_chunk)
    inputs = {s["input"] for a in gltf.get("animations", []) for s in a["samplers"]}
    for index in inputs:
        accessor = gltf["accessors"][index]
        view = gltf["bufferViews"][accessor["bufferView"]]
        offset = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
        times = np.frombuffer(bin_chunk, np.float32, accessor["count"], offset) * np.float32(factor)
        out[offset : offset + times.nbytes] = times.astype(np.float32).tobytes()
        for key in ("min", "max"):
            if key in accessor:
                accessor[key] = [float(np.float32(v * factor)) for v in accessor[key]]
    return pack_glb(gltf, bytes(out))


def test_an_animation_spanning_a_billion_seconds_is_refused_before_it_is_sampled(
    server: Server, client: httpx.Client
) -> None:
    data = _stretched(ANIMATED.read_bytes(), 1e9)
    assert struct.unpack_from("<4s", data)[0] == b"glTF"
    source = _rig(client, ANIMATED, data)
    target = _rig(client, GODOT_R)
    worker = _worker_pid(server)
    peak = _peak_mb(worker)
    body = {"source_rig": source["id"], "target_rig": target["id"], "mode": "tbs_copy"}
    t0 = time.monotonic()
    r = client.post("/v1/retarget", json={**body, "motion": {"animation": 0}, "hands": {"left": "right"}})
    elapsed = time.monotonic() - t0
    assert r.status_code == 413, r.text
    assert r.json()["type"] == "urn:s2h:problem:too-many-frames", r.json()
    assert elapsed < 2.0, f"{elapsed:.2f} s"
    assert _peak_mb(worker) < peak + 50
    r = client.post("/v1/jobs", json={**body, "motion": {"animation": 0}, "hands": {"left": "right"}})
    assert r.status_code == 202, r.text
    deadline = time.monotonic() + 30
    while (job := client.get(r.headers["location"]).json())["status"] in ("queued", "running"):
        assert time.monotonic() < deadline
        time.sleep(0.1)
    assert job["status"] == "failed" and job["error"]["status"] == 413, job


def test_motion_parse_bounds_fps_for_every_caller() -> None:
    """The offline CLI and a stored job's motion go through ``Motion.parse`` (not the HTTP schema)."""
    track = {"n": [[0.0, 0.0, 0.0, 1.0]] * 30}
    assert Motion.parse(MAX_FPS, track).fps == MAX_FPS
    for fps in (1e9, 1e308, float("inf"), 0.0):
        with pytest.raises(RetargetInputError, match="fps"):
            Motion.parse(fps, track)
