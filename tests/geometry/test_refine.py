"""The contact refinement (service.geometry.refine) and the pair-distance gradients it stands on."""

from __future__ import annotations

import numpy as np
import pytest

from service.geometry.contact import CONTACT_PAIRS, CONTACT_THRESHOLD, pair_distances, pair_gradients
from service.geometry.hand import FINGER_ROOTS, WRIST
from service.geometry.kinematics import hands_of, pose_from_angles
from service.geometry.metrics import PLAUSIBLE_LIMITS, euler_to_tbs, limit_angles, limit_bounds
from service.geometry.refine import (
    ContactRefinement,
    HandToConstrain,
    best_starts,
    constrain_hands,
    constrain_tbs,
    refine_contacts,
    refine_hands,
    smooth_corrections,
)
from service.geometry.tbs import local_from_tbs
from tests.geometry.hands import random_model

PINCH = [
    CONTACT_PAIRS.index(n)
    for n in ("tip:index-tip:thumb", "tip:thumb-phalanx:index3", "tip:index-phalanx:thumb3")
]
BOUNDS = limit_bounds(PLAUSIBLE_LIMITS)
TIGHT = ContactRefinement(near=0.1, near_thumb=0.25, iterations=16)  # only the pairs nearly touching


def positions(model, ang: np.ndarray) -> np.ndarray:
    return model.fk(local_from_tbs(euler_to_tbs(ang[..., 0], ang[..., 1], ang[..., 2]), model.R, model.M))[1]


def open_pose(frames: int) -> np.ndarray:
    """(frames, 5, 3, 3) Euler angles: fingers a little bent and spread, thumb swung across, no contact."""
    ang = np.zeros((frames, 5, 3, 3))
    ang[..., 1] = 0.3
    ang[:, :4, 0, 2] = [0.0, -0.15, -0.3, 0.15]
    ang[:, 4, 0, 2], ang[:, 4, :, 1] = 0.6, 0.4
    return ang


def pinch_on(model) -> np.ndarray:
    """A thumb–index tip pinch on ``model`` (the refinement solving for a made-up target): (3, 5, 3, 3)."""
    ang = open_pose(3)
    want = pair_distances(positions(model, ang), model.sigma)
    want[:, PINCH] = 0.0
    return refine_contacts(
        model, ang, want, BOUNDS, ContactRefinement(iterations=30, near=0.1, near_thumb=0.1, prior=1e-3)
    )


def test_pair_gradients_match_finite_differences() -> None:
    rng = np.random.default_rng(0)
    p = rng.normal(size=(4, 21, 3))
    d, joints, grad = pair_gradients(p, 1.7)
    np.testing.assert_allclose(d, pair_distances(p, 1.7), rtol=1e-12)
    for h in set(range(21)) - {WRIST, *FINGER_ROOTS}:  # the joints finger rotations move
        for x in range(3):
            q = p.copy()
            q[:, h, x] += 1e-6
            numeric = (pair_distances(q, 1.7) - d) / 1e-6
            analytic = sum(np.where(joints[:, s] == h, grad[..., s, x], 0.0) for s in range(3))
            np.testing.assert_allclose(analytic, numeric, atol=1e-4)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_pinch_stays_closed_on_a_hand_of_other_proportions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    source, target = random_model(rng), random_model(rng)
    pinch = pinch_on(source)
    d_src = pair_distances(positions(source, pinch), source.sigma)
    assert np.all(d_src[:, PINCH[0]] < CONTACT_THRESHOLD / 2)
    copied = pair_distances(positions(target, pinch), target.sigma)[:, PINCH[0]]
    assert np.all(copied > CONTACT_THRESHOLD)  # the same angles open the pinch on the other hand ...
    refined = refine_contacts(target, pinch, d_src, BOUNDS, TIGHT)
    kept = pair_distances(positions(target, refined), target.sigma)[:, PINCH[0]]
    assert np.all(kept < CONTACT_THRESHOLD / 2)  # ... the refinement closes it
    low, high = BOUNDS
    assert np.all(refined >= low - 1e-12) and np.all(refined <= high + 1e-12)


