"""The pipeline on registered rigs: scores off changes no rotation; both hands batched equal each alone."""

from __future__ import annotations

from pathlib import Path

import pytest

from service.rigs.register import register_rig
from tests.retarget.rigs import assert_scores_close

RIG = Path(__file__).resolve().parents[2] / "fixtures" / "rigs" / "webxr-generic-hand" / "right.glb"


@pytest.mark.skipif(not RIG.is_file(), reason="fixture rigs not present")
@pytest.mark.parametrize("mode", ["asrn", "tbs_copy", "copy"])
def test_scores_false_same_rotations_no_scores(mode: str) -> None:
    import numpy as np

    from service.inference import AsrnModel
    from service.retarget import Motion, retarget
    from service.settings import DEFAULT_MODEL

    model = AsrnModel(DEFAULT_MODEL) if mode == "asrn" else None

    record = register_rig(RIG.read_bytes(), RIG.name)
    (hand,) = record.hands.values()
    joint = next(n for n in hand.joint_names()[1:] if n is not None)
    angle = np.linspace(0.0, 1.0, 7)
    q = np.stack([np.sin(angle / 2), np.zeros(7), np.zeros(7), np.cos(angle / 2)], axis=-1)
    motion = Motion.parse(30.0, {joint: q})
    full = retarget(record, record, motion, mode=mode, model=model)
    bare = retarget(record, record, motion, mode=mode, model=model, scores=False)
    assert full.scores and not bare.scores
    assert full.rotations.keys() == bare.rotations.keys()
    for name, value in full.rotations.items():
        np.testing.assert_array_equal(value, bare.rotations[name])


TWO_HANDS = RIG.parents[1] / "quaternius-superhero-male" / "Superhero_Male_FullBody.glb"


@pytest.mark.skipif(not TWO_HANDS.is_file(), reason="fixture rigs not present")
def test_pairs_in_threads_equal_pairs_in_sequence(monkeypatch: pytest.MonkeyPatch) -> None:
    """Long clips run each hand pair's whole chain in a thread of its own; short ones run the pairs in turn
    and solve both hands' contact refinement in shared batches, where the pairs either hand involves are
    watched in both (none may close beyond the source): the same poses to 1e-4."""
    import numpy as np

    import service.retarget.pipeline as pipeline
    from service.inference import AsrnModel
    from service.retarget import Motion, retarget
    from service.settings import DEFAULT_MODEL

    record = register_rig(TWO_HANDS.read_bytes(), TWO_HANDS.name)
    assert len(record.hands) == 2
    frames = 12
    angle = np.linspace(0.0, 1.2, frames)
    q = np.stack([np.zeros(frames), np.zeros(frames), np.sin(angle / 2), np.cos(angle / 2)], axis=-1)
    joints = [n for hand in record.hands.values() for n in hand.joint_names()[1:] if n is not None]
    motion = Motion.parse(30.0, dict.fromkeys(joints, q))
    model = AsrnModel(DEFAULT_MODEL)
    monkeypatch.setattr(pipeline, "PAIR_THREADS", 1)
    sequential = retarget(record, record, motion, model=model)
    monkeypatch.setattr(pipeline, "PAIR_THREADS", 2)
    monkeypatch.setattr(pipeline, "PARALLEL_MIN_FRAMES", 1)
    threaded = retarget(record, record, motion, model=model)
    assert list(threaded.rotations) == list(sequential.rotations)
    for name, value in sequential.rotations.items():
        np.testing.assert_allclose(value, threaded.rotations[name], rtol=0.0, atol=1e-4)
    assert threaded.scores.keys() == sequential.scores.keys()
    for side, scores in sequential.scores.items():
        assert_scores_close(threaded.scores[side], scores, 1e-4)


@pytest.mark.skipif(not TWO_HANDS.is_file(), reason="fixture rigs not present")
def test_both_hands_in_one_network_call_equal_each_hand_on_its_own() -> None:
    """A short clip's two hands go through one network call (stacked on the batch axis): the raw network
    output equals what each hand gets from a call of its own (float32 rounding)."""
    import numpy as np

    from service.inference import AsrnModel
    from service.retarget import Motion, retarget
    from service.settings import DEFAULT_MODEL

    record = register_rig(TWO_HANDS.read_bytes(), TWO_HANDS.name)
    frames = 9
    half = np.linspace(0.0, 0.5, frames)
    tracks = {}
    for axis, hand in enumerate(record.hands.values()):  # a different motion per hand
        q = np.zeros((frames, 4))
        q[:, axis], q[:, 3] = np.sin(half * (axis + 1)), np.cos(half * (axis + 1))
        tracks.update({n: q for n in hand.joint_names()[1:] if n is not None})
    motion = Motion.parse(30.0, tracks)
    model = AsrnModel(DEFAULT_MODEL)
    raw = {"anatomical_clamp": False, "keep_contacts": False}
    both = retarget(record, record, motion, model=model, **raw)
    for side in ("left", "right"):
        alone = retarget(record, record, motion, model=model, hands={side: side}, **raw)
        assert alone.rotations and alone.rotations.keys() <= both.rotations.keys()
        for name, value in alone.rotations.items():
            np.testing.assert_allclose(both.rotations[name], value, rtol=0.0, atol=1e-5)
