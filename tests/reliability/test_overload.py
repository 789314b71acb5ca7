"""Overload on loopback (short version of ``make load``): 50 concurrent clients for 5 s against one real
server with one worker and a queue of 2 — 503 + Retry-After beyond capacity, bounded latency, every result
equal to its reference, nothing dropped, normal service right after.

The queue is 2, not larger: the clients share the 2 cores with the server, and once a 24-frame request took
≈ 28 ms in the server a queue of 4 was sometimes never filled (0 of 387 answers were 503 in one CI run)."""

from __future__ import annotations

import asyncio
import importlib.util
import json
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

from tests.reliability.support import KEYS, REPO, Server

CLIENTS, DURATION_S, TIMEOUT_S = 50, 5.0, 30.0


def _load_module() -> Any:
    spec = importlib.util.spec_from_file_location("s2h_bench_load", REPO / "bench" / "load.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_overload_short(tmp_path: Path, tiny_model: Path) -> None:
    load = _load_module()
    server = Server(
        tmp_path / "data",
        tiny_model,
        tmp_path / "server.log",
        env={"S2H_QUEUE_SIZE": "2", "S2H_REQUEST_TIMEOUT_S": str(TIMEOUT_S)},
    )
    try:
        server.wait_ready()
        report = asyncio.run(load.run(server.base, CLIENTS, DURATION_S))
    finally:
        server.stop()
    print("\n" + json.dumps(asdict(report)))
    assert report.check(TIMEOUT_S) == []
    assert report.overloaded > 0, "the load never went beyond capacity"
    assert report.ok > 0 and report.dropped == 0 and report.corrupted == 0
    log = server.log_text()
    assert "Traceback" not in log
    assert not any(key in log for key in KEYS.values())  # the access log never shows a key
