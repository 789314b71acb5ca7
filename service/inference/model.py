"""``AsrnModel``: one onnxruntime session for the ASRN, checked against its ``manifest.json`` at load.

The contract (architecture.md): input ``asm`` float32 ``(B, 1740, T)``, input ``static`` float32 ``(B, 243)``,
output ``rot6d`` float32 ``(B, 90, T)``; B and T are dynamic. ``manifest.json`` sits next to the ONNX file and
records the file's ``sha256`` and the same I/O names, dtypes and shapes (symbolic dims as strings); a model
whose bytes, names or fixed dims disagree with the manifest or with the contract is refused at load
(:class:`ModelContractError`), so a service never serves a model it cannot feed.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
from numpy.typing import NDArray

ASM_CHANNELS = 1740
STATIC_CHANNELS = 243
OUT_CHANNELS = 90

#: name -> (dtype, shape with None for dynamic dims)
CONTRACT_INPUTS: dict[str, tuple[str, tuple[int | None, ...]]] = {
    "asm": ("float32", (None, ASM_CHANNELS, None)),
    "static": ("float32", (None, STATIC_CHANNELS)),
}
CONTRACT_OUTPUTS: dict[str, tuple[str, tuple[int | None, ...]]] = {
    "rot6d": ("float32", (None, OUT_CHANNELS, None))
}

_ORT_DTYPES = {"tensor(float)": "float32", "tensor(double)": "float64", "tensor(int64)": "int64"}


class ModelContractError(Exception):
    """The model file, its manifest and the service's I/O contract disagree (or a file is missing)."""


@dataclass(frozen=True)
class ModelInfo:
    path: str
    sha256: str
    opset: int | None
    manifest: dict[str, Any]


def file_sha256(path: Path) -> str:
    """Hex sha256 of a file (the manifest's ``sha256``; written by models/export.py, checked here)."""
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _fixed(shape: Any) -> tuple[int | None, ...]:
    return tuple(d if isinstance(d, int) and not isinstance(d, bool) and d > 0 else None for d in shape)


def _check_tensor(
    kind: str, name: str, dtype: str, shape: Any, want: tuple[str, tuple[int | None, ...]]
) -> None:
    want_dtype, want_shape = want
    if dtype != want_dtype:
        raise ModelContractError(f"{kind} {name!r} has dtype {dtype}, the contract needs {want_dtype}")
    got = _fixed(shape)
    if len(got) != len(want_shape) or any(
        w is not None and g != w for g, w in zip(got, want_shape, strict=False)
    ):
        raise ModelContractError(
            f"{kind} {name!r} has shape {list(shape)}, the contract needs {list(want_shape)}"
        )


class AsrnModel:
    """Load ``path`` (an ``.onnx``) and ``manifest.json`` beside it; ``run(asm, static) -> rot6d``.

    ``intra_op_threads`` is set explicitly (default 1: one worker process per core pair on small boxes);
    inter-op parallelism is off (sequential execution). Only ``CPUExecutionProvider`` is used.
    """

    def __init__(self, path: str | Path, *, intra_op_threads: int = 1, verify_sha256: bool = True) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise ModelContractError(f"model file {self.path.name!r} not found")
        manifest_path = self.path.with_name("manifest.json")
        if not manifest_path.is_file():
            raise ModelContractError(f"manifest.json not found next to {self.path.name!r}")
        try:
            manifest = json.loads(manifest_path.read_text())
        except (OSError, ValueError) as exc:
            raise ModelContractError(f"manifest.json is unreadable: {exc}") from None
        if not isinstance(manifest, dict):
            raise ModelContractError("manifest.json must hold an object")
        sha = file_sha256(self.path)
        if verify_sha256 and manifest.get("sha256") != sha:
            raise ModelContractError(f"{self.path.name!r} does not match the sha256 in manifest.json")
        self._check_manifest(manifest)

        options = ort.SessionOptions()
        options.intra_op_num_threads = intra_op_threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.log_severity_level = 3
        options.enable_cpu_mem_arena = False  # activations for long clips are freed after each run (RSS)
        try:
            self.session = ort.InferenceSession(
                str(self.path), sess_options=options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own untyped errors
            raise ModelContractError(
                f"onnxruntime cannot load {self.path.name!r}: {type(exc).__name__}"
            ) from None
        self._check_session()
        opset = manifest.get("opset")
        self.info = ModelInfo(str(self.path), sha, opset if isinstance(opset, int) else None, manifest)

    @staticmethod
    def _check_manifest(manifest: dict[str, Any]) -> None:
        for kind, contract in (("inputs", CONTRACT_INPUTS), ("outputs", CONTRACT_OUTPUTS)):
            entries = manifest.get(kind)
            if not isinstance(entries, list):
                raise ModelContractError(f"manifest.json has no {kind} list")
            by_name = {e.get("name"): e for e in entries if isinstance(e, dict)}
            if set(by_name) != set(contract):
                raise ModelContractError(
                    f"manifest {kind} are {sorted(map(str, by_name))}, need {sorted(contract)}"
                )
            for name, want in contract.items():
                entry = by_name[name]
                _check_tensor(
                    f"manifest {kind[:-1]}", name, str(entry.get("dtype")), entry.get("shape", []), want
                )

    def _check_session(self) -> None:
        for kind, args, contract in (
            ("input", self.session.get_inputs(), CONTRACT_INPUTS),
            ("output", self.session.get_outputs(), CONTRACT_OUTPUTS),
        ):
            names = {a.name for a in args}
            if names != set(contract):
                raise ModelContractError(
                    f"model {kind}s are {sorted(names)}, the contract needs {sorted(contract)}"
                )
            for a in args:
                _check_tensor(
                    f"model {kind}", a.name, _ORT_DTYPES.get(a.type, a.type), a.shape, contract[a.name]
                )

    @property
    def sha256(self) -> str:
        return self.info.sha256

    def run(self, asm: NDArray[Any], static: NDArray[Any]) -> NDArray[np.float32]:
        """``asm (B, 1740, T)``, ``static (B, 243)`` (cast to float32) -> ``rot6d (B, 90, T)`` float32."""
        a = np.ascontiguousarray(asm, dtype=np.float32)
        s = np.ascontiguousarray(static, dtype=np.float32)
        if a.ndim != 3 or a.shape[1] != ASM_CHANNELS:
            raise ValueError(f"asm must have shape (B, {ASM_CHANNELS}, T), got {a.shape}")
        if s.shape != (a.shape[0], STATIC_CHANNELS):
            raise ValueError(f"static must have shape ({a.shape[0]}, {STATIC_CHANNELS}), got {s.shape}")
        (out,) = self.session.run(["rot6d"], {"asm": a, "static": s})
        return np.asarray(out, dtype=np.float32)

    def warmup(self) -> None:
        """One tiny inference, so the first request does not pay for lazy initialisation."""
        self.run(np.zeros((1, ASM_CHANNELS, 4), np.float32), np.zeros((1, STATIC_CHANNELS), np.float32))
