"""Quaternion / matrix / 6D conventions and round trips (service.geometry.quat)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from service.geometry import quat as Q
from service.geometry.conventions import ShapeError, cross

from .hands import random_rotation, seeds


def test_convention_identity_quat_is_0001() -> None:
    # scalar last: the identity is (0, 0, 0, 1)
    np.testing.assert_array_equal(Q.quat_identity(), [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(Q.quat_to_matrix(Q.quat_identity((2,))), np.broadcast_to(np.eye(3), (2, 3, 3)))


def test_convention_rot_y_90_maps_x_to_minus_z() -> None:
    # right-handed: +90° about +y takes +x to −z
    q = Q.axis_angle_to_quat([0.0, 1.0, 0.0], np.pi / 2)
    np.testing.assert_allclose(Q.quat_apply(q, [1.0, 0.0, 0.0]), [0.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(Q.quat_to_matrix(q) @ [1.0, 0.0, 0.0], [0.0, 0.0, -1.0], atol=1e-15)


def test_wxyz_converters_are_inverse() -> None:
    q = np.array([0.1, 0.2, 0.3, 0.9])
    np.testing.assert_array_equal(Q.xyzw_to_wxyz(q), [0.9, 0.1, 0.2, 0.3])
    np.testing.assert_array_equal(Q.wxyz_to_xyzw(Q.xyzw_to_wxyz(q)), q)


@given(seeds)
def test_matrix_quat_round_trip(seed: int) -> None:
    rng = np.random.default_rng(seed)
    r = random_rotation(rng, (50,))
    # include the hard cases: identity, half turns
    r[0] = np.eye(3)
    r[1] = np.diag([1.0, -1.0, -1.0])
    r[2] = np.diag([-1.0, 1.0, -1.0])
    r[3] = np.diag([-1.0, -1.0, 1.0])
    q = Q.matrix_to_quat(r)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(Q.quat_to_matrix(q), r, atol=1e-13)
    np.testing.assert_allclose(Q.quat_to_matrix(-q), r, atol=1e-13)
    m = Q.quat_to_matrix(q)
    np.testing.assert_allclose(np.swapaxes(m, -1, -2) @ m, np.broadcast_to(np.eye(3), m.shape), atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-13)


def quat_to_matrix_reference(q: np.ndarray) -> np.ndarray:
    """The array form of :func:`~service.geometry.quat.quat_to_matrix` (its implementation before the
    kernel)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    s = 2.0 / np.maximum(np.sum(q * q, axis=-1), 1e-12)
    xx, yy, zz = x * x * s, y * y * s, z * z * s
    xy, xz, yz = x * y * s, x * z * s, y * z * s
    wx, wy, wz = w * x * s, w * y * s, w * z * s
    m = np.stack(
        [
            1.0 - (yy + zz),
            xy - wz,
            xz + wy,
            xy + wz,
            1.0 - (xx + zz),
            yz - wx,
            xz - wy,
            yz + wx,
            1.0 - (xx + yy),
        ],
        axis=-1,
    )
    return m.reshape((*q.shape[:-1], 3, 3))


@given(seeds)
def test_quat_to_matrix_kernel_equals_the_array_form(seed: int) -> None:
    q = np.random.default_rng(seed).normal(size=(3, 20, 4)) * 2.0
    q[0, 0] = 0.0  # a zero quaternion: the identity, as the floor on |q|² gives
    m = Q.quat_to_matrix(q)
    assert m.shape == (3, 20, 3, 3)
    np.testing.assert_array_equal(m, quat_to_matrix_reference(q))
    np.testing.assert_array_equal(m[0, 0], np.eye(3))


def matrix_to_quat_reference(a: np.ndarray) -> np.ndarray:
    """The array form of the branches :func:`~service.geometry.quat.matrix_to_quat` documents (its
    implementation before the kernel)."""
    m00, m01, m02 = a[..., 0, 0], a[..., 0, 1], a[..., 0, 2]
    m10, m11, m12 = a[..., 1, 0], a[..., 1, 1], a[..., 1, 2]
    m20, m21, m22 = a[..., 2, 0], a[..., 2, 1], a[..., 2, 2]
    sq = np.stack(
        [1.0 + m00 + m11 + m22, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22], axis=-1
    )
    r = np.sqrt(np.maximum(sq, 0.0))
    cand = np.stack(
        [
            np.stack([m21 - m12, m02 - m20, m10 - m01, sq[..., 0]], axis=-1),
            np.stack([sq[..., 1], m10 + m01, m02 + m20, m21 - m12], axis=-1),
            np.stack([m10 + m01, sq[..., 2], m12 + m21, m02 - m20], axis=-1),
            np.stack([m02 + m20, m21 + m12, sq[..., 3], m10 - m01], axis=-1),
        ],
        axis=-2,
    )
    best = np.argmax(r, axis=-1)
    chosen = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    q = chosen / np.maximum(2.0 * np.take_along_axis(r, best[..., None], axis=-1), 1e-12)
    out: np.ndarray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


