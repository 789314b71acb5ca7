"""Probes and metrics on the real app."""

from __future__ import annotations

import httpx
import pytest

pytestmark = pytest.mark.anyio


async def test_healthz_and_readyz(anonymous: httpx.AsyncClient) -> None:
    assert (await anonymous.get("/healthz")).json() == {"status": "ok"}
    ready = await anonymous.get("/readyz")
    assert ready.status_code == 200, ready.text
    body = ready.json()
    assert body["checks"] == {"store": True, "pool": True, "model": True}
    assert len(body["model"]["sha256"]) == 64


async def test_metrics_exposition(anonymous: httpx.AsyncClient, alice: httpx.AsyncClient) -> None:
    await anonymous.get("/healthz")
    assert (await anonymous.get("/metrics")).status_code == 401  # API keys are on: a key is needed
    response = await alice.get("/metrics")
    assert response.status_code == 200
    text = response.text
    for name in (
        "s2h_http_requests_total",
        "s2h_http_request_duration_seconds_bucket",
        "s2h_frames_retargeted",
        "s2h_pool_queue_depth",
        "s2h_pool_workers 1.0",
    ):
        assert name in text, name
    assert 'route="/healthz"' in text
