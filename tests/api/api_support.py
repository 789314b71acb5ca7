"""A tiny ONNX model with the ASRN I/O contract, built in code (no torch): rot6d = identity 6D per joint."""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import httpx
import numpy as np
import onnx
from fastapi import FastAPI
from onnx import TensorProto, helper, numpy_helper

from service.settings import Settings

KEYS = {"alice": "alice-key-0123456789", "bob": "bob-key-9876543210"}
SYNC_MAX_FRAMES = 40
MAX_UPLOAD_MB = 4


IDENTITY_6D = np.tile(np.array([1, 0, 0, 0, 1, 0], np.float32), 15).reshape(1, 90, 1)


def build_tiny_model(directory: Path, *, asm_channels: int = 1740) -> Path:
    """Write ``asrn.onnx`` + ``manifest.json`` into ``directory``; returns the model path."""
    directory.mkdir(parents=True, exist_ok=True)
    inits = [
        numpy_helper.from_array(IDENTITY_6D, "identity"),
        numpy_helper.from_array(np.array([0], np.int64), "start"),
        numpy_helper.from_array(np.array([90], np.int64), "end"),
        numpy_helper.from_array(np.array([1], np.int64), "axis1"),
        numpy_helper.from_array(np.array([2], np.int64), "axis2"),
        numpy_helper.from_array(np.array(0.0, np.float32), "zero"),
    ]
    nodes = [
        helper.make_node("Slice", ["asm", "start", "end", "axis1"], ["head"]),  # (B, 90, T)
        helper.make_node("Mul", ["head", "zero"], ["zeros"]),
        helper.make_node("ReduceSum", ["static", "axis1"], ["s_sum"], keepdims=1),  # (B, 1)
        helper.make_node("Unsqueeze", ["s_sum", "axis2"], ["s_sum3"]),  # (B, 1, 1)
        helper.make_node("Mul", ["s_sum3", "zero"], ["s_zero"]),
        helper.make_node("Add", ["zeros", "s_zero"], ["zeros2"]),
        helper.make_node("Add", ["zeros2", "identity"], ["rot6d"]),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny_asrn",
        [
            helper.make_tensor_value_info("asm", TensorProto.FLOAT, ["B", asm_channels, "T"]),
            helper.make_tensor_value_info("static", TensorProto.FLOAT, ["B", 243]),
        ],
        [helper.make_tensor_value_info("rot6d", TensorProto.FLOAT, ["B", 90, "T"])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    path = directory / "asrn.onnx"
    path.write_bytes(model.SerializeToString())
    manifest = {
        "name": "asrn",
        "file": path.name,
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "opset": 17,
        "inputs": [
            {"name": "asm", "dtype": "float32", "shape": ["B", asm_channels, "T"]},
            {"name": "static", "dtype": "float32", "shape": ["B", 243]},
        ],
        "outputs": [{"name": "rot6d", "dtype": "float32", "shape": ["B", 90, "T"]}],
    }
    (directory / "manifest.json").write_text(json.dumps(manifest, indent=2))
    return path


# -- tasks for the pool tests (run inside spawned workers) ---------------------------------------------------
class PoolState:
    def __init__(self, tag: str) -> None:
        self.tag = tag

    def info(self) -> dict[str, object]:
        return {"tag": self.tag, "pid": os.getpid()}


def init_state(tag: str) -> PoolState:
    return PoolState(tag)


def echo(state: PoolState, value: object) -> object:
    return {"tag": state.tag, "value": value, "pid": os.getpid()}


def sleep(state: PoolState, seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def crash(state: PoolState) -> None:
    os._exit(3)


class _TypedError(Exception):
    status = 422
    title = "Typed failure"
    code = "typed-failure"


def typed_error(state: PoolState) -> None:
    raise _TypedError("it says what is wrong")


def untyped_error(state: PoolState) -> None:
    raise RuntimeError("/secret/path/file.py leaked?")


# -- HTTP helpers ------------------------------------------------------------------------------------------
def api_settings(data_dir: Path, model: Path, **overrides: object) -> Settings:
    values: dict[str, object] = {
        "data_dir": data_dir,
        "model": model,
        "workers": 1,
        "express_workers": 0,  # one worker to kill or time out; the express lane has tests of its own
        "queue_size": 8,
        "api_keys": ",".join(f"{t}:{k}" for t, k in KEYS.items()),
        "sync_max_frames": SYNC_MAX_FRAMES,
        "max_upload_mb": MAX_UPLOAD_MB,
    }
    values.update(overrides)
    return Settings(**values)  # type: ignore[arg-type]


def client_for(app: FastAPI, tenant: str | None = "alice") -> httpx.AsyncClient:
    headers = {"Authorization": f"Bearer {KEYS[tenant]}"} if tenant else {}
    transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
    return httpx.AsyncClient(transport=transport, base_url="http://test", headers=headers, timeout=120)


def assert_problem(response: httpx.Response, status: int, *, slug: str | None = None) -> dict[str, object]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/problem+json"), response.headers
    body = response.json()
    assert isinstance(body, dict)
    assert body["status"] == status
    assert isinstance(body["title"], str) and body["title"]
    assert isinstance(body["detail"], str) and body["detail"]
    assert str(body["type"]).startswith("urn:s2h:problem:")
    if slug is not None:
        assert body["type"] == f"urn:s2h:problem:{slug}", body
    text = response.text
    assert "Traceback" not in text and "/work/" not in text and ".py" not in text
    return body
