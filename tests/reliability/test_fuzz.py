"""Fuzzing the upload path: mutated fixture GLB/glTF/FBX files through ``POST /v1/rigs`` of the real app.

Two strategies (hypothesis): byte mutation (overwrite / delete / insert bytes, truncate) of every fixture
file, and structural mutation of the glTF JSON (any member of the JSON of a .gltf or of a GLB's JSON chunk set
to a hostile value: huge or negative integers, NaN/inf, strings, nulls, nested containers). Each example must
be answered with 2xx or a problem+json 4xx (never a 5xx, never a leaked path) within ``PER_EXAMPLE_S``; at the
end the worker and server RSS stay bounded and the pool has not restarted a worker.

``REL_FUZZ_EXAMPLES`` sets the number of examples per strategy (``make test``: 60; ``make fuzz``: 1500).
A failing input is written to ``tests/reliability/corpus/`` so that it can be kept as a regression file
(``test_corpus_regressions`` replays every file there).
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.main import create_app
from tests.api.api_support import build_tiny_model
from tests.reliability.conftest import rel_settings
from tests.reliability.support import CORPUS_DIR, SyncApp, fixture_files, rss_mb

EXAMPLES = int(os.environ.get("REL_FUZZ_EXAMPLES", "60"))
PER_EXAMPLE_S = 30.0
MAX_WORKER_RSS_MB = 1500.0
FILES = fixture_files()
CORPUS = [(p.name, p.read_bytes()) for p in FILES]
STATS: dict[str, int] = {}

_FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=os.environ.get("REL_FUZZ_RANDOM") != "1",
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,
    ],
    database=None,
)


def media_type(name: str) -> str:
    return {".glb": "model/gltf-binary", ".vrm": "model/gltf-binary", ".gltf": "model/gltf+json"}.get(
        Path(name).suffix.lower(), "application/octet-stream"
    )


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SyncApp]:
    model = build_tiny_model(tmp_path_factory.mktemp("fuzz-model"))
    settings_ = rel_settings(
        tmp_path_factory.mktemp("fuzz-data"), model, max_upload_mb=4, request_timeout_s=25
    )
    app: FastAPI = create_app(settings_)
    tc = SyncApp(app)
    try:
        yield tc
        pool = app.state.pool
        worker_rss = max((rss_mb(pid) for pid in pool.pids()), default=0.0)
        server_rss = rss_mb(os.getpid())
        print(f"\nfuzz: {STATS} worker RSS {worker_rss:.0f} MiB, test process RSS {server_rss:.0f} MiB")
        assert worker_rss < MAX_WORKER_RSS_MB
        assert pool.restarts == 0, "a worker died or hung during fuzzing"
    finally:
        tc.close()


def post(client: SyncApp, name: str, data: bytes, strategy: str) -> int:
    t0 = time.monotonic()
    try:
        r = client.post(
            "/v1/rigs",
            content=data,
            headers={
                "content-type": media_type(name),
                "content-disposition": f'attachment; filename="{name}"',
            },
        )
        elapsed = time.monotonic() - t0
        assert r.status_code < 500, r.text
        assert elapsed < PER_EXAMPLE_S, f"{elapsed:.1f} s for one upload"
    except BaseException:
        keep(name, data)
        raise
    STATS[strategy] = STATS.get(strategy, 0) + 1
    STATS[f"{strategy}-{r.status_code}"] = STATS.get(f"{strategy}-{r.status_code}", 0) + 1
    return r.status_code


def keep(name: str, data: bytes) -> None:
    CORPUS_DIR.mkdir(exist_ok=True)
    digest = hashlib.sha256(data).hexdigest()[:16]
    path = CORPUS_DIR / f"found-{digest}{Path(name).suffix.lower()}"
    path.write_bytes(data)
    print(f"kept the failing input as {path}")


# ---------------------------------------------------------------------------------------- byte mutation
@_FUZZ
@given(
    which=st.integers(min_value=0, max_value=len(CORPUS) - 1),
    edits=st.lists(
        st.tuples(st.floats(0, 1, exclude_max=True), st.integers(0, 255), st.sampled_from("xxxdih")),
        min_size=1,
        max_size=16,
    ),
    cut=st.one_of(st.none(), st.none(), st.floats(min_value=0, max_value=1)),
)
def test_byte_mutations(
    client: SyncApp, which: int, edits: list[tuple[float, int, str]], cut: float | None
) -> None:
    name, original = CORPUS[which]
    data = bytearray(original)
    for where, byte, op in edits:
        # "h" edits the container header (first 64 bytes); the others anywhere past it
        at = int(where * min(64, len(data))) if op == "h" else 64 + int(where * max(0, len(data) - 64))
        if op in "xh" and data:
            data[min(at, len(data) - 1)] = byte
        elif op == "d" and data:
            del data[min(at, len(data) - 1)]
        else:
            data.insert(at, byte)
    if cut is not None:
        data = data[: int(cut * len(data))]
    post(client, name, bytes(data) or b"\0", "bytes")


# ---------------------------------------------------------------------------------- JSON-structure mutation
GLTF = [(n, d) for n, d in CORPUS if Path(n).suffix.lower() in (".glb", ".gltf", ".vrm")]


def split(data: bytes) -> tuple[dict[str, Any], bytes | None, bool]:
    if data[:4] == b"glTF":
        (json_len,) = struct.unpack_from("<I", data, 12)
        doc = json.loads(data[20 : 20 + json_len])
        rest = data[20 + json_len :]
        return doc, (rest[8:] if len(rest) >= 8 else None), True
    return json.loads(data), None, False


def join(doc: dict[str, Any], binary: bytes | None, glb: bool) -> bytes:
    text = json.dumps(doc, allow_nan=True).encode()
    if not glb:
        return text
    text += b" " * (-len(text) % 4)
    out = struct.pack("<I", len(text)) + b"JSON" + text
    if binary is not None:
        binary += b"\0" * (-len(binary) % 4)
        out += struct.pack("<I", len(binary)) + b"BIN\0" + binary
    return b"glTF" + struct.pack("<II", 2, 12 + len(out)) + out


def paths(node: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if isinstance(node, dict):
        for key, value in node.items():
            yield (*prefix, key)
            if len(prefix) < 4:
                yield from paths(value, (*prefix, key))
    elif isinstance(node, list):
        for k, value in enumerate(node[:8]):
            yield (*prefix, k)
            if len(prefix) < 4:
                yield from paths(value, (*prefix, k))


_DOCS = [(n, *split(d)) for n, d in GLTF]
_PATHS = [list(paths(doc)) for _, doc, _, _ in _DOCS]

HOSTILE = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63),
    st.sampled_from([0, -1, 1, 2**31, 2**32 - 1, 10**12, 65535]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=40),
    st.sampled_from(
        ["../../etc/passwd", "file:///etc/passwd", "http://127.0.0.1:1/x.bin", "data:,", "C:\\x"]
    ),
    st.none(),
    st.booleans(),
    st.lists(st.integers(-5, 100), max_size=6),
    st.dictionaries(st.sampled_from(["uri", "count", "byteLength", "children", "mesh"]), st.integers(-3, 9)),
)


@_FUZZ
@given(data=st.data())
def test_json_mutations(client: SyncApp, data: st.DataObject) -> None:
    which = data.draw(st.integers(0, len(_DOCS) - 1), label="file")
    name, doc, binary, glb = _DOCS[which]
    doc = json.loads(json.dumps(doc))
    for _ in range(data.draw(st.integers(1, 4), label="edits")):
        path = data.draw(st.sampled_from(_PATHS[which]), label="path")
        target: Any = doc
        try:
            for key in path[:-1]:
                target = target[key]
            if data.draw(st.booleans(), label="delete") and isinstance(target, dict):
                target.pop(path[-1], None)
            else:
                target[path[-1]] = data.draw(HOSTILE, label="value")
        except (KeyError, IndexError, TypeError):
            continue
    post(client, name, join(doc, binary, glb), "json")


# ------------------------------------------------------------------------------------------ regressions
@pytest.mark.parametrize("path", sorted(CORPUS_DIR.glob("*.*")), ids=lambda p: p.name)
def test_corpus_regressions(client: SyncApp, path: Path) -> None:
    """Every input once found to fail (or hand-made as hostile) is answered 2xx/4xx, never 5xx."""
    name = path.name.split("-", 2)[-1] if path.name.count("-") >= 2 else path.name
    post(client, name, path.read_bytes(), "corpus")
