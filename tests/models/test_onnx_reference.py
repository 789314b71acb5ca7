"""The committed ONNX model reproduces its stored reference outputs — onnxruntime only, no torch (CI)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

MODELS = Path(__file__).resolve().parents[2] / "models"
ONNX, MANIFEST, REFERENCE = MODELS / "asrn.onnx", MODELS / "manifest.json", MODELS / "reference_io.npz"


@pytest.fixture(scope="module")
def manifest() -> dict:
    return json.loads(MANIFEST.read_text())


@pytest.fixture(scope="module")
def session() -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    return ort.InferenceSession(str(ONNX), so, providers=["CPUExecutionProvider"])


def test_manifest_sha256_matches_the_file(manifest: dict) -> None:
    assert manifest["sha256"] == hashlib.sha256(ONNX.read_bytes()).hexdigest()
    assert manifest["file"] == ONNX.name


def test_contract(manifest: dict, session: ort.InferenceSession) -> None:
    ins = {i.name: i for i in session.get_inputs()}
    outs = {o.name: o for o in session.get_outputs()}
    assert set(ins) == {"asm", "static"} and set(outs) == {"rot6d"}
    assert ins["asm"].shape[1] == 1740 and ins["static"].shape[1] == 243 and outs["rot6d"].shape[1] == 90
    assert all(isinstance(d, str) for d in (ins["asm"].shape[0], ins["asm"].shape[2], outs["rot6d"].shape[2]))
    assert [i["name"] for i in manifest["inputs"]] == ["asm", "static"]
    assert [o["name"] for o in manifest["outputs"]] == ["rot6d"]
    assert manifest["inputs"][0]["shape"] == ["B", 1740, "T"]
    assert manifest["outputs"][0]["shape"] == ["B", 90, "T"]
    assert manifest["opset"] >= 17
    assert "licence" in manifest


def test_reference_io_is_reproduced(session: ort.InferenceSession) -> None:
    ref = np.load(REFERENCE)
    cases = sorted({k.split(".")[0] for k in ref.files})
    assert len(cases) >= 2
    for case in cases:
        asm, static, want = ref[f"{case}.asm"], ref[f"{case}.static"], ref[f"{case}.rot6d"]
        assert asm.dtype == np.float32 and static.dtype == np.float32
        got = session.run(["rot6d"], {"asm": asm, "static": static})[0]
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, atol=1e-4, rtol=0, err_msg=case)
