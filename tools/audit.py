"""Audit the pinned dependency set (requirements.lock) with pip-audit against PyPI's vulnerability data.

    .venv/bin/python tools/audit.py            # make audit-report (part of make test)
    .venv/bin/python tools/audit.py --require  # make audit: no audit is a failure

pip-audit's PyPI service reads ``/pypi/<name>/<version>/json``. Where that endpoint is not served (a mirror
that only serves the simple index), pip-audit on its own reports every pin as "not found on PyPI" and exits 0
— a silent pass. This script never lets that happen: it probes the endpoint first and runs pip-audit with
``--strict`` (a pin that cannot be audited fails the run). Exit codes: 0 audited and clean; 1 a vulnerable pin
or a pin that could not be audited; 2 the vulnerability service is unreachable (with ``--require``; without
it a loud notice is printed and the exit code is 0, so that ``make test`` stays runnable offline).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROBE = "https://pypi.org/pypi/pip/25.3/json"  # a versioned JSON document that exists on PyPI


def service_reachable(timeout_s: float = 20.0) -> tuple[bool, str]:
    try:
        with urllib.request.urlopen(PROBE, timeout=timeout_s) as response:
            return response.status == 200, f"HTTP {response.status}"
    except urllib.error.HTTPError as exc:
        return False, f"HTTP {exc.code}"
    except (urllib.error.URLError, OSError) as exc:
        return False, type(exc).__name__


def banner(lines: list[str]) -> None:
    width = max(len(line) for line in lines) + 4
    sys.stderr.write("!" * width + "\n")
    for line in lines:
        sys.stderr.write(f"! {line.ljust(width - 4)} !\n")
    sys.stderr.write("!" * width + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--require", action="store_true", help="fail when the audit cannot run")
    parser.add_argument("--requirements", type=Path, default=REPO / "requirements.lock")
    args = parser.parse_args(argv)
    ok, why = service_reachable()
    if not ok:
        banner(
            [
                "pip-audit NOT RUN: PyPI's vulnerability data is unreachable from here",
                f"({PROBE} answered {why}).",
                "The dependency set has NOT been audited; run `make audit` where PyPI's JSON API is served.",
            ]
        )
        return 2 if args.require else 0
    pip_audit = Path(sys.executable).with_name("pip-audit")
    command = [
        str(pip_audit),
        "--requirement",
        str(args.requirements),
        "--no-deps",  # every line of the lock is an exact pin: audit exactly those
        "--disable-pip",
        "--strict",  # a pin that cannot be audited is a failure, not a skip
        "--progress-spinner",
        "off",
    ]
    done = subprocess.run(command, cwd=REPO, check=False)
    if done.returncode != 0:
        banner([f"pip-audit FAILED (exit {done.returncode}): see above"])
        return 1
    sys.stderr.write(f"pip-audit: every pin of {args.requirements.name} audited, no known vulnerability\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
