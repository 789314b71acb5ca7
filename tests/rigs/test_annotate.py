"""§2.2 ray-fan annotation against procedural ground truth; misses, no mesh, overrides, normals."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from models.procedural import ProceduralHand, generate_hand, sample_hands
from service.geometry.tbs import palm_normal
from service.rigs import annotate as A
from service.rigs.handfind import find_hands


def _annotate(h: ProceduralHand) -> A.HandAnnotation:
    scene = h.to_scene()
    mapping = find_hands(scene)[h.side]
    return A.annotate_hand(scene, mapping, rest_pos=h.rest_pos)


def _splay_errors(h: ProceduralHand, bend: np.ndarray) -> np.ndarray:
    t2 = h.rest_pos[[4, 8, 12, 16, 20]] - h.rest_pos[[3, 7, 11, 15, 19]]
    t2 /= np.linalg.norm(t2, axis=1, keepdims=True)
    s = np.cross(t2, bend)
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(s * h.splay_axes, axis=1), -1.0, 1.0)))


def _recovery(n: int, seed: int) -> float:
    errs = []
    for h in sample_hands(n, seed=seed):
        ann = _annotate(h)
        assert ann.mode == "mesh"
        errs.append(_splay_errors(h, ann.bend))
    return float((np.concatenate(errs) < 5.0).mean())


def test_recovers_true_splay_30_hands() -> None:
    assert _recovery(30, seed=1000) >= 0.95


def test_recovers_true_splay_200_hands() -> None:  # ~6 s: kept in the default loop
    assert _recovery(200, seed=5000) >= 0.95


@pytest.mark.parametrize("style", ["natural", "stubby", "long", "cartoon"])
def test_styles_and_orientations(style: str) -> None:
    for i, (up, pose, unit) in enumerate(
        [("y", "t", "m"), ("z", "a", "cm"), ("z", "t", "m"), ("y", "a", "cm")]
    ):
        h = generate_hand(40 + i, style=style, up=up, pose=pose, unit=unit, metacarpals=i % 2 == 1)
        ann = _annotate(h)
        assert np.median(_splay_errors(h, ann.bend)) < 3.0


def test_dorsal_sign_rule() -> None:
    for h in sample_hands(20, seed=77):
        ann = _annotate(h)
        n = palm_normal(h.rest_pos, h.side)
        for f in range(5):
            x = h.rest_pos[1 + 4 * f : 5 + 4 * f]
            t = (x[3] - x[2]) / np.linalg.norm(x[3] - x[2])
            s = np.cross(t, ann.bend[f])
            assert s @ A.dorsal_reference(h.rest_pos, n, f) > 0


def test_missing_rays_are_counted_not_fatal() -> None:
    h = generate_hand(3, side="right")
    scene = h.to_scene()
    mapping = find_hands(scene)[h.side]
    # punch a dorsal hole at the middle DIP: faces near it within a 30° wedge around the palm normal
    mesh = scene.meshes[0]
    cent = mesh.vertices[mesh.faces].mean(axis=1)
    x = h.rest_pos[1:5]
    t = (x[3] - x[2]) / np.linalg.norm(x[3] - x[2])
    n = palm_normal(h.rest_pos, h.side)
    v = cent - x[2]
    along = v @ t
    v_perp = v - along[:, None] * t
    cosang = (v_perp @ n) / (np.linalg.norm(v_perp, axis=1) + 1e-300)
    sigma = np.linalg.norm(h.rest_pos[1] - h.rest_pos[0])
    hole = (
        (np.abs(along) < 0.3 * sigma)
        & (np.linalg.norm(v_perp, axis=1) < 0.3 * sigma)
        & (cosang > np.cos(0.5))
    )
    assert hole.any()
    mesh.faces = mesh.faces[~hole]
    ann = A.annotate_hand(scene, mapping, rest_pos=h.rest_pos)
    d = ann.fingers[0]
    assert d.mode in ("mesh", "skeleton")
    if d.mode == "mesh":
        assert d.hit_ratio is not None and d.hit_ratio < 1.0
        assert any("rays hit" in w for w in ann.warnings)


def test_no_mesh_uses_skeleton_rule() -> None:
    h = generate_hand(6)
    scene = h.to_scene()
    scene.meshes = []
    mapping = find_hands(scene)[h.side]
    ann = A.annotate_hand(scene, mapping, rest_pos=h.rest_pos)
    assert ann.mode == "skeleton"
    assert len(ann.warnings) == 5
    n = palm_normal(h.rest_pos, h.side)
    for f in range(4):  # long fingers: b ⊥ palm normal-ish, s dorsal
        x = h.rest_pos[1 + 4 * f : 5 + 4 * f]
        t = (x[3] - x[2]) / np.linalg.norm(x[3] - x[2])
        assert np.cross(t, ann.bend[f]) @ n > 0
    # the skeleton rule is close to the truth on these hands (small roll tilts)
    assert np.median(_splay_errors(h, ann.bend)[:4]) < 12.0


def test_splay_rotation_override() -> None:
    t = np.array([1.0, 0.0, 0.0])
    b = np.array([0.0, 0.0, -1.0])
    r = A.splay_rotation(b, t, 90.0)
    np.testing.assert_allclose(r, np.cross(t, b), atol=1e-12)  # b → s
    np.testing.assert_allclose(A.splay_rotation(b, t, 0.0), b, atol=1e-12)


def test_smooth_normals_of_a_sphere_are_radial() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3)
    n = A.smooth_vertex_normals(np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int64))
    radial = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    assert np.min(np.sum(n * radial, axis=1)) > 0.999


def test_mesh_tips_are_found_on_the_skin() -> None:
    for curl, tol, apex in ((0.0, 1e-6, False), (1.0, 0.1, False), (1.0, 0.05, True)):
        h = generate_hand(12, tips=False, curl=curl)
        scene = h.to_scene()
        mapping = find_hands(scene)[h.side]
        soup = A.SkinSoup.from_meshes(scene.meshes)
        per, hand = A.finger_meshes(scene, mapping, soup)
        tips, src = A.synthesise_tips(scene, mapping, per, hand, soup if apex else None)
        assert src == ["mesh"] * 5
        sigma = np.linalg.norm(h.rest_pos[1] - h.rest_pos[0])
        err = np.linalg.norm(tips - h.rest_pos[[4, 8, 12, 16, 20]], axis=1)
        assert np.all(err < tol * sigma), err / sigma
    scene.meshes = []
    _tips, src = A.synthesise_tips(scene, mapping, [None] * 5, None)
    assert src == ["extrapolated"] * 5


def test_engine_reported() -> None:
    ann = _annotate(generate_hand(1))
    assert ann.engine == ("embree" if A.HAS_EMBREE else "numpy")


def test_numpy_caster_matches_embree(monkeypatch: pytest.MonkeyPatch) -> None:
    """The no-Embree fallback gives the same annotation (to the 1° ray resolution)."""
    hands = list(sample_hands(6, seed=300))
    ref = [_annotate(h).bend for h in hands]
    monkeypatch.setattr(A, "HAS_EMBREE", False)
    for h, b in zip(hands, ref, strict=True):
        ann = _annotate(h)
        assert ann.engine == "numpy"
        cos = np.sum(ann.bend * b, axis=1)
        assert np.all(cos > np.cos(np.radians(1.5)))


def test_near_circular_sections_hard_cases() -> None:
    """Every section 1.05-1.15 wide/thick (§11.2 hard cases): still mostly right, worst for thumbs."""
    errs = []
    for h in sample_hands(20, seed=9000, hard_case_rate=1.0):
        errs.append(_splay_errors(h, _annotate(h).bend))
    e = np.array(errs)
    assert (e[:, :4] < 5.0).mean() >= 0.9
    assert (e < 5.0).mean() >= 0.85
