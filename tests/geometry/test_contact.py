"""Contact distances, sets and precision/recall."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from service.geometry.asm import hand_size
from service.geometry.contact import (
    CONTACT_PAIRS,
    N_CONTACT_PAIRS,
    contact_distances,
    contact_scores,
    contact_set,
    pair_distances,
    point_segment_distance,
    posed_pair_distances,
)
from service.geometry.hand import FINGERS
from service.geometry.kinematics import pose_from_angles

from .hands import random_model, random_pose, random_rotation, seeds


def test_pair_labels() -> None:
    assert N_CONTACT_PAIRS == 115 == len(set(CONTACT_PAIRS))
    assert CONTACT_PAIRS[0] == "tip:middle-tip:ring"
    assert "tip:thumb-phalanx:index3" in CONTACT_PAIRS
    assert not any(p.startswith("tip:index-phalanx:index") for p in CONTACT_PAIRS)


def test_point_segment_distance() -> None:
    a, b = np.zeros(3), np.array([2.0, 0.0, 0.0])
    pts = np.array([[1.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [3.0, 0.0, 4.0]])
    np.testing.assert_allclose(point_segment_distance(pts, a, b), [1.0, 1.0, np.sqrt(17.0)])
    assert point_segment_distance(pts[0], a, a) == pytest.approx(np.sqrt(2.0))


@given(seeds)
def test_distances_invariant_to_rigid_motion_and_scale(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng)
    _, p = model.fk(random_pose(rng, model, (3,)))
    w = random_rotation(rng)
    q = rng.uniform(0.1, 10.0) * p @ w.T + rng.normal(size=3)
    np.testing.assert_allclose(pair_distances(q), pair_distances(p), rtol=1e-9)
    d = contact_distances(p)
    assert (
        d.tip_tip.shape == (3, 5, 5) and d.tip_phalanx.shape == (3, 5, 15) and d.tip_palm.shape == (3, 5, 9)
    )
    assert np.all(np.isinf(d.tip_tip[:, range(5), range(5)]))
    assert np.all(np.isinf(d.tip_phalanx[:, 0, :3]))


@given(seeds)
def test_pair_distances_are_the_contact_distances_by_pair(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng)
    _, p = model.fk(random_pose(rng, model, (2, 3)))
    p[0, 0, 20] = p[0, 0, 16]  # a touching pair: distance 0
    d = contact_distances(p, 1.3)
    by_pair = {
        **{f"tip:{FINGERS[i]}-tip:{FINGERS[j]}": d.tip_tip[..., i, j] for i in range(5) for j in range(5)},
        **{
            f"tip:{FINGERS[f]}-phalanx:{FINGERS[s // 3]}{s % 3 + 1}": d.tip_phalanx[..., f, s]
            for f in range(5)
            for s in range(15)
        },
        **{f"tip:{FINGERS[f]}-anchor:{n}": d.tip_palm[..., f, n] for f in range(5) for n in range(9)},
    }
    flat = pair_distances(p, 1.3)
    assert flat.shape == (2, 3, 115) and flat[0, 0, CONTACT_PAIRS.index("tip:index-tip:thumb")] == 0.0
    np.testing.assert_allclose(flat, np.stack([by_pair[name] for name in CONTACT_PAIRS], axis=-1), atol=1e-12)
    np.testing.assert_allclose(
        pair_distances(p) * hand_size(p)[..., None], flat * 1.3, atol=1e-12
    )  # σ per frame


def test_pinch_contact_and_scores() -> None:
    model = random_model(np.random.default_rng(3))
    _, p = model.fk(np.broadcast_to(np.eye(3), (2, 21, 3, 3)))
    pinch = p.copy()
    pinch[1, 20] = pinch[1, 16]  # thumb tip on the index tip in frame 1
    s = contact_set(pinch)
    assert s.shape == (2, 115)
    idx = CONTACT_PAIRS.index("tip:index-tip:thumb")
    assert s[1, idx] and not s[0, idx]
    assert s[
        1, CONTACT_PAIRS.index("tip:thumb-phalanx:index3")
    ]  # the tip is also on the index's last phalanx
    assert contact_scores(pinch, pinch) == (1.0, 1.0)
    assert contact_scores(p, p) == (1.0, 1.0)  # no contacts at all
    assert contact_scores(p, pinch) == (0.0, 1.0)  # the target invents a contact
    assert contact_scores(pinch, p) == (1.0, 0.0)  # the target loses it
    assert contact_set(pinch, threshold=1e9).all()


def test_pair_distances_match_a_loop_over_the_labels() -> None:
    """Every labelled pair, recomputed from its label with plain numpy (an independent reference)."""
    from service.geometry.asm import palm_anchors
    from service.geometry.hand import FINGER_JOINTS, FINGERS

    model = random_model(np.random.default_rng(11))
    _, p = model.fk(random_pose(np.random.default_rng(12), model, (1,)))
    p = p[0]
    sigma = float(np.linalg.norm(p[1] - p[0]))
    anchors = palm_anchors(p)
    tip = {f: p[FINGER_JOINTS[i, 3]] for i, f in enumerate(FINGERS)}
    expected = []
    for label in CONTACT_PAIRS:
        first, second = label.split("-", 1)
        a = tip[first.removeprefix("tip:")]
        kind, what = second.split(":")
        if kind == "tip":
            expected.append(np.linalg.norm(a - tip[what]))
        elif kind == "anchor":
            expected.append(np.linalg.norm(a - anchors[int(what)]))
        else:  # phalanx <finger><j>: the segment from joint j - 1 to joint j of that finger
            f, j = FINGERS.index(what[:-1]), int(what[-1])
            expected.append(point_segment_distance(a, p[FINGER_JOINTS[f, j - 1]], p[FINGER_JOINTS[f, j]]))
    np.testing.assert_allclose(pair_distances(p), np.array(expected) / sigma, rtol=1e-12)


@given(seeds)
def test_posed_pair_distances_are_those_of_the_pose(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng, "left" if seed % 2 else "right")
    ang = rng.uniform(-0.6, 1.2, (4, 5, 3, 3))
    _, _, p = pose_from_angles(model, ang)
    np.testing.assert_allclose(posed_pair_distances(model, ang), pair_distances(p, model.sigma), atol=1e-12)


def test_the_kernels_refuse_arrays_of_another_layout() -> None:
    """An array argument of the wrong dtype or not C-contiguous never reaches the C kernel (it would read
    its memory wrongly): TypeError before the call."""
    from service.geometry import native

    pos, sigma = np.zeros((2, 21, 3)), np.ones(2)
    tip = np.array([20, 16, 12, 8], dtype=np.int64)
    assert native.pair_distances(pos, sigma, tip, tip, tip).shape == (2, 4)
    for bad in (tip.astype(np.int32), tip[::2], tip.astype(np.float64)):
        with pytest.raises(TypeError, match="C-contiguous int64"):
            native.pair_distances(pos, sigma, bad, bad, bad)
