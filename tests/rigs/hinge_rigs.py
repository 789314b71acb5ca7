"""Rigs with known hinge axes, for tests/rigs/test_hinges.py and bench/hinges.py.

* :func:`hinge_oriented`: a procedural hand whose joints are bone-oriented (local +Y along the bone) and
  rolled so that one local axis (x or z, either sign) is the true hinge, like a rig authored with hinge
  axes (a Blender bone roll, 3ds Max Biped);
* :func:`flex_clip`: an animation flexing a procedural hand's fingers about their true hinges, with
  off-axis noise;
* :func:`godot_pose_scene` / :func:`fitted_hinges`: the Godot XR hands with ``poses.json`` as one
  single-key animation per pose, and the hinges those poses rotate about (the truth on a real rig).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from models.procedural import ProceduralHand
from service.geometry.quat import axis_angle_to_quat, quat_mul, quat_to_matrix
from service.geometry.tbs import palm_normal
from service.rigs import hinges as H
from service.rigs.handfind import find_hands
from service.rigs.readers import read_rig
from service.rigs.scene import Animation, Track

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"
GODOT = {"left": "hand_l.gltf", "right": "hand_r.gltf"}


def _unit(v: np.ndarray) -> np.ndarray:
    out: np.ndarray = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return out


def _rot(v: np.ndarray) -> np.ndarray:
    ang = float(np.linalg.norm(v))
    if ang < 1e-12:
        return np.eye(3)
    m: np.ndarray = quat_to_matrix(axis_angle_to_quat(v / ang, ang))
    return m


def hinge_oriented(h: ProceduralHand, seed: int, noise_deg: float = 1.0) -> ProceduralHand:
    """``h`` with every joint's local +Y along its bone and, at the finger joints, local x or z (chosen by
    ``seed``, one sign for the whole hand) on the finger's true hinge, tilted by up to ``noise_deg``."""
    rng = np.random.default_rng(seed)
    axis = int(rng.integers(2)) * 2  # local x or z
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    jw = h.joint_world.copy()
    kids: dict[int, list[int]] = {}
    for i, p in enumerate(h.parents.tolist()):
        kids.setdefault(p, []).append(i)
    finger_of = {
        int(h.hand_joint[1 + 4 * f + j]): f
        for f in range(5)
        for j in range(4)
        if h.hand_joint[1 + 4 * f + j] >= 0
    }
    pos = jw[:, :3, 3]
    for i in range(len(h.names)):
        k = kids.get(i, [])
        if k:
            y = _unit(pos[k[-1]] - pos[i])
        elif h.parents[i] >= 0:
            y = _unit(pos[i] - pos[h.parents[i]])
        else:
            continue
        if i in finger_of:
            tilt = _unit(rng.normal(size=3)) * np.radians(noise_deg) * rng.uniform()
            b = _rot(tilt) @ h.bend_axes[finger_of[i]]
        else:
            b = rng.normal(size=3)
        b = _unit(b - (b @ y) * y) * sign
        if axis == 0:
            x, z = b, np.cross(b, y)
        else:
            z, x = b, np.cross(y, b)
        jw[i, :3, :3] = np.column_stack([x, y, z])
    return replace(h, joint_world=jw)


def flex_clip(
    h: ProceduralHand, scene: Any, seed: int, frames: int = 40, noise_deg: float = 3.0
) -> Animation:
    """A clip flexing every finger about its true hinge: PIP/DIP/IP up to 90°, the MCP/CMC up to 60° with
    ±15° of abduction about the palm normal at the long fingers' MCPs, and up to ``noise_deg`` of random
    off-axis rotation per joint and frame. Node-local rotations of ``scene`` (``h.to_scene()``)."""
    rng = np.random.default_rng(seed)
    n = palm_normal(h.rest_pos, h.side)
    times = np.arange(frames) / 30.0
    world = H.joint_rotations(scene.world_rest, find_hands(scene)[h.side])
    rots: dict[int, Track] = {}
    for f in range(5):
        b = h.bend_axes[f]
        phase = rng.uniform(0, 2 * np.pi)
        curl = 0.5 * (1 + np.sin(2 * np.pi * times / (frames / 30.0) + phase))
        for j in range(3):
            node = int(h.hand_joint[1 + 4 * f + j])
            qs = []
            for k in range(frames):
                v = b * np.radians(90.0 if j else 60.0) * curl[k] * rng.uniform(0.7, 1.0)
                if j == 0 and f < 4:
                    v = v + n * np.radians(15.0) * np.sin(3 * times[k] + phase)
                v = v + _unit(rng.normal(size=3)) * np.radians(noise_deg) * rng.uniform()
                local = world[f, j].T @ v  # the world rotation vector in the joint's rest frame
                ang = float(np.linalg.norm(local))
                d = axis_angle_to_quat(local / ang, ang) if ang > 1e-12 else np.array([0.0, 0.0, 0.0, 1.0])
                qs.append(quat_mul(scene.rest_rotation[node], d))
            rots[node] = Track(times.copy(), np.array(qs))
    return Animation("flex", rotations=rots)


def godot_pose_scene(side: str) -> tuple[Any, Any]:
    """The Godot XR hand of ``side`` with each pose of ``poses.json`` as a single-key animation named
    ``"NN name"`` (NN = the pose's position in the file), and its hand mapping."""
    fn = GODOT[side]
    scene = read_rig((FIXTURES / "rigs/godot-xr-hand" / fn).read_bytes(), fn)
    poses = json.loads((FIXTURES / "motions/godot-xr-hand-poses/poses.json").read_text())["poses"][side]
    anims = {}
    for k, (name, pose) in enumerate(poses.items()):
        rot = {
            scene.node_index(node): Track(np.zeros(1), np.array([q], dtype=np.float64))
            for node, q in pose.items()
        }
        anims[f"{k:02d} {name}"] = Animation(name, rotations=rot)
    scene.animations = anims
    return scene, find_hands(scene)[side]


def fitted_hinges(
    scene: Any, mapping: Any, names: list[str] | None = None, min_angle_deg: float = 10.0
) -> np.ndarray:
    """``(5, 3)`` per finger the principal axis of its hinge joints' rest-relative rotations (PIP + DIP; the
    thumb's IP, :func:`service.rigs.hinges.hinge_joints`) over the animations ``names`` (all by default), the
    rotations above ``min_angle_deg`` only, signed like most of them (flexion); NaN where fewer than 2."""
    out = np.full((5, 3), np.nan)
    for f, per_joint in enumerate(H.animation_rotvecs(scene, mapping, names)):
        axis, _share, _n = H.principal_axis(np.concatenate(per_joint), min_angle_deg=min_angle_deg)
        if axis is not None:
            out[f] = axis
    return out
