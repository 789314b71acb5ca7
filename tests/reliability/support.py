"""Shared helpers of the reliability suite: leak-checked clients, a real server process, store integrity."""

from __future__ import annotations

import hashlib
import os
import re
import resource
import signal
import sqlite3
import subprocess
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import orjson
from fastapi import FastAPI

from tests.servers import free_port, service_env, spawn_service, wait_ready

REPO = Path(__file__).resolve().parents[2]
RIGS = REPO / "fixtures" / "rigs"
CORPUS_DIR = Path(__file__).resolve().parent / "corpus"

KEYS = {"alice": "alice-rel-key-0123456789abcdef", "bob": "bob-rel-key-fedcba9876543210"}
API_KEYS = ",".join(f"{t}:{k}" for t, k in KEYS.items())

#: What an error body must never contain: tracebacks, source files, absolute paths, exception reprs.
_LEAKS = re.compile(
    r"Traceback|File \"|\.py\b|/work/|/tmp/|/root/|/home/|/usr/|site-packages|sqlite3|line \d+, in"
)
#: Python exception type names: implementation details that error details must not show either.
_EXCEPTION_NAMES = re.compile(
    r"\b(?:KeyError|TypeError|ValueError|AttributeError|IndexError|RuntimeError|AssertionError|"
    r"RecursionError|MemoryError|ZeroDivisionError|OverflowError)\b"
)


def fixture_files() -> list[Path]:
    """Every public fixture rig file (GLB, glTF, FBX), sorted."""
    return sorted(p for p in RIGS.glob("*/*") if p.suffix.lower() in (".glb", ".gltf", ".vrm", ".fbx"))


@dataclass
class Audit:
    """Counts every response the suite's clients received and every error body that was checked."""

    responses: int = 0
    errors: int = 0
    by_status: dict[int, int] = field(default_factory=dict)

    def record(self, status: int) -> None:
        self.responses += 1
        self.by_status[status] = self.by_status.get(status, 0) + 1
        if status >= 400:
            self.errors += 1


AUDIT = Audit()


def check_error_body(status: int, headers: httpx.Headers, body: bytes, *, context: str = "") -> None:
    """Every error is problem+json and names no file, line, path or exception."""
    AUDIT.record(status)
    if status < 400:
        return
    media = headers.get("content-type", "")
    assert media.startswith("application/problem+json"), f"{context}: {status} {media} {body[:200]!r}"
    text = body.decode("utf-8", "replace")
    leak = _LEAKS.search(text)
    assert leak is None, f"{context}: error body leaks {leak.group(0)!r}: {text[:400]}"
    named = _EXCEPTION_NAMES.search(text)
    assert named is None, f"{context}: error body names the exception {named.group(0)!r}: {text[:400]}"
    problem = orjson.loads(body)
    assert problem["status"] == status and str(problem["type"]).startswith("urn:s2h:problem:"), problem
    assert isinstance(problem["title"], str) and isinstance(problem["detail"], str)
    if status == 503:
        assert int(headers.get("retry-after", "0")) >= 1 or problem["type"].endswith("model-unavailable")


async def _async_hook(response: httpx.Response) -> None:
    await response.aread()
    check_error_body(response.status_code, response.headers, response.content, context=str(response.url))


def _sync_hook(response: httpx.Response) -> None:
    response.read()
    check_error_body(response.status_code, response.headers, response.content, context=str(response.url))


def asgi_client(app: FastAPI, tenant: str | None = "alice", **kwargs: Any) -> httpx.AsyncClient:
    """An httpx client over ASGI whose every response passes :func:`check_error_body`."""
    headers = {"Authorization": f"Bearer {KEYS[tenant]}"} if tenant else {}
    headers.update(kwargs.pop("headers", {}))
    transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
    return httpx.AsyncClient(
        transport=transport,
        base_url="http://test",
        headers=headers,
        timeout=120,
        event_hooks={"response": [_async_hook]},
        **kwargs,
    )


def http_client(base: str, tenant: str | None = "alice", **kwargs: Any) -> httpx.Client:
    headers = {"Authorization": f"Bearer {KEYS[tenant]}"} if tenant else {}
    return httpx.Client(
        base_url=base, headers=headers, timeout=60, event_hooks={"response": [_sync_hook]}, **kwargs
    )


def async_http_client(base: str, tenant: str | None = "alice", **kwargs: Any) -> httpx.AsyncClient:
    headers = {"Authorization": f"Bearer {KEYS[tenant]}"} if tenant else {}
    return httpx.AsyncClient(
        base_url=base, headers=headers, timeout=60, event_hooks={"response": [_async_hook]}, **kwargs
    )


