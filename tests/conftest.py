"""Shared by every test: a clean S2H_* environment, the in-repo fixtures (fixtures/), the tiny model."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", derandomize=True, max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("dev", max_examples=300, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "fixtures"
FIXTURE_TARGETS = [
    "godot-xr-hand/hand_l.gltf",
    "godot-xr-hand/hand_r.gltf",
    "quaternius-superhero-male/Superhero_Male_FullBody.glb",
    "rocketbox-male-adult-01/Male_Adult_01.fbx",
    "rocketbox-male-adult-01/Male_Adult_01.assimp.glb",
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.fbx",
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb",
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.fbx",
    "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb",
    "webxr-generic-hand/left.glb",
    "webxr-generic-hand/right.glb",
]
"""Every fixture rig file a retarget can target, as paths under ``fixtures/rigs``."""


@pytest.fixture(scope="session")
def anyio_backend() -> str:
    return "asyncio"


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny ONNX model with the ASRN's contract (inputs, outputs, shapes), built once per session."""
    from tests.api.api_support import build_tiny_model

    return build_tiny_model(tmp_path_factory.mktemp("model"))


@pytest.fixture(autouse=True)
def clean_env(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Tests never see the developer's S2H_* variables."""
    for key in list(os.environ):
        if key.startswith("S2H_"):
            monkeypatch.delenv(key)
    yield