@given(seeds)
def test_matrix_to_quat_kernel_equals_the_array_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    r = random_rotation(rng, (4, 25))
    r[0, 0] = np.eye(3)
    r[0, 1] = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]  # half turn about (1, 1, 0): a tie
    r[0, 2] = np.diag([-1.0, -1.0, 1.0])
    q = Q.matrix_to_quat(r)
    assert q.shape == (4, 25, 4)
    np.testing.assert_array_equal(q, matrix_to_quat_reference(r))


@given(seeds)
def test_mul_matches_matrix_product_and_apply(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = Q.quat_normalize(rng.normal(size=(8, 4)))
    b = Q.quat_normalize(rng.normal(size=(8, 4)))
    v = rng.normal(size=(8, 3))
    ab = Q.quat_mul(a, b)
    np.testing.assert_allclose(Q.quat_to_matrix(ab), Q.quat_to_matrix(a) @ Q.quat_to_matrix(b), atol=1e-13)
    np.testing.assert_allclose(
        Q.quat_apply(a, v), np.einsum("...ij,...j->...i", Q.quat_to_matrix(a), v), atol=1e-13
    )
    np.testing.assert_allclose(Q.quat_mul(a, Q.quat_conj(a)), Q.quat_identity((8,)), atol=1e-14)


@given(seeds)
def test_sixd_round_trip(seed: int) -> None:
    rng = np.random.default_rng(seed)
    r = random_rotation(rng, (20,))
    d6 = Q.matrix_to_sixd(r)
    np.testing.assert_array_equal(d6[..., :3], r[..., 0, :])  # first two rows, row-major
    np.testing.assert_allclose(Q.sixd_to_matrix(d6), r, atol=1e-14)
    noisy = Q.sixd_to_matrix(d6 * 3.0 + rng.normal(scale=0.01, size=d6.shape))
    np.testing.assert_allclose(np.linalg.det(noisy), 1.0, atol=1e-12)


def test_canonical_slerp_axis_angle() -> None:
    q = np.array([[0.0, 0.0, 0.6, -0.8], [0.0, 0.6, 0.0, 0.8]])
    np.testing.assert_array_equal(Q.quat_canonical(q)[0], [0.0, 0.0, -0.6, 0.8])
    a = Q.axis_angle_to_quat([0.0, 0.0, 1.0], 0.0)
    b = Q.axis_angle_to_quat([0.0, 0.0, 1.0], 1.0)
    mid = Q.quat_slerp(a, b, 0.5)
    np.testing.assert_allclose(mid, Q.axis_angle_to_quat([0.0, 0.0, 0.5]), atol=1e-15)
    np.testing.assert_allclose(Q.quat_slerp(a, -b, np.array([0.0, 1.0])), np.stack([a, b]), atol=1e-15)
    np.testing.assert_allclose(Q.quat_to_axis_angle(b), [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(Q.quat_to_axis_angle(Q.quat_identity()), 0.0)


def test_shape_errors_are_typed() -> None:
    with pytest.raises(ShapeError) as err:
        Q.quat_to_matrix(np.zeros((3, 3)))
    assert err.value.expected == "... 4"
    assert err.value.actual == (3, 3)
    assert isinstance(err.value, ValueError)


def test_cross_is_numpys_on_either_component_axis() -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(4, 5, 3)), rng.normal(size=(4, 1, 3))
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
    swapped = cross(np.swapaxes(a, -1, -2), np.swapaxes(b, -1, -2), axis=-2)  # components on axis −2
    np.testing.assert_array_equal(swapped, np.swapaxes(np.cross(a, b), -1, -2))
    assert cross(a.astype(np.float32), b.astype(np.float32)).dtype == np.float32
