"""Benchmark suite (issue 7): the ASRN's own speed against everything the service wraps around it.

Run with ``make bench-suite`` (part of ``make bench``) or ``.venv/bin/python bench/suite.py [--frames 30 300
3000] [--repeats 5] [--write]``. For each clip length T, two hands (source: the Quaternius superhero, target:
the Rocketbox male, both full-body rigs with two hands), it times, as the median of ``--repeats`` runs:

1. ``ort``: the bare onnxruntime forward of the shipped ``models/asrn.onnx`` on the ASM tensors of the clip,
   one call for both hands and all frames, ``B = 2``, through :class:`service.inference.AsrnModel` with the
   settings the workers use (1 intra-op thread, sequential, memory arena off) — the ceiling;
2. ``torch-eager``: the same network (``models.net.TBSRecon``, same shapes; weights from the ONNX file) in
   PyTorch eager mode, called once per hand per 8-frame window with stride 4 (the research code's
   ``window`` = 8 of the manifest, half-overlapping, each window's middle frames kept), one torch thread
   (as the service gives onnxruntime one intra-op thread per worker; it also keeps the peer from collapsing
   under CPU contention, so this is the stronger peer), ``torch.no_grad`` — the peer;
3. ``pipeline``: ``service.retarget.retarget(source_record, target_record, motion, mode="asrn")`` in
   process: node-local → hand-local, FK, ASM, network, 6D decoding, §2.7, node-local output, scores
   (3b: the other ``PAIR_THREADS`` setting; 3c: ``scores=False``);
4. ``http-json``: ``POST /v1/retarget`` against a ``python -m service serve`` started here (temporary
   ``S2H_DATA_DIR``, default settings: worker count, threads); the request body is encoded once before the
   clock starts, the timed part is send → full response body received;
5. ``http-glb``: the same with ``Accept: model/gltf-binary``;
6. ``register``: ``POST /v1/rigs`` of the largest fixture rig (cold: the rig is deleted before each upload,
   so parse + hand mapping + annotation run every time) and the cached re-upload (same bytes → 200).

The 30-frame target (row 4 within 3 × row 1) is also timed in pairs: :data:`PAIRED_ROUNDS` rounds, each one
request (defaults, then raw) and one bare call back to back, the per-round ratios' quartiles reported. Rows 1
and 4 are timed minutes apart, and on a shared VM the machine's speed moves in between.

Motion: generated, not captured — every finger joint of both source hands follows smooth sinusoids in
twist-bend-splay space (bends up to ~70°, splay ±8°, per-finger phases, 30 fps), converted to the source
rig's node-local rotations by the pipeline's own inverse map (:func:`service.retarget.nodes.node_rotations`).

It also reports the service's resident memory (server + worker processes, ``VmRSS`` from ``/proc``) after
start-up, after the suite and before/after 1,000 small (30-frame) requests. ``--write`` rewrites the
generated block of ``docs/performance.md`` and ``docs/performance.png``.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from machine import cpu_model, load_average

import service.retarget.pipeline as pipeline_module
from service.geometry.quat import axis_angle_to_quat, quat_to_matrix
from service.geometry.tbs import local_from_tbs
from service.inference import AsrnModel
from service.retarget import Motion, retarget, rig_from_record
from service.retarget.nodes import node_rotations
from service.retarget.rig import Rig
from service.rigs.register import register_rig

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(os.environ.get("S2H_FIXTURES", ROOT / "fixtures")) / "rigs"
SOURCE = FIXTURES / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"
TARGET = FIXTURES / "rocketbox-male-adult-01" / "Male_Adult_01.assimp.glb"
MODEL = ROOT / "models" / "asrn.onnx"
DOC = ROOT / "docs" / "performance.md"
PLOT = ROOT / "docs" / "performance.png"
BEGIN, END = "<!-- bench:suite:begin -->", "<!-- bench:suite:end -->"
FPS = 30.0
WINDOW, STRIDE = 8, 4


# -- machine -----------------------------------------------------------------------------------------------
def other_load() -> str:
    """Whether the training run (the known other CPU user) is alive."""
    try:
        out = subprocess.run(["pgrep", "-f", "models.train"], capture_output=True, text=True, check=False)
    except OSError:
        return "unknown"
    pids = [p for p in out.stdout.split() if p and int(p) != os.getpid()]
    return "training run active" if pids else "no training run"


def machine_line() -> str:
    return (
        f"{cpu_model()}, {os.cpu_count()} cores, load average (1/5/15 min) {load_average()}, {other_load()}; "
        f"Python {platform.python_version()}"
    )


# -- inputs ------------------------------------------------------------------------------------------------
def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    v = np.zeros((*angle.shape, 3))
    v[..., axis] = angle
    return quat_to_matrix(axis_angle_to_quat(v))


def generated_motion(rig: Rig, frames: int, fps: float = FPS) -> dict[str, np.ndarray]:
    """Smooth finger motion of every hand of ``rig`` as node-local (T, 4) xyzw rotations by node name."""
    t = np.arange(frames) / fps
    rotations: dict[str, np.ndarray] = {}
    for h, hand in enumerate(rig.hands.values()):
        Q = np.zeros((frames, 5, 3, 3, 3))
        for f in range(5):
            phase = 0.9 * f + 0.5 * h
            period = 2.4 + 0.3 * f
            curl = 0.5 * (1.0 - np.cos(2 * np.pi * t / period + phase))  # 0..1
            splay = 0.14 * np.sin(2 * np.pi * t / (1.7 * period) + phase)
            for j in range(3):
                bend = (1.2 if j == 0 else 1.0) * curl * (0.8 if f == 4 else 1.0)
                twist = 0.05 * np.sin(2 * np.pi * t / 3.1 + f + j)
                Q[:, f, j] = _rot(1, bend) @ (_rot(2, splay) if j == 0 else _rot(0, twist))
        L = local_from_tbs(Q, hand.model.R, hand.model.M)
        for node, q in node_rotations(rig.tree, hand.nodes, L).items():
            rotations[rig.tree.names[node]] = q
    return rotations


def asm_tensors(source: Rig, target: Rig, motion: Motion) -> tuple[np.ndarray, np.ndarray]:
    """The network's inputs for a clip as the pipeline builds them: asm (2, 1740, T), static (2, 243)."""
    from service.geometry.asm import asm, asm_flat
    from service.geometry.canonical import static_input
    from service.geometry.mirror import mirror_asm_flat
    from service.retarget.nodes import hand_local_rotations
    from service.retarget.pipeline import _node_rotations

    node_rot = _node_rotations(source.tree, motion)
    asm_in, static_in = [], []
    for side in sorted(source.hands):
        src, dst = source.hands[side], target.hands[side]
        L = hand_local_rotations(source.tree, src.nodes, node_rot, motion.frames)
        g, p = src.model.fk(L)
        flat = asm_flat(*asm(g, p, src.model.M))
        if side == "left":
            flat = mirror_asm_flat(flat)
        asm_in.append(flat.T)
        static_in.append(static_input(dst.model))
    return np.stack(asm_in).astype(np.float32), np.stack(static_in).astype(np.float32)


