"""Retargeting with hands that lack fingers or carry a zero-length bone (the rigs of tests/rigs/test_partial):
what a target lacks is dropped with a warning, what a source lacks stays at rest, the scores count the
fingers both hands have, and a merged or virtual joint poses the rig as the scores say."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from service.geometry.hand import FINGERS
from service.geometry.skin_contact import SKIN_PAIRS
from service.retarget import Motion, retarget
from service.retarget.partial import palm_cosine_sum, present_joints, without_absent
from service.retarget.rig import rig_from_record
from service.rigs.register import RigRecord, register_rig
from tests.conftest import FIXTURES
from tests.rigs.rig_edits import move_onto, move_out
from tests.rigs.test_partial import GODOT_L, GODOT_ROOT

POSES = FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json"


@cache
def _rig(*gone: str) -> RigRecord:
    return register_rig(move_out(GODOT_L.read_bytes(), [GODOT_ROOT[f] for f in gone]), GODOT_L.name)


@cache
def _zero_thumb() -> RigRecord:
    return register_rig(
        move_onto(GODOT_L.read_bytes(), "Thumb_Metacarpal_L", "Thumb_Proximal_L"), GODOT_L.name
    )


def _pinch(rest: RigRecord) -> Motion:
    """rest → Pinch Tight → held, 5 frames, on hand_l.gltf's nodes."""
    pose = json.loads(POSES.read_text())["poses"]["left"]["Pinch Tight"]
    names = rest.nodes.names
    tracks = {}
    for node, q in pose.items():
        r = rest.nodes.rotation[names.index(node)]
        q = np.asarray(q, dtype=np.float64)
        w = np.array([0.0, 0.5, 1.0, 1.0, 1.0])[:, None]
        tracks[node] = (1 - w) * r + w * (q if q @ r >= 0 else -q)
    return Motion.parse(30.0, tracks)


def _model(mode: str):  # type: ignore[no-untyped-def]
    if mode != "asrn":
        return None
    from service.inference import AsrnModel
    from service.settings import DEFAULT_MODEL

    return AsrnModel(DEFAULT_MODEL)


def _nodes_of(rec: RigRecord, finger: str) -> set[str]:
    f = rec.hands["left"].fingers[FINGERS.index(finger)]
    return {n for n in f.joints if n is not None}


@pytest.mark.parametrize("mode", ["tbs_copy", "asrn"])
@pytest.mark.parametrize("gone", [("pinky",), ("ring", "pinky")])
def test_onto_a_hand_without_fingers_they_are_dropped_with_a_warning(
    mode: str, gone: tuple[str, ...]
) -> None:
    full, target = _rig(), _rig(*gone)
    out = retarget(full, target, _pinch(full), mode=mode, model=_model(mode))
    whole = retarget(full, full, _pinch(full), mode=mode, model=_model(mode))
    kept = set(whole.rotations) - {n for f in gone for n in _nodes_of(full, f)}
    assert set(out.rotations) == kept and len(kept) == 3 * (5 - len(gone))
    for f in gone:
        assert any(f"target's left hand has no {f}" in w for w in out.warnings), out.warnings
        assert out.scores["left"][f"s_finger_{f}"] is None
        assert all(f not in c["pair"] for c in out.scores["left"]["contacts"])
    assert out.scores["left"]["s_finger_index"] is not None
    assert 0.0 < out.scores["left"]["s_finger_offdiag"] <= 1.0
    if mode == "tbs_copy":  # per joint: the stand-in moves the palm frame a little, no more
        for name in kept:
            dot = abs(float(np.sum(out.rotations[name] * whole.rotations[name], axis=-1).min()))
            assert np.degrees(2 * np.arccos(min(dot, 1.0))) < 12.0, name


@pytest.mark.parametrize("mode", ["tbs_copy", "asrn"])
def test_from_a_hand_without_a_pinky_the_targets_pinky_stays_at_rest(mode: str) -> None:
    full, source = _rig(), _rig("pinky")
    out = retarget(source, full, _pinch(full), mode=mode, model=_model(mode))
    names = full.nodes.names
    for node in _nodes_of(full, "pinky"):
        rest = full.nodes.rotation[names.index(node)]
        got = out.rotations[node]
        np.testing.assert_allclose(np.abs(got @ rest), 1.0, atol=1e-9)
    assert any("source's left hand has no pinky: the target's pinky stays at rest" in w for w in out.warnings)
    assert out.scores["left"]["s_finger_pinky"] is None