class Server:
    """``python -m service serve`` on loopback (one uvicorn process + its worker pool)."""

    def __init__(
        self,
        data_dir: Path,
        model: Path,
        log_path: Path,
        *,
        env: dict[str, str] | None = None,
        fsize_limit: int | None = None,
    ) -> None:
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.log_path = log_path
        environ = service_env(
            **{
                "S2H_DATA_DIR": str(data_dir),
                "S2H_MODEL": str(model),
                "S2H_WORKERS": "1",
                "S2H_API_KEYS": API_KEYS,
                **(env or {}),  # may override any of the above
            }
        )
        preexec: Callable[[], None] | None = None
        if fsize_limit is not None:

            def preexec() -> None:  # the server (and its workers) cannot grow any file past the limit
                resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_limit, fsize_limit))

        self._log = log_path.open("ab")
        out = self._log if fsize_limit is None else subprocess.DEVNULL
        self.proc = spawn_service(self.port, environ, out, preexec_fn=preexec)

    def wait_ready(self, timeout_s: float = 120) -> None:
        wait_ready(self.base, self.proc, self.log_text, timeout_s=timeout_s)

    def kill(self) -> None:
        """SIGKILL the server process and whatever workers it had (no clean shutdown anywhere)."""
        children = _children(self.proc.pid)
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(30)
        for pid in children:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self._log.close()

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:  # pragma: no cover
                self.kill()
                return
        self._log.close()

    def log_text(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


@contextmanager
def ready_server(folder: Path, model: Path, env: dict[str, str] | None = None) -> Iterator[Server]:
    """A :class:`Server` with its data and log in ``folder``, ready; stopped when the block ends."""
    server = Server(folder / "data", model, folder / "server.log", env=env)
    try:
        server.wait_ready()
        yield server
    finally:
        server.stop()


def _children(pid: int) -> list[int]:
    out: list[int] = []
    try:
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
                except (OSError, ValueError, IndexError):
                    continue
                if ppid == pid:
                    out.append(int(entry.name))
                    out.extend(_children(int(entry.name)))
    except OSError:  # pragma: no cover
        pass
    return out


def rss_mb(pid: int) -> float:
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def store_integrity(data_dir: Path) -> dict[str, int]:
    """Open the registry read-only and check it: PRAGMA integrity_check, every rig record parses and every
    stored upload matches its size and sha256, every job row parses. Returns counts; asserts on failure."""
    path = data_dir / "s2h.sqlite3"
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        assert db.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        rigs = 0
        for tenant, rig_id, digest, size, record, original, etag in db.execute(
            "SELECT tenant, id, content_sha256, size, record, original, etag FROM rigs"
        ):
            assert isinstance(tenant, str) and re.fullmatch(r"[0-9a-f]{64}", rig_id)
            blob = bytes(original)
            assert len(blob) == size and hashlib.sha256(blob).hexdigest() == digest, rig_id
            parsed = orjson.loads(record)
            assert isinstance(parsed, dict) and "hands" in parsed, rig_id
            assert etag.startswith('"')
            rigs += 1
        jobs = 0
        for request, error in db.execute("SELECT request, error FROM jobs"):
            orjson.loads(request)
            if error is not None:
                orjson.loads(error)
            jobs += 1
        return {"rigs": rigs, "jobs": jobs}
    finally:
        db.close()


class SyncApp:
    """The real app driven synchronously (for hypothesis tests): lifespan and an ASGI client live on an
    event loop in a portal thread; :meth:`request` blocks until the response is there."""

    def __init__(self, app: FastAPI, tenant: str | None = "alice") -> None:
        import anyio.from_thread

        self.app = app
        self._portal_cm = anyio.from_thread.start_blocking_portal("asyncio")
        self.portal = self._portal_cm.__enter__()
        self._lifespan = self.portal.wrap_async_context_manager(app.router.lifespan_context(app))
        self._lifespan.__enter__()
        self.client = asgi_client(app, tenant)

    def request(self, method: str, url: str, **kwargs: Any) -> httpx.Response:
        async def go() -> httpx.Response:
            return await self.client.request(method, url, **kwargs)

        return self.portal.call(go)

    def post(self, url: str, **kwargs: Any) -> httpx.Response:
        return self.request("POST", url, **kwargs)

    def get(self, url: str, **kwargs: Any) -> httpx.Response:
        return self.request("GET", url, **kwargs)

    def close(self) -> None:
        self.portal.call(self.client.aclose)
        self._lifespan.__exit__(None, None, None)
        self._portal_cm.__exit__(None, None, None)