# -- PyTorch eager per window ------------------------------------------------------------------------------
def torch_net() -> Any:
    """``TBSRecon`` with the weights of the shipped ONNX file (matched by shape in graph order)."""
    import onnx
    import torch
    from onnx import numpy_helper

    from models.net import NetConfig, TBSRecon

    cfg = NetConfig()
    net = TBSRecon(cfg).eval()
    proto = onnx.load(str(MODEL))
    by_name = {i.name: numpy_helper.to_array(i) for i in proto.graph.initializer}
    state = net.state_dict()
    loaded = 0
    for name, tensor in state.items():
        if name in by_name and by_name[name].shape == tuple(tensor.shape):
            state[name] = torch.from_numpy(by_name[name].copy())
            loaded += 1
    net.load_state_dict(state)
    net.loaded_from_onnx = loaded == len(state)  # type: ignore[attr-defined]
    return net


def torch_windows(net: Any, asm_t: np.ndarray, static: np.ndarray) -> np.ndarray:
    """One eager call per hand per 8-frame window (stride 4); of overlapping windows the middle is kept."""
    import torch

    B, _, T = asm_t.shape
    out = np.zeros((B, 90, T), np.float32)
    with torch.no_grad():
        for b in range(B):
            s = torch.from_numpy(static[b : b + 1])
            starts = list(range(0, max(T - WINDOW, 0) + 1, STRIDE))
            if starts[-1] + WINDOW < T:
                starts.append(T - WINDOW)
            for start in starts:
                window = torch.from_numpy(np.ascontiguousarray(asm_t[b : b + 1, :, start : start + WINDOW]))
                y = net(window, s).numpy()[0]
                lo = 0 if start == 0 else start + (WINDOW - STRIDE) // 2
                hi = min(start + WINDOW, T)
                out[b, :, lo:hi] = y[:, lo - start : hi - start]
    return out