def test_onto_a_zero_length_thumb_bone_the_merged_joint_stays_at_rest_and_the_fingertip_lands() -> None:
    full, target = _rig(), _zero_thumb()
    out = retarget(full, target, _pinch(full), mode="tbs_copy")
    assert len(out.rotations) == 15  # 14 rotated nodes + the merged metacarpal, at rest
    names = target.nodes.names
    rest = target.nodes.rotation[names.index("Thumb_Metacarpal_L")]
    np.testing.assert_allclose(np.abs(out.rotations["Thumb_Metacarpal_L"] @ rest), 1.0, atol=1e-9)
    # pose the rig's own nodes with the answer: the thumb tip lands where the scores' hand model puts it
    rig = rig_from_record(target)
    hand = rig.hands["left"]
    from service.retarget.nodes import hand_local_rotations

    index = {n: i for i, n in enumerate(names)}
    L = hand_local_rotations(rig.tree, hand.nodes, {index[n]: q for n, q in out.rotations.items()}, 5)
    pos = hand.model.fk(L)[1]
    world = _posed_world(target, out.rotations)
    tip = world[:, index["Thumb_Tip_L"]] - world[:, index["Wrist_L"]]
    np.testing.assert_allclose(tip, pos[:, 20], atol=1e-6 * target.hands["left"].hand_size)


def _posed_world(rec: RigRecord, rotations: dict[str, np.ndarray]) -> np.ndarray:
    """(T, N, 3) node world positions with ``rotations`` on the rig's nodes (rest elsewhere)."""
    from service.geometry.quat import quat_to_matrix

    tree = rec.nodes
    frames = len(next(iter(rotations.values())))
    n = len(tree.names)
    depth = [0] * n
    for i in range(n):
        p = tree.parents[i]
        while p >= 0:
            depth[i] += 1
            p = tree.parents[p]
    world = np.zeros((frames, n, 4, 4))
    for i in sorted(range(n), key=lambda k: depth[k]):
        q = rotations.get(tree.names[i])
        rot = quat_to_matrix(np.broadcast_to(tree.rotation[i], (frames, 4)) if q is None else q)
        local = np.zeros((frames, 4, 4))
        local[:, :3, :3] = rot * tree.scale[i]
        local[:, :3, 3] = tree.translation[i]
        local[:, 3, 3] = 1.0
        p = tree.parents[i]
        world[:, i] = local if p < 0 else world[:, p] @ local
    out: np.ndarray = world[:, :, :3, 3]
    return out


def test_partial_scores_helpers() -> None:
    keep = present_joints((2,))
    assert keep.sum() == 16 and not keep[8:12].any()
    rng = np.random.default_rng(0)
    a = rng.normal(size=(3, 1740))
    assert palm_cosine_sum(a, a, np.ones(20, dtype=bool)) == pytest.approx(3 * 180)
    skin = rng.uniform(size=(3, len(SKIN_PAIRS)))
    out = without_absent(skin, (2,))
    gone = [k for k, label in enumerate(SKIN_PAIRS) if "pinky" in label]
    assert np.all(np.isinf(out[:, gone])) and len(gone) == 6
    assert np.all(np.isfinite(np.delete(out, gone, axis=1)))


def test_a_virtual_joint_folds_into_its_parent_keeping_the_direction_to_the_fingertip() -> None:
    from service.geometry.quat import axis_angle_to_quat, quat_to_matrix
    from service.retarget.nodes import fold_virtual

    hand = rig_from_record(_zero_thumb()).hands["left"]
    rng = np.random.default_rng(3)
    axes = rng.normal(size=(4, 21, 3))
    L = quat_to_matrix(axis_angle_to_quat(axes / np.linalg.norm(axes, axis=-1, keepdims=True), 0.6))
    folded = fold_virtual(L, hand.nodes, hand.model.rest_offsets)
    np.testing.assert_allclose(folded[:, 19], np.broadcast_to(np.eye(3), (4, 3, 3)), atol=1e-12)
    before, after = hand.model.fk(L)[1], hand.model.fk(folded)[1]
    chord = before[:, 20] - before[:, 18]
    again = after[:, 20] - after[:, 18]
    cos = np.sum(chord * again, axis=-1) / np.linalg.norm(chord, axis=-1) / np.linalg.norm(again, axis=-1)
    np.testing.assert_allclose(cos, 1.0, atol=1e-12)
    np.testing.assert_allclose(after[:, :18], before[:, :18], atol=1e-12)
    assert fold_virtual(L, rig_from_record(_rig()).hands["left"].nodes, hand.model.rest_offsets) is L
