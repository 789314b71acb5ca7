"""Export TBSRecon alone to ONNX (method-spec §5.4) and write the files the service loads.

Usage::

    python -m models.export --ckpt models/runs/full/best.pt      # -> models/asrn.onnx, manifest.json,
                                                                  #    reference_io.npz

Writes ``asrn.onnx`` (opset 17; inputs ``asm`` (B, 1740, T), ``static`` (B, 243); output ``rot6d`` (B, 90, T);
dynamic B and T), ``manifest.json`` (sha256, I/O contract, training config, data, metrics, licence) and
``reference_io.npz`` (a few input/output pairs so CI checks parity with onnxruntime alone). The manifest is
only written if onnxruntime matches PyTorch to max |Δ| < 1e-4 on random and real inputs (§5.4, §11.4).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch

from models.net import NetConfig, TBSRecon, param_count
from service.inference.model import file_sha256

OPSET = 17
PARITY_TOL = 1e-4
MODELS_DIR = Path(__file__).resolve().parent
LICENCE = (
    "Trained only on generated data: procedural hand rigs (models.procedural) and generated motion "
    "(models.motion), plus, where listed under data, features of the public fixture rigs and poses, "
    "which are CC0-1.0 / MIT / Apache-2.0 assets. No Mixamo, MANO, InterHand2.6M or other restricted "
    "data or weights were used. The model file is distributed under the project's MIT licence."
)


def git_sha() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=MODELS_DIR)
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def export_onnx(model: torch.nn.Module, path: Path, c_in: int = 1740, c_static: int = 243) -> None:
    """``model`` (inputs ``asm (B, c_in, T)``, ``static (B, c_static)``; output ``rot6d``) → ONNX at ``path``,
    opset :data:`OPSET`, dynamic B and T (§5.4)."""
    model = model.eval()
    asm = torch.randn(2, c_in, 8)
    static = torch.randn(2, c_static)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(
            model,
            (asm, static),
            str(path),
            input_names=["asm", "static"],
            output_names=["rot6d"],
            opset_version=OPSET,
            dynamic_axes={"asm": {0: "B", 2: "T"}, "static": {0: "B"}, "rot6d": {0: "B", 2: "T"}},
            dynamo=False,
        )


def run_onnx(path: Path, asm: np.ndarray, static: np.ndarray) -> np.ndarray:
    so = ort.SessionOptions()
    so.intra_op_num_threads = 2
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    out: np.ndarray = sess.run(["rot6d"], {"asm": asm, "static": static})[0]
    return out


def parity_cases(
    cfg: NetConfig, real: dict[str, np.ndarray] | None
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Named (asm, static) float32 inputs: random with several B/T, and real features when given."""
    rng = np.random.default_rng(0)
    cases = {
        "random_b2_t8": (rng.normal(size=(2, cfg.c_in, 8)), rng.normal(size=(2, cfg.c_static))),
        "random_b1_t1": (rng.normal(size=(1, cfg.c_in, 1)), rng.normal(size=(1, cfg.c_static))),
        "random_b3_t13": (rng.normal(size=(3, cfg.c_in, 13)), rng.normal(size=(3, cfg.c_static))),
    }
    if real is not None:
        cases["real"] = (real["asm"], real["static"])
    return {k: (a.astype(np.float32), s.astype(np.float32)) for k, (a, s) in cases.items()}


def export(
    model: TBSRecon,
    out_dir: Path = MODELS_DIR,
    *,
    real: dict[str, np.ndarray] | None = None,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Export, check parity, write asrn.onnx + reference_io.npz + manifest.json; returns the manifest."""
    out_dir.mkdir(parents=True, exist_ok=True)
    onnx_path = out_dir / "asrn.onnx"
    model = model.eval()
    export_onnx(model, onnx_path, model.cfg.c_in, model.cfg.c_static)

    parity: dict[str, float] = {}
    ref: dict[str, np.ndarray] = {}
    for name, (a, s) in parity_cases(model.cfg, real).items():
        with torch.no_grad():
            want = model(torch.from_numpy(a), torch.from_numpy(s)).numpy()
        got = run_onnx(onnx_path, a, s)
        parity[name] = float(np.abs(got - want).max())
        if parity[name] >= PARITY_TOL:
            raise RuntimeError(f"onnxruntime vs torch parity failed on {name}: max |Δ| = {parity[name]:.3g}")
        if name in ("random_b2_t8", "random_b1_t1", "real"):  # keep the stored file small
            ref[f"{name}.asm"], ref[f"{name}.static"], ref[f"{name}.rot6d"] = a, s, want.astype(np.float32)
    if real is None:
        print("warning: no real inputs given; parity checked on random inputs only")
    np.savez_compressed(out_dir / "reference_io.npz", **ref)

    cfg = model.cfg
    manifest: dict[str, Any] = {
        "name": "asrn",
        "description": "Semantics2Hands ASRN (TBSRecon, spec §5), right-hand network; left hands by "
        "mirroring (§10.3). Output is raw 6D (first two rows of Q_tbs per joint, §0.2); decode, then "
        "apply §2.7.",
        "file": onnx_path.name,
        "sha256": file_sha256(onnx_path),
        "bytes": onnx_path.stat().st_size,
        "opset": OPSET,
        "inputs": [
            {"name": "asm", "dtype": "float32", "shape": ["B", cfg.c_in, "T"], "layout": "§5.1 D^F then D^P"},
            {
                "name": "static",
                "dtype": "float32",
                "shape": ["B", cfg.c_static],
                "layout": "service.geometry.canonical.static_input: 63 offsets/σ + 180 M_rest (§10.2)",
            },
        ],
        "outputs": [
            {"name": "rot6d", "dtype": "float32", "shape": ["B", cfg.c_out, "T"], "layout": "(f·3 + j)·6 + d"}
        ],
        "hand": "right",
        "fps": 5,
        "window": 8,
        "net": cfg.to_dict(),
        "params": param_count(model),
        "parity_max_abs_diff": parity,
        "parity_tol": PARITY_TOL,
        "reference_io": "reference_io.npz",
        "licence": LICENCE,
        "git_sha": git_sha(),
        "torch_version": torch.__version__,
        "onnxruntime_version": ort.__version__,
    }
    manifest.update(extra or {})
    (out_dir / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=False) + "\n")
    return manifest


def load_checkpoint(path: Path) -> tuple[TBSRecon, dict[str, Any]]:
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    model = TBSRecon(NetConfig(**ckpt["model_args"]))
    model.load_state_dict(ckpt["model"])
    return model, ckpt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", type=Path, required=True, help="checkpoint written by models.train")
    ap.add_argument("--out", type=Path, default=MODELS_DIR)
    args = ap.parse_args()
    torch.set_num_threads(2)
    model, ckpt = load_checkpoint(args.ckpt)
    extra: dict[str, Any] = {k: ckpt[k] for k in ("training", "data", "metrics") if k in ckpt}
    manifest = export(model, args.out, real=ckpt.get("real_io"), extra=extra)
    print(json.dumps({k: manifest[k] for k in ("sha256", "params", "parity_max_abs_diff")}, indent=2))


if __name__ == "__main__":
    main()
