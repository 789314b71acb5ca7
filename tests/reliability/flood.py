"""A flooding tenant, in its own process (so that its client work does not slow the measured one's):
``python -m tests.reliability.flood BASE KEY BODY_FILE CLIENTS SECONDS STOP_FILE`` posts the JSON body of
``BODY_FILE`` to ``/v1/retarget`` from ``CLIENTS`` concurrent clients in a loop for ``SECONDS`` or until
``STOP_FILE`` exists, and prints one JSON line: the count of each status (and of transport errors), and the
latencies of the 200s."""

from __future__ import annotations

import asyncio
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

import httpx

#: pause after a refusal (not the full Retry-After: a flooder keeps pushing)
BACKOFF_S = 0.05


async def flood(
    base: str, key: str, body: bytes, clients: int, seconds: float, stop: Path
) -> dict[str, object]:
    statuses: Counter[str] = Counter()
    latencies: list[float] = []
    deadline = time.monotonic() + seconds
    headers = {"Authorization": f"Bearer {key}", "Content-Type": "application/json"}
    limits = httpx.Limits(max_connections=clients, keepalive_expiry=2.0)
    async with httpx.AsyncClient(base_url=base, headers=headers, timeout=60, limits=limits) as client:

        async def one() -> None:
            while time.monotonic() < deadline and not os.path.exists(stop):  # noqa: ASYNC240 (a stat)
                t0 = time.monotonic()
                try:
                    r = await client.post("/v1/retarget", content=body)
                except httpx.HTTPError as exc:
                    statuses[type(exc).__name__] += 1
                    await asyncio.sleep(BACKOFF_S)
                    continue
                statuses[str(r.status_code)] += 1
                if r.status_code == 200:
                    latencies.append(time.monotonic() - t0)
                else:
                    await asyncio.sleep(BACKOFF_S)

        await asyncio.gather(*(one() for _ in range(clients)))
    return {"statuses": dict(statuses), "latencies": latencies}


def main(argv: list[str]) -> None:
    base, key, body_file, clients, seconds, stop = argv
    body = Path(body_file).read_bytes()
    report = asyncio.run(flood(base, key, body, int(clients), float(seconds), Path(stop)))
    print(json.dumps(report))


if __name__ == "__main__":
    main(sys.argv[1:])
