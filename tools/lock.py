"""Write ``requirements.lock`` in sections that say what each pin is for: runtime, ``[postgres]``,
``[embree]``, dev, ``[train]``.

``make lock`` installs every extra into a fresh virtual environment and runs this with that environment's
Python: each pin goes into the first section whose requirements pull it in (the runtime's closure first,
then what ``[postgres]`` adds, and so on), read from the installed packages' metadata. ``pip install -c
requirements.lock`` reads the file as before (comments are ignored); ``make serve`` installs the runtime
section's packages only, ``make test`` all but ``[train]``, ``make venv-train`` everything.

Usage: ``python tools/lock.py [--check] [requirements.lock]`` (``--check``: exit 1 if the file's sections
are not what this writes, without writing).
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
#: (section title, the requirements of pyproject.toml it covers); the client's own (clients/python) count as
#: runtime, since ``s2h retarget --server`` uses it
SECTIONS = [
    ("runtime: make serve (the service, the CLI, clients/python)", "runtime"),
    ("[postgres]: the PostgreSQL store and job queue (S2H_DATABASE_URL)", "postgres"),
    ("[embree]: the faster ray engine for rig registration (optional; numpy otherwise)", "embree"),
    ("dev: make test (lint, types, tests, fuzzing, audit)", "dev"),
    ("[train]: make train / evaluate (PyTorch)", "train"),
]
PIN = re.compile(r"^([A-Za-z0-9_.\-]+)==(\S+)")


def requirements(pyproject: dict[str, object], key: str) -> list[Requirement]:
    project = pyproject["project"]
    assert isinstance(project, dict)
    if key == "runtime":
        client = tomllib.loads((ROOT / "clients/python/pyproject.toml").read_text())["project"]
        return [Requirement(r) for r in [*project["dependencies"], *client["dependencies"]]]
    return [Requirement(r) for r in project["optional-dependencies"][key]]


def closure(reqs: list[Requirement], seen: set[str]) -> set[str]:
    """Canonical names of the installed distributions ``reqs`` pull in (with their requested extras)."""
    found: set[str] = set()
    todo = [(r, frozenset(r.extras)) for r in reqs]
    while todo:
        req, extras = todo.pop()
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        name = canonicalize_name(req.name)
        key = f"{name}[{','.join(sorted(extras))}]"
        if key in seen:
            continue
        seen.add(key)
        try:
            dist = metadata.distribution(req.name)
        except metadata.PackageNotFoundError:
            continue
        found.add(name)
        for sub in dist.requires or []:
            r = Requirement(sub)
            if r.marker is None or r.marker.evaluate({"extra": ""}):
                todo.append((r, frozenset(r.extras)))
            elif any(r.marker.evaluate({"extra": e}) for e in extras):
                r.marker = None
                todo.append((r, frozenset(r.extras)))
    return found


def sectioned(lock_text: str) -> str:
    pins = {}
    for line in lock_text.splitlines():
        m = PIN.match(line.strip())
        if m:
            pins[canonicalize_name(m.group(1))] = line.strip()
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    placed: set[str] = set()
    seen: set[str] = set()
    out = [
        "# Pins of every dependency (make lock writes this file: tools/lock.py), in sections by use;",
        "# each package is listed once, in the first section that needs it; pip reads it as constraints.",
    ]
    for title, key in SECTIONS:
        names = sorted((closure(requirements(pyproject, key), seen) & pins.keys()) - placed)
        placed |= set(names)
        out += ["", f"# {title}", *(pins[n] for n in names)]
    rest = sorted(pins.keys() - placed)
    if rest:
        out += ["", "# pulled in by the tools of the lock environment itself", *(pins[n] for n in rest)]
    return "\n".join(out) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lock", nargs="?", default=str(ROOT / "requirements.lock"))
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    path = Path(args.lock)
    text = sectioned(path.read_text())
    if args.check:
        if text != path.read_text():
            sys.stderr.write(f"{path}: sections are stale; run tools/lock.py\n")
            return 1
        return 0
    path.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