# -- the service -------------------------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="utf-8") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(children.get(p, []))
    return out


def _rss_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


class Service:
    """``python -m service serve`` on a free loopback port with a temporary data directory."""

    def __init__(self, settings: dict[str, str] | None = None) -> None:
        """``settings``: ``S2H_*`` variables on top of the defaults."""
        import httpx

        self.data_dir = Path(tempfile.mkdtemp(prefix="s2h-bench-"))
        self.port = free_port()
        env = {**os.environ, "S2H_DATA_DIR": str(self.data_dir), "S2H_MODEL": str(MODEL)}
        env.pop("S2H_WORKERS", None)
        env.pop("S2H_API_KEYS", None)
        env.update(settings or {})
        self.log = (self.data_dir / "server.log").open("wb")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service", "serve", "--host", "127.0.0.1", "--port", str(self.port)],
            cwd=ROOT,
            env=env,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        self.client = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=300.0)
        deadline = time.monotonic() + 120
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"the service exited: {(self.data_dir / 'server.log').read_text()[-2000:]}"
                )
            try:
                if self.client.get("/readyz").status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("the service did not become ready within 120 s")
            time.sleep(0.2)

    def rss(self) -> tuple[float, int]:
        """(MiB, number of processes) of the server and all its descendants."""
        pids = _descendants(self.proc.pid)
        return sum(_rss_kb(p) for p in pids) / 1024.0, len(pids)

    def register(self, path: Path) -> tuple[int, str]:
        r = self.client.post(
            "/v1/rigs",
            content=path.read_bytes(),
            headers={
                "Content-Type": "model/gltf-binary",
                "Content-Disposition": f'attachment; filename="{path.name}"',
            },
        )
        if r.status_code not in (200, 201):
            raise RuntimeError(f"registering {path.name}: {r.status_code} {r.text[:500]}")
        return r.status_code, str(r.json()["id"])

    def delete(self, rig_id: str) -> None:
        r = self.client.delete(f"/v1/rigs/{rig_id}")
        if r.status_code not in (200, 204):
            raise RuntimeError(f"deleting {rig_id}: {r.status_code}")

    def retarget(self, body: bytes, accept: str) -> bytes:
        r = self.client.post(
            "/v1/retarget", content=body, headers={"Content-Type": "application/json", "Accept": accept}
        )
        if r.status_code != 200:
            raise RuntimeError(f"retarget: {r.status_code} {r.text[:500]}")
        return r.content

    def close(self) -> None:
        self.client.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        shutil.rmtree(self.data_dir, ignore_errors=True)


