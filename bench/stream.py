"""Benchmark: live streams on ``/v1/stream`` (issue 21, "Speed": one stream at 60 fps, p50 ≤ 3 ms and p99 ≤
10 ms from send to answer with no drops; eight streams at 60 fps with no drops).

``.venv/bin/python bench/stream.py [--seconds 10] [--fps 60] [--streams 1 8] [--workers N]``

Starts ``python -m service serve`` with its defaults (``suite.Service``: the shipped model, one worker per two
cores unless ``--workers``), registers the godot-xr left hand (source) and the Quaternius superhero
(target), then for each stream count and each decode (the default, and ``"semantic_refinement": false``)
opens that many streams at once, each sending the godot left poses (each held 6 frames, so the decode sees
both held poses and jumps) paced at ``--fps`` for ``--seconds``. Prints one row per run: frames sent and
answered, dropped, answers out of order, and the latency from each frame's send to its answer (p50, p95,
p99, max, ms, over every stream's frames), and the machine it ran on.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import time
from pathlib import Path
from typing import Any

import httpx
import suite
from websockets.asyncio.client import connect

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
SOURCE = FIXTURES / "rigs/godot-xr-hand/hand_l.gltf"
TARGET = FIXTURES / "rigs/quaternius-superhero-male/Superhero_Male_FullBody.glb"
POSES = FIXTURES / "motions/godot-xr-hand-poses/poses.json"
HOLD = 6  # frames each pose is held
HEADER = (
    *("streams", "decode", "frames sent", "answered", "dropped", "errors", "out of order"),
    *("p50 ms", "p95 ms", "p99 ms", "max ms"),
)


def register(base: str, path: Path) -> str:
    r = httpx.post(f"{base}/v1/rigs", files={"file": (path.name, path.read_bytes())}, timeout=300)
    r.raise_for_status()
    return str(r.json()["id"])


def percentile(values: list[float], p: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(p / 100 * (len(ordered) - 1)))]


async def one_stream(
    url: str, start: dict[str, Any], frames: list[dict[str, Any]], fps: float, at: float
) -> dict[str, Any]:
    """One stream: ``frames`` sent from ``at`` (a ``time.perf_counter`` instant) at ``fps``; the latencies (s)
    of the answered frames, the drops, the answers out of order."""
    async with connect(url, open_timeout=60, max_size=2**22) as ws:
        await ws.send(json.dumps(start))
        ready = json.loads(await ws.recv())
        assert ready.get("type") == "ready", ready
        sent: dict[int, float] = {}
        latencies: list[float] = []
        dropped = errors = out_of_order = 0

        async def receive() -> None:
            nonlocal dropped, errors, out_of_order
            last = -1
            for _ in frames:
                answer = json.loads(await ws.recv())
                now = time.perf_counter()
                seq = answer["seq"]
                out_of_order += seq != last + 1
                last = seq
                if answer.get("dropped"):
                    dropped += 1
                elif "error" in answer:
                    errors += 1
                else:
                    latencies.append(now - sent[seq])

        receiver = asyncio.create_task(receive())
        await asyncio.sleep(max(0.0, at - time.perf_counter()))
        for seq, frame in enumerate(frames):
            wait = at + seq / fps - time.perf_counter()
            if wait > 0:
                await asyncio.sleep(wait)
            sent[seq] = time.perf_counter()
            await ws.send(json.dumps({"seq": seq, **frame}))
        await receiver
    return {"latencies": latencies, "dropped": dropped, "errors": errors, "out_of_order": out_of_order}


async def run(url: str, start: dict[str, Any], frames: list[dict[str, Any]], fps: float, n: int) -> str:
    at = time.perf_counter() + 1.0  # every stream open before the first frame
    runs = await asyncio.gather(*(one_stream(url, start, frames, fps, at + k / (fps * n)) for k in range(n)))
    lat = [s * 1000 for r in runs for s in r["latencies"]]
    sent = n * len(frames)
    cells = [
        str(n),
        "default" if start.get("semantic_refinement", True) else "semantic_refinement false",
        str(sent),
        str(len(lat)),
        str(sum(r["dropped"] for r in runs)),
        str(sum(r["errors"] for r in runs)),
        str(sum(r["out_of_order"] for r in runs)),
    ]
    if lat:
        cells += [
            f"{statistics.median(lat):.1f}",
            *(f"{percentile(lat, p):.1f}" for p in (95, 99)),
            f"{max(lat):.1f}",
        ]
    else:
        cells += ["-"] * 4
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--fps", type=float, default=60.0)
    ap.add_argument("--streams", type=int, nargs="+", default=[1, 8])
    ap.add_argument("--workers", type=int, default=None, help="S2H_WORKERS (default: the service's)")
    args = ap.parse_args()
    print(f"machine: {suite.machine_line()}")
    poses = list(json.loads(POSES.read_text())["poses"]["left"].values())
    count = round(args.seconds * args.fps)
    frames = [{"rotations": poses[(k // HOLD) % len(poses)]} for k in range(count)]
    service = suite.Service({} if args.workers is None else {"S2H_WORKERS": str(args.workers)})
    try:
        base = f"http://127.0.0.1:{service.port}"
        metrics = service.client.get("/metrics").text
        workers = next(
            line.split()[-1] for line in metrics.splitlines() if line.startswith("s2h_pool_workers")
        )
        source, target = register(base, SOURCE), register(base, TARGET)
        url = base.replace("http://", "ws://") + "/v1/stream"
        print(f"{args.fps:g} fps, {args.seconds:g} s per stream, godot-xr left -> superhero")
        print(f"worker processes: {float(workers):g}")
        print("| " + " | ".join(HEADER) + " |")
        print("|" + "---|" * len(HEADER))
        for n in args.streams:
            for options in ({}, {"semantic_refinement": False}):
                start = {"target_rig": target, "source": {"rig": source}, "fps": args.fps, **options}
                print(asyncio.run(run(url, start, frames, args.fps, n)), flush=True)
    finally:
        service.close()


if __name__ == "__main__":
    main()
