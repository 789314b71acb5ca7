"""``make fuzz-readers`` works: a few seconds of coverage-guided fuzzing of the rig readers (atheris) from the
fixture seeds, with no input failing. The long runs and their figures: docs/reliability.md."""

from __future__ import annotations

import re
import subprocess
import sys

from tests.reliability.support import REPO


def test_a_short_coverage_guided_run_finds_nothing() -> None:
    run = subprocess.run(
        [sys.executable, "tools/fuzz_readers.py", "--seconds", "5"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=180,
    )
    summary = run.stdout.strip().splitlines()[-1] if run.stdout.strip() else run.stderr[-2000:]
    assert run.returncode == 0, summary
    found = re.search(
        r"gltf: (\d+) executions in \d+ s .* peak RSS (\d+) MB per process, no failure", summary
    )
    assert found, summary
    assert int(found[1]) > 100 and int(found[2]) < 2048, summary  # the engine ran, within its memory
