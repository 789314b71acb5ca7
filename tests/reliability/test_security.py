"""Security through the real app: uploads never fetch or read what they point to, tenants cannot see or
guess each other's rigs, keys are compared in constant time and never logged or echoed, error bodies carry
no stack trace or path, CORS is off unless configured."""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import inspect
import json
import logging
import socket
import threading
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI
from pydantic import SecretStr

import service.api.deps as deps
from service.main import create_app
from service.settings import Settings
from tests.reliability.motion import clip
from tests.reliability.support import KEYS, RIGS, asgi_client
from tests.rigs.gltf_factory import minimal_rig, pack_glb

pytestmark = pytest.mark.anyio

GODOT_R = RIGS / "godot-xr-hand" / "hand_r.gltf"
WEBXR_R = RIGS / "webxr-generic-hand" / "right.glb"


# ----------------------------------------------------------------------------- uploads point nowhere
@pytest.fixture
def listener() -> Iterator[tuple[str, list[bytes]]]:
    """A loopback TCP listener that records every connection: an upload must never make one."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(8)
    sock.settimeout(0.2)
    seen: list[bytes] = []
    stop = threading.Event()

    def accept() -> None:
        while not stop.is_set():
            try:
                conn, _ = sock.accept()
            except OSError:
                continue
            seen.append(conn.recv(200))
            conn.close()

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield f"127.0.0.1:{sock.getsockname()[1]}", seen
    stop.set()
    thread.join(2)
    sock.close()


def _uris(address: str, tmp: Path) -> list[str]:
    secret = tmp / "secret.bin"
    secret.write_bytes(b"\0" * 4096)
    return [
        f"http://{address}/buffer.bin",
        f"https://{address}/buffer.bin",
        f"//{address}/buffer.bin",
        f"file://{secret}",
        str(secret),
        "../../../../../../etc/passwd",
        "..%2F..%2F..%2Fetc%2Fpasswd",
        "buffer.bin",
        "C:\\Windows\\win.ini",
        "\\\\server\\share\\x.bin",
    ]


async def test_buffer_and_image_uris_are_never_fetched_or_read(
    alice: httpx.AsyncClient, listener: tuple[str, list[bytes]], tmp_path: Path
) -> None:
    address, seen = listener
    for uri in _uris(address, tmp_path):
        gltf, data = minimal_rig()
        gltf["buffers"][0]["uri"] = uri
        r = await alice.post(
            "/v1/rigs", content=json.dumps(gltf), headers={"content-type": "model/gltf+json"}
        )
        assert 400 <= r.status_code < 500, (uri, r.text)
        assert str(tmp_path) not in r.text
        # in a GLB the image URI is refused or dropped, never opened
        gltf, data = minimal_rig()
        gltf["images"] = [{"uri": uri}]
        gltf["textures"] = [{"source": 0}]
        r = await alice.post(
            "/v1/rigs", content=pack_glb(gltf, data), headers={"content-type": "model/gltf-binary"}
        )
        assert r.status_code < 500, (uri, r.text)
        assert str(tmp_path) not in r.text
    await asyncio.sleep(0.3)
    assert seen == [], "an upload made the service open a connection"


async def test_upload_filenames_cannot_traverse(
    alice: httpx.AsyncClient, app: FastAPI, tmp_path: Path
) -> None:
    data = WEBXR_R.read_bytes() + b"traversal"
    evil = f'../../../../{tmp_path.name}-evil/../x"; y="\r\n.glb'
    r = await alice.post("/v1/rigs", files={"file": ("../../../../../tmp/s2h-evil.glb", data)})
    assert r.status_code == 201, r.text
    rig = r.json()
    assert "/" not in rig["name"] and ".." not in rig["name"]
    download = await alice.get(f"/v1/rigs/{rig['id']}/file")
    disposition = download.headers["content-disposition"]
    assert "/" not in disposition and ".." not in disposition.split("filename=")[1].strip('"')[:-4]
    assert download.content == data
    raw = await alice.post(
        "/v1/rigs",
        content=data + b"2",
        headers={
            "content-type": "model/gltf-binary",
            "content-disposition": f'attachment; filename="{evil}"',
        },
    )
    assert raw.status_code == 201, raw.text
    d2 = (await alice.get(f"/v1/rigs/{raw.json()['id']}/file")).headers["content-disposition"]
    assert "\r" not in d2 and "\n" not in d2 and "/" not in d2
    data_dir: Path = app.state.settings.data_dir

    def written() -> tuple[bool, set[str]]:
        return Path("/tmp/s2h-evil.glb").exists(), {p.name for p in data_dir.iterdir()}

    evil_exists, names = await asyncio.to_thread(written)
    assert not evil_exists
    assert names <= {"s2h.sqlite3", "s2h.sqlite3-wal", "s2h.sqlite3-shm"}


# ----------------------------------------------------------------------------------------- tenants
async def test_same_bytes_two_tenants_give_unrelated_ids_and_404_across(
    alice: httpx.AsyncClient, bob: httpx.AsyncClient
) -> None:
    data = GODOT_R.read_bytes()
    a = await alice.post("/v1/rigs", files={"file": (GODOT_R.name, data)})
    b = await bob.post("/v1/rigs", files={"file": (GODOT_R.name, data)})
    assert a.status_code in (200, 201) and b.status_code in (200, 201)
    ida, idb = a.json()["id"], b.json()["id"]
    assert ida != idb
    digest = hashlib.sha256(data).hexdigest()
    assert digest not in (ida, idb)  # not derivable from the content alone
    for tenant in ("alice", "bob"):  # nor from tenant + content without the store's secret
        assert hashlib.sha256(tenant.encode() + b"\0" + bytes.fromhex(digest)).hexdigest() not in (ida, idb)
    for method, url in [
        ("GET", f"/v1/rigs/{ida}"),
        ("GET", f"/v1/rigs/{ida}/file"),
        ("DELETE", f"/v1/rigs/{ida}"),
    ]:
        r = await bob.request(method, url)
        assert r.status_code == 404, (method, url, r.text)
        assert ida in r.text or "no rig" in r.text
    r = await bob.patch(
        f"/v1/rigs/{ida}", json={"overrides": {"right": {"thumb": {"splay_rotation_deg": 5}}}}
    )
    assert r.status_code == 404
    motion = clip(a.json(), 5)
    r = await bob.post(
        "/v1/retarget", json={"source_rig": ida, "target_rig": idb, "motion": motion, "mode": "copy"}
    )
    assert r.status_code == 404 and "source_rig" in r.text
    assert ida not in {x["id"] for x in (await bob.get("/v1/rigs")).json()["data"]}
    # jobs are per tenant too
    job = await alice.post(
        "/v1/jobs", json={"source_rig": ida, "target_rig": ida, "motion": motion, "mode": "copy"}
    )
    assert job.status_code == 202, job.text
    assert (await bob.get(job.headers["location"])).status_code == 404
    assert (await bob.get(job.headers["location"] + "/result")).status_code == 404
    assert (await alice.get(f"/v1/rigs/{ida}")).status_code == 200  # bob's DELETE did nothing


# -------------------------------------------------------------------------------------------- API keys
async def test_keys_compared_in_constant_time_against_every_key(
    app: FastAPI, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[tuple[int, int]] = []
    real = hmac.compare_digest

    def spy(a: bytes, b: bytes) -> bool:
        calls.append((len(a), len(b)))
        return real(a, b)

    monkeypatch.setattr(deps.hmac, "compare_digest", spy)  # type: ignore[attr-defined]
    n_keys = len(app.state.api_keys)
    for key, expected in [
        (KEYS["alice"], 200),
        (KEYS["bob"], 200),
        ("wrong", 401),
        (KEYS["alice"][:-1] + "X", 401),
    ]:
        calls.clear()
        async with asgi_client(app, None, headers={"Authorization": f"Bearer {key}"}) as client:
            assert (await client.get("/v1/rigs")).status_code == expected
        assert len(calls) == n_keys, "every configured key is compared, with no early exit"
    source = inspect.getsource(deps.get_tenant)
    assert "compare_digest" in source and "presented ==" not in source and "== presented" not in source


async def test_keys_never_logged_nor_echoed(
    app: FastAPI, caplog: pytest.LogCaptureFixture, capfd: pytest.CaptureFixture[str]
) -> None:
    near = KEYS["alice"][:-1] + ("A" if KEYS["alice"][-1] != "A" else "B")
    attempts = [
        {"Authorization": f"Bearer {near}"},
        {"Authorization": f"Basic {KEYS['alice']}"},
        {"Authorization": f"bearer {KEYS['bob']}x"},
        {"Authorization": KEYS["alice"]},
        {"Authorization": f"Bearer {KEYS['alice']} {KEYS['bob']}"},
        {"X-Api-Key": KEYS["alice"]},
    ]
    secrets = [*KEYS.values(), near]
    with caplog.at_level(logging.DEBUG):
        for headers in attempts:
            async with asgi_client(app, None, headers=headers) as client:
                for method, url in [("GET", "/v1/rigs"), ("POST", "/v1/retarget"), ("DELETE", "/v1/rigs/x")]:
                    r = await client.request(method, url)
                    assert r.status_code == 401 and r.headers["www-authenticate"].startswith("Bearer")
                    assert not any(s in r.text or s in str(r.headers) for s in secrets)
        async with asgi_client(app, "alice") as client:  # and a successful call logs no key either
            assert (await client.get("/v1/rigs")).status_code == 200
    out, err = capfd.readouterr()
    logged = caplog.text + out + err
    assert not any(s in logged for s in secrets)


def test_settings_never_show_the_keys() -> None:
    settings = Settings(api_keys=SecretStr(f"alice:{KEYS['alice']}"))
    assert KEYS["alice"] not in repr(settings) and KEYS["alice"] not in str(settings.model_dump())
    with pytest.raises(ValueError) as info:
        Settings(api_keys=SecretStr(f"alice:{KEYS['alice']},broken-entry-{KEYS['bob']}"))
    assert KEYS["bob"] not in str(info.value) and KEYS["alice"] not in str(info.value)


# ---------------------------------------------------------------------------------------- error bodies
async def test_every_error_class_is_a_clean_problem(
    alice: httpx.AsyncClient, anonymous: httpx.AsyncClient
) -> None:
    """Each response passes the suite's leak check (client hook); here the error classes are provoked."""
    rig = (await alice.post("/v1/rigs", files={"file": (GODOT_R.name, GODOT_R.read_bytes())})).json()
    ok = {"source_rig": rig["id"], "target_rig": rig["id"], "mode": "copy", "motion": clip(rig, 3)}
    cases: list[tuple[Callable[[], Awaitable[httpx.Response]], int]] = [
        (lambda: anonymous.get("/v1/rigs"), 401),
        (lambda: alice.get("/nope"), 404),
        (lambda: alice.put("/v1/rigs"), 405),
        (lambda: alice.get(f"/v1/rigs/{'0' * 64}"), 404),
        (lambda: alice.get("/v1/rigs/../../etc/passwd"), 404),
        (lambda: alice.get("/v1/jobs/%2e%2e%2f%2e%2e%2fetc"), 404),
        (lambda: alice.post("/v1/rigs", content=b"x", headers={"content-type": "text/plain"}), 415),
        (lambda: alice.post("/v1/rigs", content=b"", headers={"content-type": "model/gltf-binary"}), 400),
        (
            lambda: alice.post(
                "/v1/rigs",
                content=b"glTF\x02\0\0\0\xff\xff\xff\xff",
                headers={"content-type": "model/gltf-binary"},
            ),
            400,
        ),
        (
            lambda: alice.post(
                "/v1/retarget", content=b"{not json", headers={"content-type": "application/json"}
            ),
            400,  # malformed JSON: 400 naming the line and column
        ),
        (lambda: alice.post("/v1/retarget", json={**ok, "motion": {"fps": 0, "rotations": {}}}), 422),
        (
            lambda: alice.post(
                "/v1/retarget",
                content=json.dumps(ok).replace("[0.0,", "[NaN,").replace("[0.0, ", "[NaN, "),
                headers={"content-type": "application/json"},
            ),
            422,
        ),
        (
            lambda: alice.post(
                "/v1/retarget",
                json={**ok, "motion": {"fps": 30, "rotations": {"no-such-node": [[0, 0, 0, 1]]}}},
            ),
            422,
        ),
        (
            lambda: alice.post(
                "/v1/retarget", json={**ok, "motion": {"fps": 30, "rotations": {"x": [[0, 0, 1]]}}}
            ),
            422,
        ),
        (lambda: alice.post("/v1/retarget", json=ok, headers={"accept": "image/png"}), 406),
        (lambda: alice.get(f"/v1/jobs/{'0' * 32}/result"), 404),
        (
            lambda: alice.patch(
                f"/v1/rigs/{rig['id']}", json={"overrides": {"left": {"thumb": {"splay_rotation_deg": 1}}}}
            ),
            422,
        ),
    ]
    for send, status in cases:
        r = await send()
        assert r.status_code == status, (r.request.method, r.request.url, r.status_code, r.text)


