import dataclasses

import numpy as np
import pytest

from service.geometry import metrics
from service.geometry.asm import asm
from service.geometry.contact import pair_distances
from service.geometry.hand import ROTATED
from service.geometry.skin_contact import SKIN_CONTACT_THRESHOLD, skin_contact_report, skin_distances
from service.retarget import Motion, RetargetInputError, retarget
from service.retarget.nodes import hand_local_rotations, node_rotations
from service.retarget.pipeline import hand_pairs
from tests.geometry.hands import random_pose
from tests.retarget.rigs import hand_rig


def _motion(seed: int, side: str = "right", frames: int = 6) -> tuple:
    rng = np.random.default_rng(seed)
    rig, _ = hand_rig(rng, side, metacarpals=True)
    hand = rig.hands[side]
    L = random_pose(rng, hand.model, (frames,))
    rot = node_rotations(rig.tree, hand.nodes, L)
    motion = Motion.parse(30.0, {rig.tree.names[n]: q for n, q in rot.items()})
    return rig, motion


@pytest.mark.parametrize("mode", ["copy", "tbs_copy"])
def test_retarget_onto_the_same_rig_is_the_identity(mode: str) -> None:
    rig, motion = _motion(1)
    result = retarget(rig, rig, motion, mode=mode)
    assert result.frames == 6 and result.fps == 30.0
    assert sorted(result.rotations) == sorted(motion.rotations)
    for name, q in motion.rotations.items():
        dots = np.abs(np.sum(result.rotations[name] * q, axis=-1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-9)
    scores = result.scores["right"]
    assert scores["s_finger"] == pytest.approx(0.95)
    assert scores["s_finger_offdiag"] == pytest.approx(1.0)
    assert scores["s_palm"] == pytest.approx(1.0)
    assert scores["contact_precision"] == scores["contact_recall"] == 1.0


@pytest.mark.parametrize("mode", ["copy", "tbs_copy"])
def test_mirrored_rig_gets_the_mirrored_motion(mode: str) -> None:
    right, motion = _motion(5, "right")
    left, _ = hand_rig(np.random.default_rng(5), "left", metacarpals=True)
    result = retarget(right, left, motion, mode=mode)
    assert list(result.scores) == ["left"]
    assert result.scores["left"]["s_finger_offdiag"] == pytest.approx(1.0, abs=1e-9)
    assert any("mirrored" in w for w in result.warnings)


def test_other_proportions_lose_some_semantics_under_copy() -> None:
    src, motion = _motion(2)
    dst, _ = hand_rig(np.random.default_rng(99), "right")
    result = retarget(src, dst, motion, mode="tbs_copy")
    assert len(result.rotations) == len(ROTATED)
    assert 0.5 < result.scores["right"]["s_finger_offdiag"] < 1.0


def test_the_scores_are_the_metrics_of_the_two_hands_poses() -> None:
    src, motion = _motion(2, frames=300)  # longer than one block of the scores' sums
    dst, _ = hand_rig(np.random.default_rng(99), "right")
    result = retarget(src, dst, motion, mode="tbs_copy")

    def posed(rig, rotations: dict) -> tuple:
        hand, index = rig.hands["right"], {name: i for i, name in enumerate(rig.tree.names)}
        nodes = {index[name]: np.asarray(q) for name, q in rotations.items()}
        G, p = hand.model.fk(hand_local_rotations(rig.tree, hand.nodes, nodes, 300))
        return (*asm(G, p, hand.model.M), p)

    (fa, pa, posa), (fb, pb, posb) = posed(src, motion.rotations), posed(dst, result.rotations)
    scores, (code, offdiag) = result.scores["right"], metrics.s_finger(fa, fb)
    assert scores["s_finger"] == pytest.approx(code, abs=1e-12)
    assert scores["s_finger_offdiag"] == pytest.approx(offdiag, abs=1e-12)
    assert scores["s_palm"] == pytest.approx(metrics.s_palm(pa, pb), abs=1e-12)
    index_rows = metrics.cosine_similarity(fa, fb)[:, 12:16]  # the index finger's 4 joints (k = 12..15)
    assert scores["s_finger_index"] == pytest.approx(
        index_rows.sum() / (300 * 4 * 19), abs=1e-12
    )  # diagonal: 0
    skin = skin_contact_report(skin_distances(pair_distances(posa)), skin_distances(pair_distances(posb)))
    assert (scores["contact_precision"], scores["contact_recall"]) == (skin.precision, skin.recall)
    assert scores["contact_f1"] == skin.f1 and scores["contact_threshold"] == SKIN_CONTACT_THRESHOLD
    assert scores["contacts"] == [pytest.approx(dataclasses.asdict(c), abs=1e-12) for c in skin.contacts]


def test_bad_requests_name_the_problem() -> None:
    rig, motion = _motion(3)
    with pytest.raises(RetargetInputError, match="'nope'"):
        retarget(rig, rig, Motion.parse(30.0, {"nope": [[0, 0, 0, 1]]}), mode="copy")
    with pytest.raises(RetargetInputError, match="mode"):
        retarget(rig, rig, motion, mode="magic")  # type: ignore[arg-type]
    with pytest.raises(RetargetInputError, match="no left hand"):
        retarget(rig, rig, motion, mode="copy", hands={"left": "right"})
    with pytest.raises(ValueError, match="needs the ASRN model"):  # the worker task answers 503 before
        retarget(rig, rig, motion, mode="asrn", model=None)


@pytest.mark.parametrize(
    ("fps", "rotations", "match"),
    [
        (0.0, {"a": [[0, 0, 0, 1]]}, "fps"),
        (float("nan"), {"a": [[0, 0, 0, 1]]}, "fps"),
        (30.0, {"a": [[0, 0, 1]]}, r"shape \(T, 4\)"),
        (30.0, {"a": [[0, 0, 0, 1]], "b": [[0, 0, 0, 1], [0, 0, 0, 1]]}, "same number of frames"),
        (30.0, {"a": [[0, 0, float("inf"), 1]]}, "NaN or infinite"),
        (30.0, {"a": [[0, 0, 0, 0]]}, "zero-length"),
        (30.0, {"a": "xyzw"}, "numeric"),
        (30.0, {"a": [[0, 0, 0, 1]], "b": [[0, 0, 0, 0]]}, r"rotations\['b'\] contains zero-length"),
    ],
)
def test_motion_validation(fps: float, rotations: dict, match: str) -> None:
    with pytest.raises(RetargetInputError, match=match):
        Motion.parse(fps, rotations)


def test_motion_parse_normalises_every_track() -> None:
    rng = np.random.default_rng(5)
    tracks = {name: rng.normal(size=(7, 4)) * 3.0 for name in ("a", "b", "c")}
    motion = Motion.parse(24, {**tracks, "b": tracks["b"].tolist()})
    assert motion.fps == 24.0 and motion.frames == 7 and list(motion.rotations) == ["a", "b", "c"]
    for name, q in tracks.items():
        np.testing.assert_allclose(motion.rotations[name], q / np.linalg.norm(q, axis=1)[:, None], rtol=1e-15)
    assert Motion.parse(30.0, {}).rotations == {}


def test_default_hand_pairs() -> None:
    right, _ = hand_rig(np.random.default_rng(0), "right")
    left, _ = hand_rig(np.random.default_rng(0), "left")
    assert hand_pairs(right, right, None) == [("right", "right")]
    assert hand_pairs(right, left, None) == [("right", "left")]
    assert hand_pairs(right, left, {"right": "left"}) == [("right", "left")]
