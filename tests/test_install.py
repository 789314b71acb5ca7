"""What ``make serve`` promises: the runtime alone serves (the ``[postgres]`` extra is imported only with
``S2H_DATABASE_URL``), and ``--host`` / ``--port`` are passed only when ``HOST`` / ``PORT`` are given, so that
``S2H_HOST`` / ``S2H_PORT`` apply."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tests.conftest import REPO

BLOCKED = ("psycopg", "psycopg_pool", "procrastinate", "embreex", "pytest", "hypothesis")

APP = """
import sys
for name in {blocked!r}:
    sys.modules[name] = None  # import name raises ImportError
from fastapi.testclient import TestClient
from service.main import create_app
from service.settings import Settings
with TestClient(create_app(Settings(data_dir={data!r}, workers=1))) as client:
    assert client.get("/readyz").status_code == 200, client.get("/readyz").text
    assert client.get("/v1/rigs").status_code == 200
print("served")
"""


def test_the_app_serves_without_postgres_embree_or_the_dev_tools(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("S2H_")}
    code = APP.format(blocked=BLOCKED, data=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "served" in out.stdout


def test_postgres_is_an_extra_and_httpx_a_runtime_dependency() -> None:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    runtime = " ".join(project["dependencies"])
    assert "psycopg" not in runtime and "procrastinate" not in runtime
    assert "httpx" in runtime  # s2h retarget --server
    assert {"postgres", "embree", "dev", "train"} <= project["optional-dependencies"].keys()


def test_requirements_lock_says_which_pin_is_for_what() -> None:
    lock = (REPO / "requirements.lock").read_text()
    blocks = lock.split("\n\n")[1:]  # after the file's own comment: "# <section>: ..." then its pins
    titles = [b.split(":")[0].removeprefix("# ") for b in blocks]
    assert titles[:5] == ["runtime", "[postgres]", "[embree]", "dev", "[train]"], titles
    runtime = blocks[0]
    assert "fastapi==" in runtime and "psycopg" not in runtime and "pytest" not in runtime


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
@pytest.mark.parametrize(
    ("args", "tail"),
    [
        ([], "-m service serve"),
        (["HOST=0.0.0.0", "PORT=8301"], "-m service serve --host 0.0.0.0 --port 8301"),
    ],
)
def test_make_serve_passes_host_and_port_only_when_given(args: list[str], tail: str) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("HOST", "PORT")}
    cmd = ["make", "-n", "--no-print-directory", "serve", *args]
    out = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1].endswith(tail), out.stdout
