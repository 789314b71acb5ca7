"""The repository stands alone: its fixtures are in ``fixtures/`` with their licences, and nothing reads
the shared folder beside the checkout (which a clone does not have)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import FIXTURES, REPO

sys.path.insert(0, str(REPO / "tools"))
import make_examples

LICENCE = re.compile(r"^licen[cs]e", re.IGNORECASE)


def tracked() -> list[Path]:
    out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    return [REPO / p for p in out.decode().split("\0") if p]


FOLDERS = sorted(
    p.relative_to(FIXTURES).as_posix() for p in [*FIXTURES.glob("*/*/"), FIXTURES / "examples"] if p.is_dir()
)


@pytest.mark.parametrize("folder", FOLDERS)
def test_every_fixture_folder_keeps_its_licence_and_is_in_the_sources_table(folder: str) -> None:
    files = [p.name for p in (FIXTURES / folder).iterdir()]
    assert any(LICENCE.match(f) for f in files), f"{folder} has no licence file: {files}"
    assert f"`{folder}`" in (FIXTURES / "README.md").read_text()


def test_examples_are_what_tools_make_examples_writes() -> None:
    for name, data in make_examples.outputs().items():
        assert (FIXTURES / "examples" / name).read_bytes() == data, f"run tools/make_examples.py ({name})"


def test_nothing_in_the_project_reads_the_shared_folder_beside_it() -> None:
    """A clone has no shared folder beside it: paths into it (``..`` then ``shared``, or
    ``parent / "shared"``) are bugs, except in notes on the optional referee, which lives there."""
    shared = "sha" + "red"  # in two parts: a plain grep for the path finds no false hit in this file
    pattern = re.compile(rf"""\.\./{shared}\b|["']\.\.["'],\s*["']{shared}["']|/ ["']{shared}["']""")
    this = Path(__file__).resolve()
    hits = []
    for path in tracked():
        if path == this or path.suffix not in {
            ".py",
            ".mjs",
            ".js",
            ".ts",
            ".md",
            ".json",
            ".toml",
            ".sh",
            "",
        }:
            continue
        if "node_modules" in path.parts or "static" in path.parts or not path.is_file():
            continue
        text = path.read_text(errors="replace")
        hits += [
            f"{path.relative_to(REPO)}:{i}"
            for i, line in enumerate(text.splitlines(), 1)
            if pattern.search(line) and "referee" not in line
        ]
    assert not hits, hits
