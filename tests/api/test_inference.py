"""AsrnModel: loads the ONNX + manifest, checks the contract, runs batched tensors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from service.inference import AsrnModel, ModelContractError
from tests.api.api_support import IDENTITY_6D, build_tiny_model


def test_tiny_model_runs_batched(tmp_path: Path) -> None:
    model = AsrnModel(build_tiny_model(tmp_path))
    model.warmup()
    out = model.run(np.ones((2, 1740, 7)), np.ones((2, 243)))
    assert out.shape == (2, 90, 7) and out.dtype == np.float32
    np.testing.assert_array_equal(out[:, :, 3], np.broadcast_to(IDENTITY_6D[0, :, 0], (2, 90)))
    assert len(model.sha256) == 64
    with pytest.raises(ValueError, match="asm must have shape"):
        model.run(np.ones((2, 1700, 7)), np.ones((2, 243)))


def test_sha256_mismatch_is_refused(tmp_path: Path) -> None:
    path = build_tiny_model(tmp_path)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    manifest["sha256"] = "0" * 64
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelContractError, match="sha256"):
        AsrnModel(path)


def test_wrong_contract_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ModelContractError, match="asm"):
        AsrnModel(build_tiny_model(tmp_path, asm_channels=1000))


def test_missing_files(tmp_path: Path) -> None:
    with pytest.raises(ModelContractError, match="not found"):
        AsrnModel(tmp_path / "nope.onnx")
    path = build_tiny_model(tmp_path)
    (tmp_path / "manifest.json").unlink()
    with pytest.raises(ModelContractError, match="manifest"):
        AsrnModel(path)
