"""ASRN mode with the shipped ONNX model (models/asrn.onnx), on random rigs and on every fixture rig."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from service.geometry.mirror import mirror_tbs
from service.geometry.tbs import local_from_tbs
from service.inference import AsrnModel
from service.retarget import Motion, retarget
from service.retarget.nodes import node_rotations
from tests.conftest import REPO
from tests.geometry.hands import random_tbs
from tests.retarget.rigs import assert_scores_close, hand_rig
from tests.retarget.test_fixture_rigs import POSES, RIGS, godot_motion, record


@cache
def model() -> AsrnModel:
    return AsrnModel(REPO / "models" / "asrn.onnx")


def _motion_on(rig, side: str, q_tbs: np.ndarray) -> Motion:
    hand = rig.hands[side]
    L = local_from_tbs(q_tbs, hand.model.R, hand.model.M)
    rot = node_rotations(rig.tree, hand.nodes, L)
    return Motion.parse(30.0, {rig.tree.names[n]: q for n, q in rot.items()})


def test_left_hands_are_served_exactly_as_mirrored_right_hands() -> None:
    """The right-hand network serves a left pair through §10.3: same scores, mirrored TBS output."""
    q = random_tbs(np.random.default_rng(4), (12,))
    src_r, _ = hand_rig(np.random.default_rng(1), "right")
    src_l, _ = hand_rig(np.random.default_rng(1), "left")
    dst_r, _ = hand_rig(np.random.default_rng(2), "right")
    dst_l, _ = hand_rig(np.random.default_rng(2), "left")
    right = retarget(src_r, dst_r, _motion_on(src_r, "right", q), mode="asrn", model=model())
    left = retarget(src_l, dst_l, _motion_on(src_l, "left", mirror_tbs(q)), mode="asrn", model=model())
    assert_scores_close(left.scores["left"], right.scores["right"], 1e-5)


def test_asrn_on_the_same_rig_keeps_the_semantics() -> None:
    rig, _ = hand_rig(np.random.default_rng(8), "right")
    q = random_tbs(np.random.default_rng(9), (16,))
    result = retarget(rig, rig, _motion_on(rig, "right", q), mode="asrn", model=model())
    assert result.scores["right"]["s_finger_offdiag"] > 0.9


@pytest.mark.parametrize("policy", ["native", "resample"])
@pytest.mark.parametrize("rel", RIGS)
def test_godot_poses_onto_every_fixture_with_asrn(rel: str, policy: str) -> None:
    poses = godot_motion("left")
    # hold each pose for two seconds: at 5 fps the jumps between unrelated poses blur over ~0.2 s
    hold = 60 if policy == "resample" else 1
    motion = Motion.parse(30.0, {n: np.repeat(q, hold, axis=0) for n, q in poses.rotations.items()})
    result = retarget(
        record("godot-xr-hand/hand_l.gltf"),
        record(rel),
        motion,
        mode="asrn",
        model=model(),
        frame_policy=policy,
    )
    assert len(result.rotations) == 15
    for q in result.rotations.values():
        assert q.shape == (motion.frames, 4)
        assert np.all(np.isfinite(q))
    (scores,) = result.scores.values()
    tbs = retarget(record("godot-xr-hand/hand_l.gltf"), record(rel), motion, mode="tbs_copy")
    (tbs_scores,) = tbs.scores.values()
    # the network must not fall far behind the baseline on any real rig
    assert scores["s_finger_offdiag"] > tbs_scores["s_finger_offdiag"] - 0.1


def test_asrn_output_never_leaves_the_limits_further_than_the_source() -> None:
    from service.geometry.metrics import limit_violations
    from service.geometry.mirror import mirror_tbs
    from service.geometry.tbs import tbs_from_local
    from service.retarget.nodes import hand_local_rotations

    src, _ = hand_rig(np.random.default_rng(21), "right")
    dst, _ = hand_rig(np.random.default_rng(22), "left")
    q_src = random_tbs(np.random.default_rng(23), (40,))
    motion = _motion_on(src, "right", q_src)
    hand = dst.hands["left"]
    index = {name: i for i, name in enumerate(dst.tree.names)}

    def violations(result) -> np.ndarray:
        rot = {index[n]: q for n, q in result.rotations.items()}
        q = tbs_from_local(hand_local_rotations(dst.tree, hand.nodes, rot, 40), hand.model.R, hand.model.M)
        return limit_violations(q)

    source = limit_violations(mirror_tbs(q_src))
    assert source.any()  # the random source itself leaves the limits somewhere ...
    clamped = violations(retarget(src, dst, motion, mode="asrn", model=model(), anatomical_clamp=True))
    assert not np.any(clamped & ~source)  # ... and the result only where the source does


@pytest.mark.parametrize(
    "rel",
    [
        "quaternius-superhero-male/Superhero_Male_FullBody.glb",
        "rocketbox-male-adult-01/Male_Adult_01.assimp.glb",
    ],
)
@pytest.mark.parametrize("pose", ["Pinch Tight", "Pinch Flat"])
def test_a_real_pinch_stays_closed_on_real_rigs(rel: str, pose: str) -> None:
    """The godot-xr Pinch poses (thumb and index tips 0.13 σ apart, skin to skin) onto full-body rigs stay
    closed by default (≤ 0.2 σ, a finger's thickness), and the response's scores say the pinch was kept."""
    from service.geometry.contact import CONTACT_PAIRS, pair_distances
    from service.retarget import rig_from_record
    from service.retarget.nodes import hand_local_rotations

    poses = json.loads(POSES.read_text())["poses"]["left"]
    motion = Motion.parse(30.0, {n: [q] for n, q in poses[pose].items()})
    pinch = CONTACT_PAIRS.index("tip:index-tip:thumb")

    def thumb_index(rec, rotations) -> float:
        rig = rig_from_record(rec)
        hand, index = rig.hands["left"], {n: i for i, n in enumerate(rig.tree.names)}
        L = hand_local_rotations(rig.tree, hand.nodes, {index[n]: q for n, q in rotations.items()}, 1)
        return float(pair_distances(hand.model.fk(L)[1])[0, pinch])

    src, dst = record("godot-xr-hand/hand_l.gltf"), record(rel)
    source = thumb_index(src, motion.rotations)
    kept = retarget(src, dst, motion, mode="asrn", model=model())
    assert 0.1 < source < 0.15
    result = thumb_index(dst, kept.rotations)
    assert result < 0.2
    (pinch_kept,) = [c for c in kept.scores["left"]["contacts"] if c["pair"] == "index-thumb"]
    assert pinch_kept["kept"] == 1.0 and pinch_kept["result"] == pytest.approx(result, abs=1e-9)
