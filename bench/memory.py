"""Benchmark: the default service's resident memory with many large rigs (issue 7: ≤ 400 MB with the default
worker count).

``.venv/bin/python bench/memory.py [--rigs 12] [--mib 20] [--rounds 2]``

Starts ``python -m service serve`` with its defaults (``suite.Service``), registers ``--rigs`` distinct rigs
of about ``--mib`` MiB each (the suite's source GLB with a different ``--mib`` MiB image embedded in each: a
VRM-sized avatar whose GLB output keeps its textures), then retargets a 30-frame clip onto every one of them,
``--rounds`` times over, alternating GLB and JSON output. Prints the RSS of every process (server, workers,
helpers) after start-up, after the registrations and after each round, and the machine it ran on. What the
worker keeps is bounded by bytes (``tasks.state.CACHE_BYTES`` of parsed rigs, ``runtime.shared.SHARED_BYTES``
of records and files), so the figures should level off after the first round whatever ``--rigs`` is.
"""

from __future__ import annotations

import argparse
import json
import struct
import tempfile
from pathlib import Path

import numpy as np
import orjson
import suite

from service.retarget import Motion, rig_from_record
from service.rigs.register import register_rig
from service.runtime import shared as shared_args
from service.tasks import state as worker_state

_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942


def large_glb(base: bytes, image_bytes: int, seed: int) -> bytes:
    """``base`` (a GLB with one BIN chunk) with an image of ``image_bytes`` random bytes (after a PNG
    signature) appended to its buffer: a different file for every ``seed``."""
    json_len = struct.unpack_from("<I", base, 12)[0]
    doc = json.loads(base[20 : 20 + json_len])
    bin_at = 20 + json_len
    binary = bytearray(base[bin_at + 8 : bin_at + 8 + struct.unpack_from("<I", base, bin_at)[0]])
    image = b"\x89PNG\r\n\x1a\n" + np.random.default_rng(seed).bytes(image_bytes)
    doc["bufferViews"].append({"buffer": 0, "byteOffset": len(binary), "byteLength": len(image)})
    doc.setdefault("images", []).append({"bufferView": len(doc["bufferViews"]) - 1, "mimeType": "image/png"})
    binary += image + b"\x00" * (-len(image) % 4)
    doc["buffers"][0]["byteLength"] = len(binary)
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return (
        struct.pack("<III", _GLB_MAGIC, 2, total)
        + struct.pack("<II", len(text), _JSON_CHUNK)
        + text
        + struct.pack("<II", len(binary), _BIN_CHUNK)
        + bytes(binary)
    )


def processes(service: suite.Service) -> str:
    """``pid: MiB`` of the server and each of its descendants."""
    pids = suite._descendants(service.proc.pid)
    return ", ".join(f"{pid}: {suite._rss_kb(pid) / 1024:.0f}" for pid in pids)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rigs", type=int, default=12)
    ap.add_argument("--mib", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    print(f"machine: {suite.machine_line()}")
    print(
        f"worker bounds: CACHE_BYTES {worker_state.CACHE_BYTES / 2**20:.0f} MiB of parsed rigs, "
        f"SHARED_BYTES {shared_args.SHARED_BYTES / 2**20:.0f} MiB of records and files"
    )
    base = suite.SOURCE.read_bytes()
    source = rig_from_record(register_rig(base, suite.SOURCE.name))
    motion = Motion.parse(suite.FPS, suite.generated_motion(source, 30))
    service = suite.Service()
    peak = 0.0
    try:

        def report(what: str) -> None:
            nonlocal peak
            total, _ = service.rss()
            peak = max(peak, total)
            print(f"{what}: {total:.0f} MiB in all ({processes(service)})")

        report("started")
        _, source_id = service.register(suite.SOURCE)
        targets = []
        with tempfile.TemporaryDirectory(prefix="s2h-memory-") as tmp:
            for k in range(args.rigs):
                path = Path(tmp) / f"large-{k}.glb"
                path.write_bytes(large_glb(base, int(args.mib * 2**20), seed=k))
                targets.append(service.register(path)[1])
                size = path.stat().st_size
        report(f"{args.rigs} rigs of {size / 2**20:.1f} MiB registered")
        for r in range(args.rounds):
            for k, target_id in enumerate(targets):
                body = orjson.dumps(suite.retarget_body(source_id, target_id, motion))
                service.retarget(body, "model/gltf-binary" if k % 2 == 0 else "application/json")
                peak = max(peak, service.rss()[0])
            report(f"round {r + 1} (a retarget onto each rig, GLB and JSON in turn)")
        print(f"peak {peak:.0f} MiB (sampled after each request); target ≤ 400 MB")
    finally:
        service.close()


if __name__ == "__main__":
    main()
