"""Numbers that size an allocation are bounded before any work, on a real server (`s2h serve`).

The probe of issue 23 found ``motion.fps = 1e9`` on 30 frames costing the worker 4.5 GB and a 500 after
7–16 s (a smoothing window of ``seconds × fps`` frames), ``fps = 1e308`` a 500 at once and ``tbs_copy``
answering 200 to it. Each is now a 422 naming the bound, within a second, with the worker's peak memory
(``VmHWM``) unchanged; an animation whose keys span 10⁹ s is a 413 before it is sampled.
"""

from __future__ import annotations

import json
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
from tests.reliability.support import REPO, RIGS, Server, _children, http_client, ready_server
from tests.rigs.gltf_factory import pack_glb, split_glb

GODOT_R = RIGS / "godot-xr-hand" / "hand_r.gltf"
ANIMATED = REPO / "fixtures" / "examples" / "hand_l_ok_pinch.glb"


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory, tiny_model: Path) -> Iterator[Server]:
    with ready_server(
        tmp_path_factory.mktemp("rel-bounds"), tiny_model, {"S2H_REQUEST_TIMEOUT_S": "60"}
    ) as srv:
        yield srv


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


def _healthz_worst_while(client: httpx.Client, base: str, send: Any) -> tuple[httpx.Response, float, float]:
    """Run ``send()`` in a thread while ``/healthz`` is polled: its answer, its duration and the worst
    ``/healthz`` latency meanwhile (s)."""
    import threading

    answer: list[httpx.Response] = []
    thread = threading.Thread(target=lambda: answer.append(send()))
    worst = 0.0
    with http_client(base) as poller:
        t0 = time.monotonic()
        thread.start()
        while thread.is_alive():
            t = time.monotonic()
            assert poller.get("/healthz").status_code == 200
            worst = max(worst, time.monotonic() - t)
            time.sleep(0.01)
        duration = time.monotonic() - t0
    thread.join()
    return answer[0], duration, worst


@pytest.mark.parametrize("route", ["/v1/retarget", "/v1/jobs"])
def test_a_huge_body_is_parsed_off_the_event_loop(server: Server, client: httpx.Client, route: str) -> None:
    """A 27 MiB body of 1.6 M frames (its parse holds the GIL for about a second) is a 413 naming the
    frame limit, and ``/healthz`` answers meanwhile: before, it waited for the whole parse."""
    rig = _rig(client, GODOT_R)
    node = next(iter(clip(rig, 1)["rotations"]))
    frames = 1_600_000
    raw = (
        f'{{"source_rig": "{rig["id"]}", "target_rig": "{rig["id"]}", "motion": {{"fps": 30, "rotations": '
        f'{{"{node}": [' + ",".join(["[0.01, 0.02, 0.03, 0.99]"] * frames) + "]}}}"
    ).encode()
    assert len(raw) > 27 * 2**20

    def send() -> httpx.Response:
        return client.post(route, content=raw, headers={"content-type": "application/json"})

    r, duration, worst = _healthz_worst_while(client, server.base, send)
    assert r.status_code == 413, r.text
    assert r.json()["frames"] == frames, r.json()
    # on the event loop the parse stalled /healthz for most of the request (0.8-1.1 of it)
    assert worst < 0.5 * duration, f"/healthz waited {worst:.2f} s during a {duration:.2f} s request"
    print(f"\n{route}: 413 after {duration:.2f} s; /healthz worst {worst * 1000:.0f} ms meanwhile")


def test_a_big_invalid_body_gets_the_same_problem_as_a_small_one(client: httpx.Client) -> None:
    """A body parsed in the parser process names its first error, their count and the pose-form hint as
    the event loop's parse does."""
    rig = _rig(client, GODOT_R)
    motion = clip(rig, 4000)
    nodes = list(motion["rotations"])
    for node in nodes[:3]:
        motion["rotations"][node][-1] = [0.0, 0.0, 0.0, "x"]
    big = {"source_rig": rig["id"], "target_rig": rig["id"], "motion": motion}
    small = {**big, "motion": {"fps": 30, "rotations": {n: [[0.0, 0.0, 0.0, "x"]] for n in nodes[:3]}}}
    answers = [client.post("/v1/retarget", json=body).json() for body in (big, small)]
    assert len(httpx.Request("POST", "/", json=big).content) > 2**20
    for problem in answers:
        assert problem["status"] == 422 and problem["detail"].endswith("(and 2 more)"), problem
    assert [e["message"] for e in answers[0]["errors"]] == [e["message"] for e in answers[1]["errors"]]
    rotations = {**motion["rotations"], nodes[0]: [0.0, 0.0, 0.0, 1.0]}
    pose = {**big, "motion": {"fps": 30, "rotations": rotations}}
    assert "is one quaternion" in client.post("/v1/retarget", json=pose).json()["detail"]
    broken = httpx.Request("POST", "/", json=big).content[:-100]
    r = client.post("/v1/retarget", content=broken, headers={"content-type": "application/json"})
    assert r.status_code == 400 and r.json()["line"] == 1, r.text
    assert r.json()["column"] == len(broken) + 1, r.json()


def test_a_gltf_of_ten_million_empty_objects_is_refused_before_it_is_parsed(
    server: Server, client: httpx.Client
) -> None:
    """The probe's 28.8 MiB glTF (``"extras": [{}, {}, …]``) registered after 14.8 s with the worker at
    1.65 GB; its values are counted before the JSON is parsed."""
    gltf = json.loads((RIGS / "godot-xr-hand" / "hand_r.gltf").read_bytes())
    data = json.dumps(gltf).encode()[:-1] + b', "extras": [' + b"{}," * 9_999_999 + b"{}]}"
    assert len(data) > 28 * 2**20
    peaks = {pid: _peak_mb(pid) for pid in _children(server.proc.pid)}
    t0 = time.monotonic()
    r = client.post("/v1/rigs", files={"file": ("empty.gltf", data)})
    elapsed = time.monotonic() - t0
    assert r.status_code == 413, r.text
    assert "values" in r.json()["detail"] and "S2H_MAX_RIG_JSON_VALUES" in r.json()["detail"], r.json()
    assert elapsed < 5.0, f"{elapsed:.2f} s"
    grown = {pid: _peak_mb(pid) - peak for pid, peak in peaks.items()}
    print(f"\n10 M empty objects: 413 after {elapsed:.2f} s, peak RSS growth {max(grown.values()):.0f} MiB")
    assert max(grown.values()) < 100, grown  # the upload's bytes, a copy or two, never 10 M objects