# -- timing ------------------------------------------------------------------------------------------------
def median_time(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@dataclass
class Results:
    frames: list[int]
    repeats: int
    machine: str = ""
    machine_end: str = ""
    seconds: dict[str, dict[int, float]] = field(default_factory=dict)
    register: dict[str, float] = field(default_factory=dict)
    memory: dict[str, float] = field(default_factory=dict)
    paired: dict[str, tuple[float, ...]] = field(default_factory=dict)  # row: paired_ratio's figures
    notes: list[str] = field(default_factory=list)

    def put(self, row: str, frames: int, seconds: float) -> None:
        self.seconds.setdefault(row, {})[frames] = seconds
        print(
            f"  {row:<12} T={frames:<5} {seconds * 1e3:9.2f} ms  {frames / seconds:10.0f} frames/s",
            flush=True,
        )


PAIRED_ROUNDS = 60


def paired_ratio(
    request: Callable[[], Any], bare: Callable[[], Any], rounds: int
) -> tuple[float, float, float, float, float]:
    """The request's time over the bare network call's, each round timing one of each back to back (so both
    see the machine as it is at that moment; rows 1 and 4 are minutes apart): the per-round ratios' quartiles,
    then the median request and bare times (s)."""
    request(), bare()
    ratios, requests, bares = [], [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        request()
        t1 = time.perf_counter()
        bare()
        requests.append(t1 - t0)
        bares.append(time.perf_counter() - t1)
        ratios.append(requests[-1] / bares[-1])
    q = statistics.quantiles(ratios, n=4)
    return q[0], q[1], q[2], statistics.median(requests), statistics.median(bares)


def retarget_body(source_id: str, target_id: str, motion: Motion) -> dict[str, Any]:
    """The ``POST /v1/retarget`` body of ``motion`` with the defaults."""
    rotations = {k: v.tolist() for k, v in motion.rotations.items()}
    return {
        "source_rig": source_id,
        "target_rig": target_id,
        "mode": "asrn",
        "motion": {"fps": FPS, "rotations": rotations},
    }


def alt_threads(shipped: int) -> int:
    """The other setting of ``PAIR_THREADS`` the suite measures beside the shipped one (row 3b)."""
    return 2 if shipped < 2 else 1


RAW: dict[str, Any] = {
    "mode": "asrn",
    "anatomical_clamp": False,
    "keep_contacts": False,
    "semantic_refinement": False,
}
"""The network's raw output: every decode-side step (on by default) off."""
FAST: dict[str, Any] = {"mode": "asrn", "semantic_refinement": False}
"""The faster setting: no choice of start and no semantic pass (the clamp and the contact pass on)."""

ROWS = [
    ("ort", "1. bare onnxruntime forward (ceiling)"),
    ("torch-eager", "2. PyTorch eager, per 8-frame window (peer)"),
    ("pipeline", "3. in-process pipeline (asrn), shipped PAIR_THREADS = {shipped}"),
    ("pipeline-alt", "3b. the same with PAIR_THREADS = {alt} (not shipped)"),
    ("pipeline-noscores", "3c. the same (shipped setting) with scores=False"),
    ("pipeline-raw", "3d. the same with every decode-side step off (raw network output)"),
    ("pipeline-fast", "3e. the same with semantic_refinement=False (the faster setting)"),
    ("http-json", "4. HTTP POST /v1/retarget, JSON"),
    ("http-json-raw", "4b. the same with every decode-side step off"),
    ("http-json-fast", "4c. the same with semantic_refinement=false"),
    ("http-glb", "5. HTTP POST /v1/retarget, GLB"),
]


def run(frames: list[int], repeats: int, small_requests: int, http: bool) -> Results:
    res = Results(frames=frames, repeats=repeats, machine=machine_line())
    print(f"machine: {res.machine}", flush=True)
    source_rec = register_rig(SOURCE.read_bytes(), SOURCE.name)
    target_rec = register_rig(TARGET.read_bytes(), TARGET.name)
    source, target = rig_from_record(source_rec), rig_from_record(target_rec)
    model = AsrnModel(MODEL)
    model.warmup()
    import torch

    torch.set_num_threads(1)
    net = torch_net()
    if not net.loaded_from_onnx:
        res.notes.append("PyTorch weights: random (the ONNX initializers did not match by name)")
    res.notes.append(f"PyTorch {torch.__version__}, torch threads: {torch.get_num_threads()}")
    motions = {T: Motion.parse(FPS, generated_motion(source, T)) for T in frames}

    for T in frames:
        motion = motions[T]
        asm_t, static = asm_tensors(source, target, motion)
        if T == frames[0]:
            with torch.no_grad():
                full = net(torch.from_numpy(asm_t), torch.from_numpy(static)).numpy()
            res.notes.append(
                "PyTorch weights loaded from the ONNX file: max |torch − onnxruntime| over a whole "
                f"{T}-frame clip = {float(np.abs(full - model.run(asm_t, static)).max()):.1e}"
            )
        res.put("ort", T, median_time(lambda a=asm_t, s=static: model.run(a, s), repeats))
        res.put("torch-eager", T, median_time(lambda a=asm_t, s=static: torch_windows(net, a, s), repeats))
        res.put(
            "pipeline",
            T,
            median_time(
                lambda m=motion: retarget(source_rec, target_rec, m, mode="asrn", model=model), repeats
            ),
        )
        shipped = pipeline_module.PAIR_THREADS
        pipeline_module.PAIR_THREADS = alt_threads(shipped)
        try:
            res.put(
                "pipeline-alt",
                T,
                median_time(
                    lambda m=motion: retarget(source_rec, target_rec, m, mode="asrn", model=model), repeats
                ),
            )
        finally:
            pipeline_module.PAIR_THREADS = shipped
        res.put(
            "pipeline-noscores",
            T,
            median_time(
                lambda m=motion: retarget(source_rec, target_rec, m, mode="asrn", model=model, scores=False),
                repeats,
            ),
        )
        for key, options in (("pipeline-raw", RAW), ("pipeline-fast", FAST)):
            res.put(
                key,
                T,
                median_time(
                    lambda m=motion, o=options: retarget(source_rec, target_rec, m, model=model, **o), repeats
                ),
            )
    if not http:
        res.machine_end = machine_line()
        return res

    service = Service()
    try:
        res.memory["rss_started_mib"], procs = service.rss()
        res.notes.append(f"service: {procs} processes (server + workers + helpers), default settings")
        _, src_id = service.register(SOURCE)
        _, dst_id = service.register(TARGET)
        for T in frames:
            body = orjson.dumps(retarget_body(src_id, dst_id, motions[T]))
            res.put(
                "http-json", T, median_time(lambda b=body: service.retarget(b, "application/json"), repeats)
            )
            for key, options in (("http-json-raw", RAW), ("http-json-fast", FAST)):
                changed = orjson.dumps({**orjson.loads(body), **options})
                res.put(
                    key, T, median_time(lambda b=changed: service.retarget(b, "application/json"), repeats)
                )
            res.put(
                "http-glb", T, median_time(lambda b=body: service.retarget(b, "model/gltf-binary"), repeats)
            )
        res.memory["rss_after_suite_mib"], _ = service.rss()
        t0 = frames[0]
        asm_t, static = asm_tensors(source, target, motions[t0])
        for key, extra in (("http-json", {}), ("http-json-raw", RAW)):
            body = orjson.dumps({**retarget_body(src_id, dst_id, motions[t0]), **extra})
            res.paired[key] = paired_ratio(
                lambda b=body: service.retarget(b, "application/json"),
                lambda: model.run(asm_t, static),
                PAIRED_ROUNDS,
            )
            low, mid, high, req_s, bare_s = res.paired[key]
            print(
                f"  paired       {key} T={t0} {req_s * 1e3:.2f} ms / bare {bare_s * 1e3:.2f} ms: "
                f"{mid:.2f} (quartiles {low:.2f}–{high:.2f})",
                flush=True,
            )

        largest = max(
            (p for p in FIXTURES.rglob("*") if p.suffix in (".glb", ".gltf")), key=lambda p: p.stat().st_size
        )
        res.notes.append(
            f"registration: {largest.relative_to(FIXTURES)} ({largest.stat().st_size / 1e6:.2f} MB)"
        )
        _, rig_id = service.register(largest)

        def cold() -> None:
            nonlocal rig_id
            service.delete(rig_id)
            st, rig_id = service.register(largest)
            assert st == 201, st

        def cached() -> None:
            st, _ = service.register(largest)
            assert st == 200, st

        res.register["cold_s"] = median_time(cold, repeats, warmup=0)
        res.register["cached_s"] = median_time(cached, repeats)
        print(
            f"  register     cold {res.register['cold_s'] * 1e3:.1f} ms, "
            f"cached {res.register['cached_s'] * 1e3:.1f} ms"
        )

        small = orjson.dumps(retarget_body(src_id, dst_id, motions[frames[0]]))
        for _ in range(20):
            service.retarget(small, "application/json")
        res.memory["rss_before_small_mib"], _ = service.rss()
        t0 = time.perf_counter()
        for _ in range(small_requests):
            service.retarget(small, "application/json")
        res.memory["small_requests"] = small_requests
        res.memory["small_requests_s"] = time.perf_counter() - t0
        res.memory["rss_after_small_mib"], _ = service.rss()
        print(f"  memory       {res.memory}", flush=True)
    finally:
        service.close()
    res.machine_end = machine_line()
    return res


# -- report ------------------------------------------------------------------------------------------------
TARGETS = "targets"


def label(text: str) -> str:
    shipped = pipeline_module.PAIR_THREADS
    return text.format(shipped=shipped, alt=alt_threads(shipped))


def table(res: Results) -> str:
    Ts = res.frames
    head = "| row | " + " | ".join(f"T = {T} frames/s | × row 1" for T in Ts) + " |"
    sep = "|---|" + "---:|---:|" * len(Ts)
    lines = [head, sep]
    ort = res.seconds.get("ort", {})
    for key, text in ROWS:
        if key not in res.seconds:
            continue
        cells = []
        for T in Ts:
            s = res.seconds[key].get(T)
            if s is None:
                cells += ["–", "–"]
                continue
            cells += [f"{T / s:,.0f}", f"{ort[T] / s:.3f}" if T in ort else "–"]
        lines.append(f"| {label(text)} | " + " | ".join(cells) + " |")
    if res.register:
        lines.append("")
        lines.append("| 6. rig registration | seconds (median) | rigs/s |")
        lines.append("|---|---:|---:|")
        for key, name in (
            ("cold_s", "cold (deleted, uploaded again)"),
            ("cached_s", "cached (same bytes → 200)"),
        ):
            lines.append(f"| {name} | {res.register[key]:.3f} | {1.0 / res.register[key]:.1f} |")
    return "\n".join(lines)


def targets(res: Results) -> str:
    s = res.seconds
    T = max(res.frames)
    t0 = min(res.frames)
    out = []

    def check(name: str, value: float | None, goal: str, ok: bool | None) -> None:
        shown = "–" if value is None else f"{value:.3f}"
        verdict = "–" if ok is None else ("met" if ok else "missed")
        out.append(f"| {name} | {shown} | {goal} | {verdict} |")

    out.append("| target | measured | goal | |")
    out.append("|---|---:|---:|---|")
    fps = {k: {t: t / v for t, v in d.items()} for k, d in s.items()}
    pipelines = (
        ("pipeline", "pipeline"),
        ("pipeline-fast", "pipeline, fast"),
        ("pipeline-raw", "pipeline, raw"),
    )
    for key, what in pipelines:
        if key in fps:
            r = fps[key][T] / fps["ort"][T]
            check(f"{what} / bare, T = {T}", r, "≥ 0.8", r >= 0.8)
    for key, what in (
        ("http-json", "HTTP JSON"),
        ("http-json-fast", "HTTP JSON, fast"),
        ("http-json-raw", "HTTP JSON, raw"),
    ):
        if key in fps:
            r = fps[key][T] / fps["ort"][T]
            check(f"{what} / bare, T = {T}", r, "≥ 0.6", r >= 0.6)
            r = fps[key][T] / fps["torch-eager"][T]
            check(f"{what} / PyTorch eager per window, T = {T}", r, "≥ 10", r >= 10)
            r = s[key][t0] / s["ort"][t0]
            check(f"{what} time / bare time, T = {t0} (rows 4 / 1)", r, "≤ 3", r <= 3)
            if key in res.paired:
                low, r, high, req_s, bare_s = res.paired[key]
                check(
                    f"{what} time / bare time, T = {t0}, timed in pairs ({req_s * 1e3:.1f} / "
                    f"{bare_s * 1e3:.1f} ms; quartiles {low:.2f}–{high:.2f})",
                    r,
                    "≤ 3",
                    r <= 3,
                )
    m = res.memory
    if m:
        check(
            "service RSS after the suite (MiB)",
            m["rss_after_suite_mib"],
            "≤ 400",
            m["rss_after_suite_mib"] <= 400,
        )
        growth = m["rss_after_small_mib"] - m["rss_before_small_mib"]
        check(f"RSS growth over {int(m['small_requests'])} requests (MiB)", growth, "≈ 0 (none)", None)
    return "\n".join(out)


def solver_costs(res: Results) -> list[str]:
    """The decode-side steps' cost per frame and hand, from the in-process rows: the choice of start with the
    semantic pass (row 3 − row 3e) and the clamp with the contact pass (row 3e − row 3d)."""
    s = res.seconds
    if not all(k in s for k in ("pipeline", "pipeline-fast", "pipeline-raw")):
        return []
    parts = []
    for T in res.frames:
        semantic = (s["pipeline"][T] - s["pipeline-fast"][T]) / (2 * T) * 1e3
        contacts = (s["pipeline-fast"][T] - s["pipeline-raw"][T]) / (2 * T) * 1e3
        parts.append(f"T = {T}: {semantic:.3f} + {contacts:.3f}")
    return [
        "Decode-side cost per frame and hand, ms (start + semantic pass + clamp and contact pass; "
        "rows 3 − 3e and 3e − 3d): " + "; ".join(parts) + ".",
        "",
    ]


def report(res: Results) -> str:
    m = res.memory
    lines = [
        BEGIN,
        "",
        f"Machine (start): {res.machine}  ",
        f"Machine (end): {res.machine_end}  ",
        f"Median of {res.repeats} runs per cell; two hands; frames/s counts clip frames "
        "(one frame = both hands).",
        "",
        table(res),
        "",
        targets(res),
        "",
        *solver_costs(res),
    ]
    if m:
        lines += [
            f"Service RSS (server + workers): {m['rss_started_mib']:.0f} MiB after start-up, "
            f"{m['rss_after_suite_mib']:.0f} MiB after the suite; "
            f"{m['rss_before_small_mib']:.0f} → {m['rss_after_small_mib']:.0f} MiB over "
            f"{int(m['small_requests'])} {res.frames[0]}-frame JSON requests "
            f"({m['small_requests'] / m['small_requests_s']:.0f} requests/s, sequential).",
            "",
        ]
    lines += [f"* {n}" for n in res.notes]
    lines += ["", "![frames/s vs T](performance.png)", "", END]
    return "\n".join(lines)


def plot(res: Results, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    for key, text in ROWS:
        if key in res.seconds:
            Ts = sorted(res.seconds[key])
            ax.plot(Ts, [T / res.seconds[key][T] for T in Ts], marker="o", label=label(text))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(res.frames, [str(T) for T in res.frames])
    ax.minorticks_off()
    ax.set_xlabel("clip length T (frames, two hands)")
    ax.set_ylabel("frames/s (median)")
    ax.set_title("s2h: throughput vs clip length", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.text(0.01, 0.01, res.machine[:120], fontsize=6, alpha=0.7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path)
    plt.close(fig)


def write_doc(res: Results) -> None:
    block = report(res)
    text = DOC.read_text(encoding="utf-8") if DOC.exists() else f"# Performance\n\n{BEGIN}\n{END}\n"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        text = head + block + tail
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    DOC.write_text(text, encoding="utf-8")
    plot(res, PLOT)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, nargs="+", default=[30, 300, 3000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--small-requests", type=int, default=1000)
    ap.add_argument("--no-http", action="store_true", help="rows 1–3 only")
    ap.add_argument(
        "--write", action="store_true", help="update docs/performance.md and docs/performance.png"
    )
    args = ap.parse_args()
    res = run(sorted(args.frames), args.repeats, args.small_requests, http=not args.no_http)
    print()
    print(report(res))
    if args.write:
        write_doc(res)
        print(f"\nwrote {DOC.relative_to(ROOT)} and {PLOT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
