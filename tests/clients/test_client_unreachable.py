"""A service that does not answer is an ``S2HError`` (``Unreachable``), not a bare ``httpx`` error."""

from __future__ import annotations

import httpx
import pytest
from s2h_client import AsyncS2HClient, S2HClient, S2HError, Unreachable


def _refuse(request: httpx.Request) -> httpx.Response:
    raise httpx.ConnectError("connection refused", request=request)


def test_a_refused_connection_is_unreachable_after_the_retries() -> None:
    calls = 0

    def handler(request: httpx.Request) -> httpx.Response:
        nonlocal calls
        calls += 1
        return _refuse(request)

    with S2HClient("http://s2h.test", transport=httpx.MockTransport(handler)) as client:
        with pytest.raises(Unreachable) as caught:
            client.list_rigs()  # a GET: retried, then wrapped
    err = caught.value
    assert isinstance(err, S2HError) and err.status == 0 and calls > 1
    assert isinstance(err.__cause__, httpx.ConnectError)
    assert "http://s2h.test/v1/rigs" in str(err) and "make serve" in err.detail


def test_a_real_closed_port_is_unreachable() -> None:
    with S2HClient("http://127.0.0.1:9", retry=0, timeout=2.0) as client:  # discard port: nothing listens
        with pytest.raises(Unreachable):
            client.list_rigs()


@pytest.mark.anyio
async def test_the_async_client_wraps_it_too() -> None:
    async with AsyncS2HClient("http://s2h.test", transport=httpx.MockTransport(_refuse), retry=0) as client:
        with pytest.raises(Unreachable):
            await client.list_rigs()
