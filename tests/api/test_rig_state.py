"""A rig record shows its state: the overrides in force (warnings recomputed after a PATCH) and the file's
animations."""

from __future__ import annotations

import httpx
import pytest

from service.api.schemas import Rig
from tests.conftest import FIXTURES

pytestmark = pytest.mark.anyio

LOPOLY_R = FIXTURES / "rigs" / "ultraleap-lopoly-hand" / "LoPoly_Rigged_Hand_Right.assimp.glb"
ANIMATED = FIXTURES / "examples" / "hand_l_ok_pinch.glb"


async def _register(client: httpx.AsyncClient, path: object) -> dict[str, object]:
    r = await client.post("/v1/rigs", files={"file": (path.name, path.read_bytes())})  # type: ignore[attr-defined]
    assert r.status_code in (200, 201), r.text
    return dict(r.json())


def _thumb_hints(rig: dict[str, object]) -> list[str]:
    return [w for w in rig["warnings"] if w.startswith("right hand: thumb: ")]  # type: ignore[attr-defined]


async def test_patch_shows_the_override_and_recomputes_the_warnings(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, LOPOLY_R)
    url = f"/v1/rigs/{rig['id']}"
    assert rig["hands"]["right"]["overrides"] == {}  # type: ignore[index]
    assert any("consider an override" in w for w in _thumb_hints(rig)), rig["warnings"]

    patch = {"overrides": {"right": {"thumb": {"splay_rotation_deg": 12.5}}}}
    patched = (await alice.patch(url, json=patch)).json()
    Rig.model_validate(patched)
    hand = patched["hands"]["right"]
    assert hand["annotation"] == "override"
    assert hand["overrides"] == {"thumb": {"splay_rotation_deg": 12.5}}
    hints = _thumb_hints(patched)
    assert not any("consider an override" in w for w in hints), hints
    assert any("override in force" in w and "12.5°" in w for w in hints), hints
    assert (await alice.get(url)).json() == patched

    reset = (
        await alice.patch(url, json={"overrides": {"right": {"thumb": {"splay_rotation_deg": 0}}}})
    ).json()
    assert reset["hands"]["right"]["overrides"] == {}
    assert any("consider an override" in w for w in _thumb_hints(reset)), reset["warnings"]


async def test_the_files_animations_are_listed_and_can_be_retargeted(alice: httpx.AsyncClient) -> None:
    rig = await _register(alice, ANIMATED)
    Rig.model_validate(rig)
    (anim,) = rig["animations"]  # type: ignore[misc]
    assert anim["name"] == "OkPinch" and anim["frames"] == 60 and anim["fps"] == 30.0
    assert anim["hands"] == ["left"] and "Index_Proximal_L" in anim["nodes"]
    assert anim["duration_s"] == pytest.approx(59 / 30)
    body = {
        "source_rig": rig["id"],
        "target_rig": rig["id"],
        "mode": "copy",
        "motion": {"animation": "OkPinch"},
    }
    r = await alice.post("/v1/retarget", json=body)  # found and sampled: 60 frames, over this app's 40
    assert r.status_code == 413 and r.json()["frames"] == 60, r.text
    plain = await _register(alice, FIXTURES / "rigs" / "godot-xr-hand" / "hand_r.gltf")
    assert plain["animations"] == []
