"""The ASM (§4): invariances, exact diagonal, layout (§5.1), weights (§4.3) and a slow loop reference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given

from service.geometry.asm import (
    asm,
    asm_features,
    asm_flat,
    asm_from_local,
    asm_unflat,
    hand_features,
    hand_size,
    palm_anchors,
    semantic_weights,
)
from service.geometry.conventions import DegenerateHandError, ShapeError
from service.geometry.hand import HAND_PARENTS
from service.geometry.skeleton import forward_kinematics

from .hands import random_local, random_model, random_pose, random_rotation, seeds


def asm_reference(g: np.ndarray, p: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Slow loop version of §4.1–§4.2 for (T, 21, ...) inputs."""
    n_t = p.shape[0]
    d_f = np.zeros((n_t, 20, 20, 3))
    d_p = np.zeros((n_t, 20, 9, 3))
    for t in range(n_t):
        w = p[t, 0]
        roots = [p[t, 1], p[t, 5], p[t, 9], p[t, 13]]
        anchors = [2 / 3 * w + 1 / 3 * r for r in roots] + [1 / 3 * w + 2 / 3 * r for r in roots]
        anchors.append(0.5 * (w + p[t, 17]))
        sigma = np.linalg.norm(p[t, 1] - w)
        for k in range(20):
            frame = g[t, k + 1] @ m[k]
            for mm in range(20):
                d_f[t, k, mm] = frame.T @ (p[t, mm + 1] - p[t, k + 1]) / sigma
            for n in range(9):
                d_p[t, k, n] = frame.T @ (anchors[n] - p[t, k + 1]) / sigma
    return d_f, d_p


@given(seeds)
def test_vectorised_asm_matches_loop_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng, "left" if seed % 2 else "right")
    loc = random_pose(rng, model, (3,)) if seed % 3 else random_local(rng, (3,))
    g, p = model.fk(loc)
    d_f, d_p = asm(g, p, model.M)
    r_f, r_p = asm_reference(g, p, model.M)
    np.testing.assert_allclose(d_f, r_f, atol=1e-12)
    np.testing.assert_allclose(d_p, r_p, atol=1e-12)
    assert np.all(d_f[:, np.arange(20), np.arange(20)] == 0.0)  # exactly zero diagonal


@given(seeds)
def test_asm_invariant_to_wrist_rotation_translation_and_scale(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng)
    loc = random_pose(rng, model, (4,))
    d_f, d_p = asm_from_local(loc, model)
    w = random_rotation(rng)
    scale = rng.uniform(0.01, 100.0)
    off = model.rest_offsets * scale
    off[0] = rng.normal(scale=50.0, size=3)  # root translation
    loc_w = loc.copy()
    loc_w[:, 0] = w  # wrist rotation
    g2, p2 = forward_kinematics(HAND_PARENTS, off, loc_w)
    e_f, e_p = asm(g2, p2, model.M)
    np.testing.assert_allclose(e_f, d_f, atol=1e-10)
    np.testing.assert_allclose(e_p, d_p, atol=1e-10)


def test_flat_layout_channels() -> None:
    rng = np.random.default_rng(0)
    d_f = rng.normal(size=(2, 20, 20, 3))
    d_p = rng.normal(size=(2, 20, 9, 3))
    flat = asm_flat(d_f, d_p)
    assert flat.shape == (2, 1740)
    for k, m, c in [(0, 0, 0), (3, 17, 2), (19, 19, 1)]:
        assert flat[1, (k * 20 + m) * 3 + c] == d_f[1, k, m, c]
    for k, n, c in [(0, 0, 0), (7, 8, 1), (19, 8, 2)]:
        assert flat[1, 1200 + (k * 9 + n) * 3 + c] == d_p[1, k, n, c]
    u_f, u_p = asm_unflat(flat)
    np.testing.assert_array_equal(u_f, d_f)
    np.testing.assert_array_equal(u_p, d_p)
    with pytest.raises(ShapeError):
        asm_flat(d_f, d_p[0])


def test_palm_anchors_and_hand_size() -> None:
    p = np.random.default_rng(1).normal(size=(21, 3))
    a = palm_anchors(p)
    np.testing.assert_allclose(a[1], 2 / 3 * p[0] + 1 / 3 * p[5])
    np.testing.assert_allclose(a[7], 1 / 3 * p[0] + 2 / 3 * p[13])
    np.testing.assert_allclose(a[8], 0.5 * (p[0] + p[17]))
    assert hand_size(p) == pytest.approx(np.linalg.norm(p[1] - p[0]))


@given(seeds)
def test_semantic_weights(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng)
    d_f, _ = asm_from_local(random_pose(rng, model, (2,)), model)
    w = semantic_weights(d_f)
    d = np.linalg.norm(d_f, axis=-1)
    ref = np.exp(-d) / np.exp(-d).sum(axis=-1, keepdims=True) + 0.05
    np.testing.assert_allclose(w, ref, rtol=1e-12)
    np.testing.assert_allclose(w.sum(axis=-1), 2.0, rtol=1e-12)


def test_features_equal_flat_and_per_frame_m_broadcasts() -> None:
    rng = np.random.default_rng(9)
    model = random_model(rng)
    g, p = model.fk(random_pose(rng, model, (2, 3)))
    feats = asm_features(g, p, model.M)
    assert feats.shape == (2, 3, 1740)
    np.testing.assert_array_equal(feats, asm_flat(*asm(g, p, model.M)))
    # per-frame M (MANO-like, §2.3) broadcasts against the frames
    d_f, _ = asm(g, p, np.broadcast_to(model.M, (3, 20, 3, 3)))
    np.testing.assert_allclose(d_f, asm(g, p, model.M)[0], rtol=1e-12, atol=1e-15)  # entries near 0: atol
    single = asm(g[0, 0], p[0, 0], model.M)[0]
    assert single.shape == (20, 20, 3)
    np.testing.assert_allclose(single, asm(g, p, model.M)[0][0, 0], atol=1e-15)


@given(seeds)
def test_hand_features_kernel_equals_numpy_fk_and_asm(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng, "left" if seed % 2 else "right")
    loc = random_pose(rng, model, (2, 3)) if seed % 3 else random_local(rng, (2, 3))
    loc[..., 0, :, :] = random_rotation(rng, (2, 3))  # a rotated root moves everything (G_0 = L_0)
    g, p = model.fk(loc)
    pos, flat = hand_features(loc, model)
    assert pos.shape == (2, 3, 21, 3) and flat.shape == (2, 3, 1740)
    np.testing.assert_allclose(pos, p, atol=1e-12)
    np.testing.assert_allclose(flat, asm_features(g, p, model.M), atol=1e-12)
    assert np.all(asm_unflat(flat)[0][..., np.arange(20), np.arange(20), :] == 0.0)  # exactly zero diagonal


def test_hand_features_refuse_a_degenerate_hand_and_bad_shapes() -> None:
    rng = np.random.default_rng(4)
    model = random_model(rng)
    flat_hand = dataclasses.replace(model, rest_offsets=np.zeros((21, 3)))  # every joint at the wrist
    with pytest.raises(DegenerateHandError):
        hand_features(random_local(rng, (2,)), flat_hand)
    with pytest.raises(ShapeError):
        hand_features(np.zeros((2, 20, 3, 3)), model)
