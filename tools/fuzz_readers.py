"""Coverage-guided fuzzing of the rig readers (atheris, libFuzzer's engine): ``make fuzz-readers``.

Each input goes through :func:`service.rigs.readers.read_rig` under the default read limits, as an upload's
bytes do. A :class:`~service.rigs.errors.RigError` (answered 4xx by the API) is a pass; any other exception is
a crash, an input running past ``--timeout`` a hang, a process past ``--rss-mb`` a memory failure. libFuzzer
writes each failing input to ``tests/reliability/corpus/found-fuzz-<kind>-<sha1>``, where
``test_corpus_regressions`` replays it through the real app from then on.

Targets (``--target``):

* ``gltf``: GLB, glTF JSON and VRM; seeded with every such fixture and with each one's skeleton alone (the
  JSON without meshes, its buffers cut to what the skins and animations use), so that most executions reach
  the node, skin, animation and VRM code quickly;
* ``fbx``: FBX through its converter (assimp, a subprocess per input: about 100 × slower per execution).

Usage: ``python tools/fuzz_readers.py [--target gltf|fbx] [--seconds S] [--runs N]``. The last line sums
the rounds: executions, their rate, the peak RSS of a process, and whether an input failed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import atheris

with atheris.instrument_imports(include=["service.rigs"]):
    from service.rigs.errors import RigError
    from service.rigs.limits import DEFAULT_LIMITS
    from service.rigs.readers import read_rig

ROOT = Path(__file__).resolve().parents[1]
CORPUS_DIR = ROOT / "tests" / "reliability" / "corpus"
FIXTURES = sorted(
    p for d in ("fixtures/rigs", "fixtures/examples") for p in (ROOT / d).glob("**/*") if p.is_file()
)
SUFFIXES = {"gltf": (".glb", ".gltf", ".vrm"), "fbx": (".fbx",)}
_ROUND_RUNS = 100_000  # executions per engine process


def _split_glb(data: bytes) -> tuple[dict[str, Any], bytes]:
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    rest = data[20 + length :]
    return doc, rest[8:] if len(rest) >= 8 else b""


def _pack_glb(doc: dict[str, Any], binary: bytes) -> bytes:
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    if binary:
        chunks += struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def skeleton_seed(data: bytes) -> bytes | None:
    """A GLB/VRM's skeleton alone: its JSON without meshes, images or textures (the nodes, skins, animations
    and extensions kept) and its BIN chunk unchanged; None for other files."""
    if data[:4] != b"glTF":
        return None
    doc, binary = _split_glb(data)
    for key in ("meshes", "images", "textures", "materials", "samplers"):
        doc.pop(key, None)
    for node in doc.get("nodes", []):
        node.pop("mesh", None)
    return _pack_glb(doc, binary)


def seed_corpus(target: str, folder: Path) -> list[Path]:
    """Write the seeds of ``target`` into ``folder``; returns them."""
    seeds = []
    for path in FIXTURES:
        if path.suffix.lower() not in SUFFIXES[target]:
            continue
        data = path.read_bytes()
        variants = [data] if target == "fbx" else [data, skeleton_seed(data)]
        for k, blob in enumerate(v for v in variants if v is not None):
            seeds.append(folder / f"{path.stem}-{k}{path.suffix.lower()}")
            seeds[-1].write_bytes(blob)
    return seeds


def one_input(data: bytes) -> None:
    """Read ``data`` as an upload; a reader error is the expected answer to a broken file."""
    try:
        read_rig(data, None, DEFAULT_LIMITS)
    except RigError:
        pass


def _engine(flags: list[str], folders: list[Path]) -> tuple[int, dict[str, int]]:
    """One libFuzzer process over ``folders`` (the first gets the new inputs); its exit status and final
    stats (``stat::name: value``), its output passed through."""
    command = [sys.executable, __file__, "--worker", *flags, *map(str, folders)]
    stats: dict[str, int] = {}
    with subprocess.Popen(
        command, cwd=ROOT, stderr=subprocess.STDOUT, stdout=subprocess.PIPE, text=True
    ) as proc:
        assert proc.stdout is not None
        for line in proc.stdout:
            sys.stdout.write(line)
            if line.startswith("stat::"):
                name, _, value = line[6:].partition(":")
                stats[name.strip()] = int(value.strip() or 0)
    return proc.returncode, stats


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--target", choices=sorted(SUFFIXES), default="gltf")
    parser.add_argument("--seconds", type=int, default=600, help="stop after this long")
    parser.add_argument("--runs", type=int, default=-1, help="stop after this many executions (-1: no cap)")
    parser.add_argument("--timeout", type=int, default=20, help="seconds one input may take (else a hang)")
    parser.add_argument("--rss-mb", type=int, default=2048, help="memory a fuzzing process may hold")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args, engine = parser.parse_known_args(argv)
    if args.worker:  # one libFuzzer process (started by _engine), engine flags in ``engine``
        atheris.Setup([sys.argv[0], *engine], one_input)
        atheris.Fuzz()
        return 0
    work = Path(tempfile.mkdtemp(prefix=f"s2h-fuzz-{args.target}-"))
    try:
        seeds, corpus = work / "seeds", work / "corpus"
        seeds.mkdir()
        corpus.mkdir()
        seed_corpus(args.target, seeds)
        for path in sorted(CORPUS_DIR.glob("*.*")):  # what failed once is where the search starts
            shutil.copy(path, seeds / path.name)
        flags = [
            f"-timeout={args.timeout}",
            f"-rss_limit_mb={args.rss_mb}",
            "-max_len=1048576",
            "-print_final_stats=1",
            f"-artifact_prefix={CORPUS_DIR}/found-fuzz-",
        ]
        # the engine's own memory grows with its executions (the reader's stays flat: replaying a corpus
        # 12 times holds 54 MB), so it runs in rounds of fresh processes, each resuming from the corpus
        total, peak, t0, status = 0, 0, time.monotonic(), 0
        while status == 0:
            left_s = args.seconds - (time.monotonic() - t0)
            left_runs = _ROUND_RUNS if args.runs < 0 else min(_ROUND_RUNS, args.runs - total)
            if left_s < 1 or left_runs <= 0:
                break
            status, stats = _engine(
                [*flags, f"-runs={left_runs}", f"-max_total_time={int(left_s)}"], [corpus, seeds]
            )
            total += stats.get("number_of_executed_units", 0)
            peak = max(peak, stats.get("peak_rss_mb", 0))
        elapsed = time.monotonic() - t0
        verdict = "no failure" if status == 0 else f"a failure (exit {status}), its input in {CORPUS_DIR}"
        sys.stdout.write(
            f"s2h fuzz-readers {args.target}: {total} executions in {elapsed:.0f} s "
            f"({total / max(elapsed, 1e-9):.0f}/s), peak RSS {peak} MB per process, {verdict}\n"
        )
        return status
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
