"""write_fixed_animation_glb (service.rigs.file_animations through the writer): one stored animation kept
channel by channel, as stored (CUBICSPLINE tangents, a normalised int16 rotation, STEP, morph weights), those
of the nodes given replaced at the given times; on a converter's file its pivot nodes' channels too."""

from __future__ import annotations

import numpy as np
import pytest
from gltf_validator import errors_of, validate_many

from service.geometry.quat import axis_angle_to_quat
from service.rigs.readers import read_rig
from service.rigs.writer import glb_template, write_animated_glb, write_fixed_animation_glb
from tests.conftest import FIXTURES
from tests.rigs.animated_rigs import animated_quaternius, animations_of, finger_joints

ROCKETBOX = FIXTURES / "rigs/rocketbox-male-adult-01/Male_Adult_01.assimp.glb"


def test_the_stored_animation_is_kept_but_for_the_channels_replaced() -> None:
    rig = animated_quaternius(keys=12)
    scene = read_rig(rig.glb, "animated.glb")
    fingers = [scene.node_index(n) for n in finger_joints("l")]
    times = rig.times[::2]
    new = {
        node: axis_angle_to_quat(np.outer(np.linspace(0, 1, len(times)), [0.0, 0.0, 0.3])) for node in fingers
    }
    glb, warnings = write_fixed_animation_glb(rig.glb, scene.format, scene, 0, times, new)
    assert warnings == ["removed the file's 1 other animation(s)"]
    [(name, channels)] = animations_of(glb)
    assert name == "Body" and set(channels) == set(rig.body) | set(rig.fingers)
    for key, (interp, t, values) in rig.body.items():
        assert channels[key][0] == interp and np.array_equal(channels[key][1], t), key
        assert np.array_equal(channels[key][2], values), key
    for node in fingers:
        interp, t, values = channels[(scene.names[node], "rotation")]
        assert interp == "LINEAR" and np.array_equal(t, times.astype(np.float32))
        assert np.allclose(values, new[node], atol=1e-7)
    untouched, _ = write_fixed_animation_glb(rig.glb, scene.format, scene, 1, times, {})
    assert animations_of(untouched)[0][0] == "Idle"
    again, _ = write_fixed_animation_glb(
        rig.glb, scene.format, scene, 0, times, new, template=glb_template(rig.glb, scene.format, scene)
    )
    assert again == glb
    reports = validate_many({"fixed": glb, "idle": untouched})
    assert [errors_of(r) for r in reports.values()] == [[], []]


def test_a_new_animation_still_replaces_the_stored_ones() -> None:
    rig = animated_quaternius(keys=4)
    scene = read_rig(rig.glb, "animated.glb")
    glb, warnings = write_animated_glb(
        rig.glb, scene.format, scene, {0: np.tile([0.0, 0, 0, 1], (3, 1))}, fps=30
    )
    assert "removed the file's 2 existing animation(s)" in warnings
    assert [name for name, _ in animations_of(glb)] == ["s2h"]


def test_bad_arguments_are_value_errors() -> None:
    rig = animated_quaternius(keys=4)
    scene = read_rig(rig.glb, "animated.glb")
    q = {0: np.tile([0.0, 0, 0, 1], (4, 1))}
    with pytest.raises(ValueError, match="animation 2 is out of range"):
        write_fixed_animation_glb(rig.glb, scene.format, scene, 2, rig.times, q)
    with pytest.raises(ValueError, match="3 key times for tracks of 4 frames"):
        write_fixed_animation_glb(rig.glb, scene.format, scene, 0, rig.times[:3], q)
    with pytest.raises(ValueError, match="strictly increasing"):
        write_fixed_animation_glb(rig.glb, scene.format, scene, 0, rig.times[::-1], q)


def test_a_converted_fbx_keeps_its_pivot_nodes_channels() -> None:
    """The Rocketbox conversion's stored animation moves ``Bip01`` (a node the scene collapses pivots into):
    kept on the file's own nodes; a finger written through its pivots as the other writer does."""
    data = ROCKETBOX.read_bytes()
    scene = read_rig(data, ROCKETBOX.name)
    assert scene.pivots is not None
    [(name, stored)] = animations_of(data)
    finger = scene.node_index("Bip01 L Finger1")
    times = np.array([0.0, 1 / 30])
    q = {finger: axis_angle_to_quat(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5]]))}
    glb, _ = write_fixed_animation_glb(data, scene.format, scene, 0, times, q)
    plain, _ = write_animated_glb(data, scene.format, scene, q, fps=30)
    [(kept_name, channels)] = animations_of(glb)
    assert kept_name == name and set(channels) == set(stored) | {("Bip01 L Finger1", "rotation")}
    for key, (interp, t, values) in stored.items():
        assert channels[key][0] == interp and np.array_equal(channels[key][1], t)
        assert np.array_equal(channels[key][2], values), key
    assert np.array_equal(
        channels[("Bip01 L Finger1", "rotation")][2],
        animations_of(plain)[0][1][("Bip01 L Finger1", "rotation")][2],
    )
    assert errors_of(validate_many({"x": glb})["x"]) == []
