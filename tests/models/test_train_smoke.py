"""A tiny training run decreases the loss and writes a self-describing checkpoint (< 1 minute)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("service.geometry.canonical")  # static_input (§5.1, §10.2)

from models import train as mtrain  # noqa: E402

pytestmark = pytest.mark.torch


def test_smoke_training_decreases_the_loss(tmp_path: Path) -> None:
    cfg = dataclasses.replace(
        mtrain.CONFIGS["smoke"],
        out_dir=str(tmp_path),
        n_train_rigs=4,
        n_val_rigs=2,
        clip_seconds=4.0,
        batch_size=8,
        steps=30,
        eval_every=15,
        log_every=5,
        threads=1,
    )
    mtrain.train(cfg)
    history = json.loads((tmp_path / "history.json").read_text())
    losses = [h["loss"] for h in history if "loss" in h]
    assert losses[-1] < losses[0] - 1.0
    val = [h["val_semi_rf"] for h in history if "val_semi_rf" in h]
    assert val[-1] < 0.0
    ckpt = torch.load(tmp_path / "best.pt", weights_only=False)
    assert {"model", "model_args", "training", "data", "metrics", "real_io"} <= set(ckpt)