# ------------------------------------------------------------------------------------------------ CORS
def test_cors_off_by_default_and_configurable(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    async def probe(app: FastAPI, origin: str) -> tuple[httpx.Response, httpx.Response]:
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            simple = await client.get("/healthz", headers={"Origin": origin})
            preflight = await client.options(
                "/v1/rigs",
                headers={
                    "Origin": origin,
                    "Access-Control-Request-Method": "POST",
                    "Access-Control-Request-Headers": "authorization",
                },
            )
        return simple, preflight

    monkeypatch.setenv("S2H_DATA_DIR", str(tmp_path))
    default = create_app(Settings())
    for response in asyncio.run(probe(default, "https://app.example")):
        assert "access-control-allow-origin" not in response.headers
    monkeypatch.setenv("S2H_CORS_ORIGINS", "https://app.example, https://studio.example")
    configured = create_app(Settings())
    simple, preflight = asyncio.run(probe(configured, "https://app.example"))
    assert simple.headers["access-control-allow-origin"] == "https://app.example"
    assert (
        preflight.status_code == 200
        and preflight.headers["access-control-allow-origin"] == "https://app.example"
    )
    assert "authorization" in preflight.headers["access-control-allow-headers"].lower()
    simple, preflight = asyncio.run(probe(configured, "https://evil.example"))
    assert "access-control-allow-origin" not in simple.headers
    assert preflight.status_code == 400 and "access-control-allow-origin" not in preflight.headers
