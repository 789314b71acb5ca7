"""Procedural hand rigs (method-spec §11.2): determinism, closed meshes, known frames, units and axes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from models.procedural import STYLES, generate_hand, sample_hands

TIPS = [4, 8, 12, 16, 20]


def _palm_normal(p: np.ndarray, side: str) -> np.ndarray:
    n = np.cross(p[13] - p[0], p[9] - p[0])
    n /= np.linalg.norm(n)
    return -n if side == "right" else n


def test_deterministic() -> None:
    a, b = generate_hand(7), generate_hand(7)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.rest_pos, b.rest_pos)
    assert a.params == b.params
    assert not np.allclose(generate_hand(8).rest_pos, a.rest_pos)


@pytest.mark.parametrize("style", STYLES)
@pytest.mark.parametrize("side", ["left", "right"])
def test_mesh_closed_and_outward(style: str, side: str) -> None:
    h = generate_hand(3, style=style, side=side)
    mesh = trimesh.Trimesh(h.vertices, h.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    for part in mesh.split(only_watertight=False):
        assert part.volume > 0  # outward normals
    np.testing.assert_allclose(h.weights.sum(axis=1), 1.0)
    assert h.joints.max() < len(h.names) and h.joints.min() >= 0
    assert np.all(h.parents[1:] < np.arange(1, len(h.names)))  # topological
    assert h.style == style and h.side == side


def test_true_axes_are_hinges_and_dorsal() -> None:
    for h in sample_hands(40, seed=100):
        n = _palm_normal(h.rest_pos, h.side)
        for f in range(5):
            x = h.rest_pos[1 + 4 * f : 5 + 4 * f]
            t = (x[1:] - x[:-1]) / np.linalg.norm(x[1:] - x[:-1], axis=1, keepdims=True)
            assert np.all(np.abs(t @ h.bend_axes[f]) < 1e-9)  # planar chain about the hinge
            s = h.splay_axes[f]
            if f < 4:
                assert s @ n > 0.2  # dorsal (s turns with the rest curl)
                # hinge ⊥ palm normal up to the roll tilt and the palm's cupping
                assert abs(h.bend_axes[f] @ n) < np.sin(np.radians(12))
        np.testing.assert_allclose(np.linalg.norm(h.bend_axes, axis=1), 1.0)


def test_units_scale_and_up_axis() -> None:
    m = generate_hand(11, unit="m", up="y", hand_length=0.19)
    cm = generate_hand(11, unit="cm", up="z", hand_length=0.19)
    length_m = np.linalg.norm(m.rest_pos[4] - m.rest_pos[0])
    length_cm = np.linalg.norm(cm.rest_pos[4] - cm.rest_pos[0])
    assert length_m == pytest.approx(0.19)
    assert length_cm == pytest.approx(19.0)
    # same hand up to a similarity: pairwise distances scale by 100
    d_m = np.linalg.norm(m.rest_pos[:, None] - m.rest_pos[None], axis=-1)
    d_cm = np.linalg.norm(cm.rest_pos[:, None] - cm.rest_pos[None], axis=-1)
    np.testing.assert_allclose(d_cm, 100 * d_m, rtol=1e-9, atol=1e-9)


def test_mirror_sides() -> None:
    r = generate_hand(5, side="right", wrist_jitter_deg=0.0)
    left = generate_hand(5, side="left", wrist_jitter_deg=0.0)
    rel_r = r.rest_pos - r.rest_pos[0]
    rel_l = left.rest_pos - left.rest_pos[0]
    # T-pose: right hand along −X, left along +X; mirror through the YZ plane
    np.testing.assert_allclose(rel_l, rel_r * np.array([-1.0, 1.0, 1.0]), atol=1e-12)
    assert (r.rest_pos[4] - r.rest_pos[0])[0] < 0 < (left.rest_pos[4] - left.rest_pos[0])[0]
    # bend axes: b_L = −P b_R (§10.3)
    np.testing.assert_allclose(left.bend_axes, -r.bend_axes * np.array([-1.0, 1.0, 1.0]), atol=1e-12)


def test_options_tips_metacarpals_naming() -> None:
    h = generate_hand(2, tips=False, metacarpals=True, naming="godot", side="left")
    assert not h.has_tips and np.all(h.hand_joint[TIPS] == -1)
    assert list(h.metacarpal[:4] >= 0) == [True] * 4 and h.metacarpal[4] == -1
    assert "Index_Metacarpal_L" in h.names and "Thumb_Metacarpal_L" in h.names
    assert "Index_Tip_L" not in h.names
    mx = generate_hand(2, naming="mixamo", side="right")
    assert "mixamorig:RightHandThumb1" in mx.names and "mixamorig:RightHandMiddle4" in mx.names
    an = generate_hand(2, naming="anonymous")
    assert all(n.startswith("joint") for n in an.names)
    with pytest.raises(ValueError):
        generate_hand(2, naming="mixamo", metacarpals=True)


def test_tips_lie_on_the_skin() -> None:
    h = generate_hand(9, tips=False)
    dist = np.linalg.norm(h.vertices[None, :, :] - h.rest_pos[TIPS][:, None, :], axis=-1).min(axis=1)
    assert np.all(dist < 1e-9 * np.linalg.norm(h.rest_pos[4] - h.rest_pos[0]))  # the dome apex


def test_bone_oriented_joints_keep_positions() -> None:
    a = generate_hand(4, joint_orient="identity")
    b = generate_hand(4, joint_orient="bone")
    np.testing.assert_allclose(a.joint_positions, b.joint_positions)
    rot = b.joint_world[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)


def test_fast() -> None:
    import time

    t = time.perf_counter()
    for _ in sample_hands(20, seed=0):
        pass
    assert (time.perf_counter() - t) / 20 < 0.05
