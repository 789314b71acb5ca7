"""The real service (``python -m service serve``) as tests start it: one way to pick a loopback port, build
the server's environment, spawn it and wait until it answers; :func:`serving` for the callers that only need
it running. Other lifecycles (kill, restart) stay with the callers, which differ in what they test."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import httpx
import pytest

from tests.conftest import REPO


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (the OS's choice; free when asked)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def service_env(**settings: str) -> dict[str, str]:
    """This process's environment without any ``S2H_*`` variable, plus ``settings`` (full names)."""
    return {**{k: v for k, v in os.environ.items() if not k.startswith("S2H_")}, **settings}


def spawn_service(
    port: int, env: dict[str, str], out: IO[Any] | int, *extra: str, **popen: Any
) -> subprocess.Popen[bytes]:
    """``python -m service serve --port PORT [extra...]`` from the repository root, stdout and stderr to
    ``out``."""
    return subprocess.Popen(
        [sys.executable, "-m", "service", "serve", "--port", str(port), *extra],
        cwd=REPO,
        env=env,
        stdout=out,
        stderr=subprocess.STDOUT if out is not subprocess.DEVNULL else subprocess.DEVNULL,
        **popen,
    )


def _answers_200(r: httpx.Response) -> bool:
    return r.status_code == 200


def pool_ready(r: httpx.Response) -> bool:
    """A ``/readyz`` answer whose worker pool is up (the store may still report otherwise)."""
    return bool(r.json()["checks"]["pool"])


def wait_ready(
    base: str,
    proc: subprocess.Popen[bytes],
    log: Callable[[], str],
    *,
    path: str = "/readyz",
    ready: Callable[[httpx.Response], bool] = _answers_200,
    timeout_s: float = 120,
    poll_s: float = 0.2,
) -> None:
    """Poll ``base + path`` until ``ready(response)``; fail with the server's log if it exits or the time runs
    out."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if ready(httpx.get(f"{base}{path}", timeout=2)):
                return
        except (httpx.HTTPError, ValueError, KeyError):  # not up yet, or a body that is not the answer yet
            pass
        assert proc.poll() is None, f"the server exited early:\n{log()[-3000:]}"
        assert time.monotonic() < deadline, f"the server was not ready in {timeout_s:.0f} s:\n{log()[-3000:]}"
        time.sleep(poll_s)


@contextmanager
def serving(env: dict[str, str], log: Path, **wait: Any) -> Iterator[str]:
    """The service on a free loopback port with ``env``, its output in ``log``, ready as
    ``wait_ready(**wait)`` says: yields its base URL, then stops it (terminate, kill after 20 s)."""
    port = free_port()
    with log.open("wb") as sink:
        proc = spawn_service(port, env, sink)
        url = f"http://127.0.0.1:{port}"
        try:
            wait_ready(url, proc, log.read_text, **wait)
            yield url
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


@contextmanager
def keyed_server(
    tmp_path_factory: pytest.TempPathFactory, model: Path, api_keys: str, **settings: str
) -> Iterator[str]:
    """A real ``python -m service serve`` with a data directory of its own, one worker, ``model``,
    ``api_keys`` (``tenant:key,…``) and ``settings`` (``S2H_*``), ready once its pool is: yields its URL."""
    env = service_env(
        S2H_DATA_DIR=str(tmp_path_factory.mktemp("data")),
        S2H_MODEL=str(model),
        S2H_WORKERS="1",
        S2H_API_KEYS=api_keys,
        **settings,
    )
    with serving(env, tmp_path_factory.mktemp("log") / "serve.log", ready=pool_ready, poll_s=0.3) as url:
        yield url