def test_a_batch_of_two_hands_poses_each_frame_on_its_own_hand() -> None:
    rng = np.random.default_rng(5)
    a, b = random_model(rng), random_model(rng)
    ang = rng.normal(0.0, 0.3, (4, 5, 3, 3))
    which = np.array([0, 1, 1, 0])
    mixed = pose_from_angles(hands_of([a, b], which), ang)
    for i, model in enumerate((a, b)):
        alone = pose_from_angles(model, ang[which == i])
        for x, y in zip(mixed, alone, strict=True):
            np.testing.assert_allclose(x[which == i], y, rtol=0.0, atol=1e-12)
    assert hands_of([a, b], np.array([1, 1])) is b


def test_two_hands_solved_in_one_batch_keep_their_pinches_as_when_solved_apart() -> None:
    rng = np.random.default_rng(6)
    source, left, right = random_model(rng), random_model(rng), random_model(rng)
    pinch = pinch_on(source)
    d_src = pair_distances(positions(source, pinch), source.sigma)
    together = refine_hands([(left, pinch, d_src, BOUNDS), (right, pinch, d_src, BOUNDS)], TIGHT)
    for model, joint in zip((left, right), together, strict=True):
        apart = refine_contacts(model, pinch, d_src, BOUNDS, TIGHT)
        np.testing.assert_allclose(joint, apart, rtol=0.0, atol=1e-4)
        kept = pair_distances(positions(model, joint), model.sigma)[:, PINCH[0]]
        assert np.all(kept < CONTACT_THRESHOLD / 2)


def test_key_frames_first_then_warm_started_frames_keep_a_moving_pinch() -> None:
    rng = np.random.default_rng(9)
    source, target = random_model(rng), random_model(rng)
    pinch = np.repeat(pinch_on(source)[:1], 10, axis=0)
    pinch[:, 0:3, :, 1] += np.linspace(0.0, 0.3, 10)[:, None, None]  # middle, ring, pinky curl meanwhile
    d_src = pair_distances(positions(source, pinch), source.sigma)
    hand = [(target, pinch, d_src, BOUNDS)]
    every = refine_hands(hand, TIGHT)[0]
    np.testing.assert_array_equal(refine_hands(hand, TIGHT, keys=[np.arange(10)])[0], every)  # all keys
    keyed = refine_hands(hand, TIGHT, keys=[np.array([0, 3, 6, 9])])[0]
    kept = pair_distances(positions(target, keyed), target.sigma)[:, PINCH[0]]
    assert np.all(kept < CONTACT_THRESHOLD / 2)
    low, high = BOUNDS
    assert np.all(keyed >= low - 1e-12) and np.all(keyed <= high + 1e-12)


def test_frames_without_near_pairs_are_untouched_and_invented_contacts_are_pushed_out() -> None:
    rng = np.random.default_rng(3)
    source, target = random_model(rng), random_model(rng)
    far = open_pose(2)
    d_far = pair_distances(positions(source, far), source.sigma)
    assert d_far.min() > TIGHT.near
    np.testing.assert_array_equal(refine_contacts(target, far, d_far, BOUNDS, TIGHT), far)
    # the target pinches where the source does not: the pinch opens to the `near` distance
    refined = refine_contacts(target, pinch_on(target), d_far[:1].repeat(3, 0), BOUNDS, TIGHT)
    opened = pair_distances(positions(target, refined), target.sigma)[:, PINCH[0]]
    assert np.all(opened > 0.8 * TIGHT.near)


def test_constrain_tbs_clamps_only_as_far_as_the_source_goes() -> None:
    rng = np.random.default_rng(4)
    model = random_model(rng)
    src = np.zeros((1, 5, 3, 3))
    src[0, 0, 0, 1] = np.deg2rad(120.0)  # the source's middle MCP flexes 120°: beyond the limits
    net = np.zeros((1, 5, 3, 3))
    net[0, 0, 0, 1] = np.deg2rad(135.0)  # the network goes further still,
    net[0, 1, 1, 0] = np.deg2rad(30.0)  # and twists a ring PIP the source did not twist

    def tbs(ang: np.ndarray) -> np.ndarray:
        return euler_to_tbs(ang[..., 0], ang[..., 1], ang[..., 2])

    far = np.full((1, 115), 1.0)
    out = limit_angles(constrain_tbs(tbs(net), model, tbs(src), far, fps=30.0, contacts=None))
    assert out[0, 0, 0, 1] == pytest.approx(np.deg2rad(120.0))  # as far as the source, no further
    assert out[0, 1, 1, 0] == pytest.approx(PLAUSIBLE_LIMITS.twist_max)
    q = tbs(net)
    assert constrain_tbs(q, model, tbs(src), far, fps=30.0, clamp=False, contacts=None) is q


