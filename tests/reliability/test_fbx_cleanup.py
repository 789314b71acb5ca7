"""A timed-out FBX conversion leaves nothing behind, on a real server (issue 23, probe finding 4).

Before: after a 504 the ``s2h-fbx-*`` temporary folder with the upload stayed in the temp dir, and once the
converter (assimp) kept running, orphaned: the pool SIGKILLs a worker past its timeout, so neither the
worker's ``TemporaryDirectory`` cleanup nor ``subprocess.run``'s kill ran. Now each worker leads a process
group and names its temporary folders after its pid; the pool kills the group and removes those folders
whenever a worker ends, and nothing is kept in the temp dir between tasks. The server runs with ``TMPDIR``
set to a folder of the test's, so that what is left in it can be listed.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from service.rigs.fbx_reader import assimp_available
from tests.reliability.support import RIGS, Server, http_client

pytestmark = pytest.mark.skipif(not assimp_available(), reason="assimp is not installed")


def big_ascii_fbx(vertices: int) -> bytes:
    """An ASCII FBX of one triangle-strip mesh: ≈ 42 bytes per vertex, assimp needs ≈ 3 µs per vertex."""
    rng = np.random.default_rng(0)
    v = ",".join(f"{x:.4f}" for x in rng.random(vertices * 3))
    i = np.arange(vertices - 2)
    tris = ",".join(map(str, np.stack([i, i + 1, -(i + 2) - 1], axis=1).ravel()))
    return f"""; FBX 7.4.0 project file
FBXHeaderExtension:  {{
	FBXHeaderVersion: 1003
	FBXVersion: 7400
}}
GlobalSettings:  {{
	Version: 1000
	Properties70:  {{
		P: "UpAxis", "int", "Integer", "",1
		P: "UnitScaleFactor", "double", "Number", "",1
	}}
}}
Objects:  {{
	Geometry: 1000, "Geometry::big", "Mesh" {{
		Vertices: *{vertices * 3} {{
			a: {v}
		}}
		PolygonVertexIndex: *{3 * (vertices - 2)} {{
			a: {tris}
		}}
		GeometryVersion: 124
	}}
	Model: 2000, "Model::big", "Mesh" {{
		Version: 232
	}}
}}
Connections:  {{
	C: "OO",1000,2000
	C: "OO",2000,0
}}
""".encode()


def _left_in(tmp: Path) -> list[str]:
    """What the service left in ``tmp`` (``s2h-*``; onnxruntime's import writes a ``.ses`` file there)."""
    return sorted(
        str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.relative_to(tmp).parts[0].startswith("s2h-")
    )


def _processes_in(tmp: Path) -> list[str]:
    """Command lines of the live processes whose working directory is inside ``tmp`` (assimp runs in its
    conversion folder); zombies are not live."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cwd = os.readlink(entry / "cwd")
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state == "Z":  # killed and exited, waiting for init to reap it: nothing runs or holds files
            continue
        if cwd.startswith(str(tmp)):
            found.append(f"{entry.name}: {cmdline}")
    return found


def test_a_timed_out_conversion_leaves_no_file_and_no_process(tmp_path: Path, tiny_model: Path) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    data = big_ascii_fbx(700_000)  # ≈ 30 MB, ≈ 2 s of assimp here
    server = Server(
        tmp_path / "data",
        tiny_model,
        tmp_path / "server.log",
        env={"TMPDIR": str(tmp), "S2H_REQUEST_TIMEOUT_S": "0.8", "S2H_MAX_UPLOAD_MB": "64"},
    )
    try:
        server.wait_ready()
        with http_client(server.base) as client:
            t0 = time.monotonic()
            r = client.post("/v1/rigs", files={"file": ("big.fbx", data)})
            elapsed = time.monotonic() - t0
            assert r.status_code == 504, r.text
            assert r.json()["type"] == "urn:s2h:problem:timeout"
            left = _left_in(tmp)
            assert left == [], left  # the killed worker's conversion folder went with it
            deadline = time.monotonic() + 5.0  # the killed group may still be exiting (no cmdline left)
            while (running := _processes_in(tmp)) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert running == [], running
            assert not any("assimp" in p for p in _processes_in(Path("/"))), "an assimp is still running"
            # the service goes on: a real FBX registers, and its conversion folder is gone after it
            fbx = RIGS / "ultraleap-lopoly-hand" / "LoPoly_Rigged_Hand_Left.fbx"
            server.wait_ready()
            ok = client.post("/v1/rigs", files={"file": (fbx.name, fbx.read_bytes())})
            assert ok.status_code == 201, ok.text
            assert _left_in(tmp) == [], _left_in(tmp)
    finally:
        server.stop()
    assert _left_in(tmp) == [], _left_in(tmp)
    print(f"\n504 after {elapsed:.2f} s for a {len(data) / 2**20:.1f} MiB FBX; nothing left in TMPDIR")
