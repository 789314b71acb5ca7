"""Hinge (bend) axis estimates and the choice among them (service.rigs.hinges) against known hinges.

Measured figures: bench/hinges.py (``make bench-hinges``), docs/rigs.md "Hinge axes".
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from models.procedural import ProceduralHand, generate_hand, sample_hands
from service.geometry.tbs import palm_normal
from service.rigs import annotate as A
from service.rigs import hinges as H
from service.rigs.handfind import find_hands
from service.rigs.register import FingerRecord, RigRecord, register_scene
from tests.rigs.hinge_rigs import fitted_hinges, flex_clip, godot_pose_scene, hinge_oriented

GODOT_LONG_BOUND_DEG = 4.0  # measured: 2.8° at most (mean 1.9°) over the 8 long fingers of the two hands


def _err(est: np.ndarray, truth: np.ndarray, t: np.ndarray) -> float:
    a = est - (est @ t) * t
    b = truth - (truth @ t) * t
    return H.angle_deg(a, b)


def _errors(rest_pos: np.ndarray, bend: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.array([_err(bend[f], truth[f], H.dip_twist(rest_pos, f)) for f in range(5)])


def _annotate(h: ProceduralHand, scene: object | None = None, **kw: object) -> A.HandAnnotation:
    scene = h.to_scene() if scene is None else scene
    mapping = find_hands(scene)[h.side]
    return A.annotate_hand(scene, mapping, rest_pos=h.rest_pos, **kw)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------------- procedural
def test_bone_oriented_procedural_within_2_degrees() -> None:
    """Random roll about the bone (``generate_hand``'s "bone" orientation): the joint axes say nothing about
    the hinge, are not used, and the choice (the mesh, here on ordinary sections) is within 2°."""
    for h in sample_hands(12, seed=300, joint_orient="bone", hard_case_rate=0.0):
        ann = _annotate(h)
        errs = _errors(h.rest_pos, ann.bend, h.bend_axes)
        assert errs.max() < 2.0, (h.seed, errs)
        for ch in ann.hinges:
            assert not ch.source.startswith("orientation")
            assert ch.estimates["orientation"].confidence < H.MIN_CONFIDENCE


@pytest.mark.parametrize("tips", [True, False])
def test_hinge_oriented_procedural_uses_the_orientation(tips: bool) -> None:
    """Joints rolled onto the hinge (x or z, either sign): the orientation is chosen and within 2° of the
    truth, also on near-circular sections where the mesh alone can be far off."""
    mesh_worst = 0.0
    for i in range(10):
        h = hinge_oriented(
            generate_hand(400 + i, joint_orient="bone", hard_case_rate=1.0, tips=tips), 400 + i
        )
        scene = h.to_scene()
        ann = _annotate(h, scene)
        errs = _errors(h.rest_pos, ann.bend, h.bend_axes)
        assert errs[:4].max() < 2.0, (i, errs)
        assert all(ch.source.startswith("orientation") for ch in ann.hinges[:4])
        base = np.array([(c.estimates.get("mesh") or c.estimates["skeleton"]).axis for c in ann.hinges])
        mesh_errs = _errors(h.rest_pos, base, h.bend_axes)
        assert errs.mean() <= mesh_errs.mean() + 0.1
        mesh_worst = max(mesh_worst, float(mesh_errs.max()))
    assert mesh_worst > 2.0  # the case is a real one: the mesh alone misses somewhere


@pytest.mark.parametrize("orient", ["identity", "bone"])
def test_nothing_worse_without_usable_orientation(orient: str) -> None:
    """World-aligned (or randomly rolled) joints: the choice is never worse than the mesh estimate."""
    for h in sample_hands(16, seed=600, joint_orient=orient, hard_case_rate=0.3):
        scene = h.to_scene()
        ann = _annotate(h, scene)
        errs = _errors(h.rest_pos, ann.bend, h.bend_axes)
        base = np.array([(c.estimates.get("mesh") or c.estimates["skeleton"]).axis for c in ann.hinges])
        mesh = _errors(h.rest_pos, base, h.bend_axes)
        assert np.all(errs <= mesh + 0.2), (h.seed, errs, mesh)
        assert errs.mean() <= mesh.mean() + 1e-9
        if orient == "identity":
            assert all(c.estimates["orientation"].axis is None for c in ann.hinges)


def test_world_aligned_joints_are_not_an_orientation() -> None:
    """Straight T-posed fingers along world x with identity rest rotations: world z looks like a hinge
    axis ⊥ every bone, but one rest rotation for all joints is no orientation."""
    h = generate_hand(8, curl=0.0, splay=0.0, wrist_jitter_deg=0.0, joint_orient="identity")
    ann = _annotate(h)
    for c in ann.hinges:
        assert c.estimates["orientation"].axis is None
        assert "not oriented" in c.estimates["orientation"].detail["reason"]


def test_without_rig_evidence_only_rest_pose_estimates_count() -> None:
    h = hinge_oriented(generate_hand(21, joint_orient="bone"), 21)
    scene = h.to_scene()
    mapping = find_hands(scene)[h.side]
    per, hand = A.finger_meshes(scene, mapping, A.SkinSoup.from_meshes(scene.meshes))
    n = palm_normal(h.rest_pos, h.side)
    ref = A.annotate_positions(h.rest_pos, n, per, hand_mesh=hand)
    ann = A.annotate_hand(scene, mapping, rest_pos=h.rest_pos, rig_hinges=False)
    np.testing.assert_array_equal(ann.bend, ref.bend)
    with_rig = A.annotate_hand(scene, mapping, rest_pos=h.rest_pos)
    assert [c.source for c in with_rig.hinges[:4]] != [c.source for c in ann.hinges[:4]]


def test_inconsistent_sign_is_not_used() -> None:
    """One long finger authored with the opposite local sign: no single convention, the mesh is kept."""
    h = hinge_oriented(generate_hand(33, joint_orient="bone", side="right"), 33)
    jw = h.joint_world.copy()
    for j in range(3):  # ring finger: flip its hinge axis (x and z) about the bone
        k = int(h.hand_joint[5 + j])
        jw[k, :3, 0] *= -1
        jw[k, :3, 2] *= -1
    h = replace(h, joint_world=jw)
    ann = _annotate(h)
    for c in ann.hinges:
        assert c.estimates["orientation"].confidence == 0.0
        assert not c.source.startswith("orientation")
    assert "sign" in ann.hinges[0].estimates["orientation"].detail["reason"]


def test_animation_estimate_is_chosen_and_exact() -> None:
    for i in range(6):
        h = generate_hand(700 + i)
        scene = h.to_scene()
        scene.animations = {"flex": flex_clip(h, scene, 700 + i)}
        ann = _annotate(h, scene)
        errs = _errors(h.rest_pos, ann.bend, h.bend_axes)
        assert errs.max() < 1.0, errs
        assert all(c.source.startswith("animation") for c in ann.hinges)
        for c in ann.hinges:
            assert c.estimates["animation"].detail["share"] > 0.95


def test_noisy_or_offset_animation_is_not_used() -> None:
    h = generate_hand(710)
    scene = h.to_scene()
    scene.animations = {"noise": flex_clip(h, scene, 710, noise_deg=120.0)}
    ann = _annotate(h, scene)
    assert not any(c.source.startswith("animation") for c in ann.hinges)
    # a constant offset (every key the same non-rest rotation) is not a hinge
    clip = flex_clip(h, scene, 711)
    for tr in clip.rotations.values():
        tr.values[:] = tr.values[len(tr.values) // 2]
    scene.animations = {"held": clip}
    ann = _annotate(h, scene)
    assert not any(c.source.startswith("animation") for c in ann.hinges)
    assert all(c.estimates["animation"].confidence == 0.0 for c in ann.hinges)


def test_curl_plane_estimate() -> None:
    curled = generate_hand(5, curl=1.5)
    straight = generate_hand(5, curl=0.0)
    n = palm_normal(curled.rest_pos, curled.side)
    refs = np.array([A.dorsal_reference(curled.rest_pos, n, f) for f in range(5)])
    est = H.curl_estimates(curled.rest_pos, refs)
    for f, e in enumerate(est):
        assert e.axis is not None
        if e.confidence > 0:
            assert _err(e.axis, curled.bend_axes[f], H.dip_twist(curled.rest_pos, f)) < 1e-6
    n = palm_normal(straight.rest_pos, straight.side)
    refs = np.array([A.dorsal_reference(straight.rest_pos, n, f) for f in range(5)])
    assert all(e.confidence == 0.0 for e in H.curl_estimates(straight.rest_pos, refs))


def test_principal_axis() -> None:
    rng = np.random.default_rng(0)
    axis = np.array([0.0, 0.6, 0.8])
    v = axis * rng.uniform(0.2, 1.5, size=(50, 1)) + rng.normal(scale=0.01, size=(50, 3))
    got, share, n = H.principal_axis(v)
    assert got is not None and n == 50 and share > 0.99
    assert H.angle_deg(got, axis) < 1.0
    got2, _s, _n = H.principal_axis(-v)
    assert got2 is not None and H.angle_deg(got2, -axis) < 1.0  # signed like most of the rotations
    assert H.principal_axis(np.zeros((5, 3)))[0] is None


# ---------------------------------------------------------------------------------------------- godot
def _godot(side: str) -> tuple[np.ndarray, A.HandAnnotation, np.ndarray, np.ndarray]:
    scene, mapping = godot_pose_scene(side)
    truth = fitted_hinges(scene, mapping)
    plain = replace(scene, animations={})  # the file has no animation: the poses are only the truth
    soup = A.SkinSoup.from_meshes(plain.meshes)
    per, hand = A.finger_meshes(plain, mapping, soup)
    tips, _ = A.synthesise_tips(plain, mapping, per, hand, soup)
    rest_pos = mapping.positions(plain.world_rest[:, :3, 3], tips)
    ann = A.annotate_hand(plain, mapping, rest_pos=rest_pos, soup=soup)
    mesh = np.array([c.estimates["mesh"].axis for c in ann.hinges])  # today's §2.2 answer
    return rest_pos, ann, mesh, truth


@pytest.mark.parametrize("side", ["left", "right"])
def test_godot_long_fingers_follow_the_authored_hinges(side: str) -> None:
    rest_pos, ann, mesh, truth = _godot(side)
    errs = _errors(rest_pos, ann.bend, truth)
    mesh_errs = _errors(rest_pos, mesh, truth)
    assert errs[:4].max() < GODOT_LONG_BOUND_DEG, errs
    assert errs[:4].mean() < mesh_errs[:4].mean() - 5.0  # measured 1.9° against 11.0°
    assert errs[:4].max() < mesh_errs[:4].max()
    assert all(c.source.startswith("orientation") for c in ann.hinges[:4])
    # the thumb: neither its joint axes nor the mesh find the posed hinge (~42°); the mesh answer stays
    assert ann.hinges[4].source == "mesh"
    assert errs[4] <= mesh_errs[4] + 1e-9


@pytest.mark.parametrize("side", ["left", "right"])
def test_godot_animation_estimate_cross_validated(side: str) -> None:
    """Fitted on the odd poses, scored against the hinges of the even ones."""
    scene, mapping = godot_pose_scene(side)
    names = list(scene.animations)
    even = [a for a in names if int(a[:2]) % 2 == 0]
    odd = replace(scene, animations={a: scene.animations[a] for a in names if int(a[:2]) % 2 == 1})
    truth = fitted_hinges(scene, mapping, even)
    ann = A.annotate_hand(odd, mapping)
    rest_pos = mapping.positions(scene.world_rest[:, :3, 3])
    errs = _errors(rest_pos, ann.bend, truth)
    assert errs[:4].max() < 1.5 and errs[4] < 6.0, errs  # measured: 1.1° and 3.7°
    assert all(c.source.startswith("animation") for c in ann.hinges)


# ---------------------------------------------------------------------------------------------- record
def test_provenance_is_recorded_and_old_records_read() -> None:
    h = hinge_oriented(generate_hand(50, joint_orient="bone"), 50)
    scene = h.to_scene()
    mapping = find_hands(scene)[h.side]
    ann = A.annotate_hand(scene, mapping, rest_pos=h.rest_pos)
    d = ann.fingers[0].to_dict()
    assert d["source"].startswith("orientation")
    assert set(d["hinges"]) >= {"mesh", "orientation", "curl"}
    assert d["hinges"]["orientation"]["local_axis"][1] in "xz"
    json.dumps(d, allow_nan=False)
    # a stored record written before the estimates existed (no "source"/"hinges") still reads
    rec = register_scene(scene).to_json()
    for hand in rec["hands"].values():
        for finger in hand["fingers"]:
            finger["annotation"].pop("source", None)
            finger["annotation"].pop("hinges", None)
    back = RigRecord.from_json(json.loads(json.dumps(rec)))
    f0: FingerRecord = back.hands[h.side].fingers[0]
    assert f0.annotation.get("source") is None and f0.annotation["mode"] in ("mesh", "skeleton")