def test_corrections_fade_in_within_a_motion_but_unrelated_poses_stay_apart() -> None:
    step = np.zeros((30, 5, 3, 3))
    step[15:, 3, 2, 1] = 0.3  # a contact starts at frame 15: the index DIP is corrected by 0.3 rad from there
    still = np.zeros((30, 5, 3, 3))  # ... while the source barely moves
    smoothed = smooth_corrections(step, still, 30.0, 0.05, 0.2)[:, 3, 2, 1]
    assert np.abs(np.diff(smoothed)).max() < 0.5 * 0.3  # the jump is spread over several frames
    np.testing.assert_allclose(smoothed[[0, -1]], [0.0, 0.3], atol=1e-6)  # plateaus are kept
    unrelated = np.random.default_rng(5).uniform(-1.0, 1.0, (30, 5, 3, 3))  # one pose per frame
    np.testing.assert_allclose(smooth_corrections(step, unrelated, 30.0, 0.05, 0.2), step, atol=1e-3)
    np.testing.assert_array_equal(smooth_corrections(step, still, 5.0, 0.05, 0.2), step)  # < ½ frame at 5 fps


def test_smooth_corrections_is_the_weighted_mean_over_each_frames_window() -> None:
    rng = np.random.default_rng(11)
    T, fps, seconds, same_pose = 40, 30.0, 0.05, 0.2
    delta = np.zeros((T, 5, 3, 3))
    delta[[5, 6, 20, 39]] = rng.normal(size=(4, 5, 3, 3))  # sparse corrections, one at the clip's end
    src = np.cumsum(rng.normal(0.0, 0.05, (T, 5, 3, 3)), axis=0)
    src[25:] += 1.0  # a jump: frames on either side do not blend
    width, reach = seconds * fps, int(np.ceil(3 * seconds * fps))
    want = np.zeros_like(delta)
    for t in range(T):
        ks = [k for k in range(-reach, reach + 1) if 0 <= t + k < T]
        w = np.array(
            [
                np.exp(-0.5 * (k / width) ** 2 - (np.abs(src[t + k] - src[t]).max() / same_pose) ** 2)
                for k in ks
            ]
        )
        want[t] = np.tensordot(w, delta[[t + k for k in ks]], axes=1) / w.sum()
    got = smooth_corrections(delta, src, fps, seconds, same_pose)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    assert np.all(got[12:15] == 0.0) and np.any(got[4] != 0.0)  # beyond every correction's reach: exactly 0


def test_the_start_nearest_the_source_wins_and_the_clip_does_not_jump() -> None:
    """Of the network's pose and the other starts, each key frame takes the one whose ASM is the source's;
    the frames between keys blend the keys' choices instead of switching."""
    from service.geometry.asm import asm_features

    rng = np.random.default_rng(11)
    model = random_model(rng)
    frames = 12
    src = rng.uniform(-0.2, 0.9, (frames, 5, 3, 3)) * np.array([0.0, 1.0, 0.3])  # no twist
    other = src + rng.normal(0.0, 0.3, src.shape)
    q_src, q_other = (euler_to_tbs(a[..., 0], a[..., 1], a[..., 2]) for a in (src, other))
    _, G, p = pose_from_angles(model, src)
    src_asm = asm_features(G, p, model.M)
    d_src = pair_distances(p, model.sigma)
    network = np.where(np.arange(frames)[:, None, None, None, None] < 6, q_other, q_src)  # wrong, then right
    hand = HandToConstrain(network, model, q_src, d_src, src_asm, starts=(q_other, q_src))
    keys = np.arange(frames)
    candidates = np.stack([network, q_other, q_src])
    assert np.all(best_starts(hand, candidates, keys)[:6] == 2)  # the source's own pose
    assert np.all(np.isin(best_starts(hand, candidates, keys)[6:], [0, 2]))  # the network is the source there
    (out,) = constrain_hands([hand], fps=5.0, clamp=False, contacts=None, semantics=None)
    np.testing.assert_allclose(out, q_src, atol=1e-9)  # every frame a key at 5 fps: the source's pose
