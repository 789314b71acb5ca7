"""Run the Khronos glTF validator (tools/gltf-validate, installed by ``make node-deps``) on GLB bytes."""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

TOOL = Path(__file__).resolve().parents[2] / "tools" / "gltf-validate"


def validator_ready() -> bool:
    return shutil.which("node") is not None and (TOOL / "node_modules" / "gltf-validator").is_dir()


def validate_many(files: dict[str, bytes], timeout: float = 300.0) -> dict[str, dict[str, Any]]:
    """name → the validator's JSON report (``report["issues"]["numErrors"]``, ``["messages"]``...)."""
    if not validator_ready():
        raise RuntimeError("the glTF validator is not installed: run `make node-deps`")
    with tempfile.TemporaryDirectory(prefix="s2h-validate-") as tmp:
        paths = {}
        for i, (name, data) in enumerate(files.items()):
            p = Path(tmp) / f"{i}.glb"
            p.write_bytes(data)
            paths[str(p)] = name
        proc = subprocess.run(
            ["node", str(TOOL / "validate.mjs"), *paths],
            capture_output=True,
            timeout=timeout,
            check=True,
        )
        reports = json.loads(proc.stdout)
    return {paths[p]: r for p, r in reports.items()}


def validate_glb(data: bytes) -> dict[str, Any]:
    return validate_many({"x": data})["x"]


def errors_of(report: dict[str, Any]) -> list[str]:
    """Error messages (severity 0) as 'CODE pointer: message' strings."""
    return [
        f"{m['code']} {m.get('pointer', '')}: {m['message']}"
        for m in report["issues"]["messages"]
        if m["severity"] == 0
    ]
