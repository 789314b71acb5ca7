"""Procedural hand rigs with skinned meshes and **known** twist-bend-splay frames (method-spec §11.2).

Used by the tests (ground truth for the §2.2 annotation, unit/up-axis invariance) and by training (many
rigs of varied proportions). Everything is generated in memory from a seed; nothing touches the disk
unless :meth:`ProceduralHand.to_glb` / :meth:`ProceduralHand.write_glb` is called.

Construction (right hand first, in a hand frame H: x = forward (wrist → MCPs), y = dorsal, z = x × y, so
the thumb is on −z):

* palm length ``L_p = 1`` (wrist → middle MCP), palm width, MCP arc and spacing, per-finger phalanx lengths
  (proximal : middle : distal ≈ 1 : 0.6 : 0.45 with jitter), finger-length ratios, thumb CMC position,
  abduction, palmar pitch and opposition roll;
* every finger is a planar chain about one hinge axis ``b_f`` (⊥ the finger's base direction, with a small
  roll tilt), curled by 0–20° per joint and splayed about the palm normal; the true frames are therefore
  exactly the §2.2 step 10 frames of ``bend_axes`` (t along the bone, s = t × b dorsal);
* the mesh sweeps an elliptical section (major axis along b, minor along s; width/thickness ratio 1.15–1.5,
  with a share of near-circular hard cases) along each finger, closed by an ellipsoidal dome whose apex is
  the fingertip, plus a rounded palm slab; every component is closed (watertight), LBS weights blend over
  the joints;
* a left hand is the mirror image (z → −z): t and s reflect, b = −P b_R (§10.3), frames stay right-handed;
* finally the whole hand is rotated to the requested pose and up axis (T-pose: right hand along −X, left
  along +X, palm down; A-pose: the arm 45° down), scaled to ``hand_length`` (metres) and written in metres
  or centimetres, with the wrist anywhere.

Public API: :func:`generate_hand`, :func:`sample_hands`, :class:`ProceduralHand`, :data:`STYLES`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

Side = Literal["left", "right"]
Style = Literal["natural", "stubby", "long", "cartoon"]
Naming = Literal["ue5", "mixamo", "godot", "anonymous"]

STYLES: tuple[str, ...] = ("natural", "stubby", "long", "cartoon")
"""Proportion families. ``cartoon`` samples extremes (held-out "style" bucket, §11.2)."""

_STYLE_WEIGHTS = np.array([0.55, 0.15, 0.15, 0.15])

FINGERS = ("middle", "ring", "pinky", "index", "thumb")
"""Hand order (§1.1); duplicated from :mod:`service.geometry.hand` so this module stays numpy-only."""

_UNIT_SCALE = {"m": 1.0, "cm": 100.0}


# --------------------------------------------------------------------------------------------------- maths
def _unit(v: F64) -> F64:
    out: F64 = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return out


def _rot(axis: F64, angle: float) -> F64:
    """Rotation matrix about ``axis`` by ``angle`` radians (Rodrigues; column vectors)."""
    a = _unit(np.asarray(axis, dtype=np.float64))
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    out: F64 = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)
    return out


def _ortho(v: F64, t: F64) -> F64:
    return _unit(v - np.dot(v, t) * t)


# --------------------------------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class ProceduralHand:
    """One generated hand rig. Arrays are float64 in the output units/axes (world rest frame).

    Attributes:
        seed: the seed it was generated from; ``params`` holds every sampled parameter (JSON-able).
        side: ``"left"`` or ``"right"``.
        rest_pos: ``(21, 3)`` joint positions in hand order (wrist, then middle, ring, pinky, index, thumb ×
            (3 joints + tip)); tips are present here even when ``tips=False`` (then they lie on the skin).
        bend_axes: ``(5, 3)`` the true bend (hinge) axis per finger, unit, with s = t × b dorsal.
        names, parents: the joint hierarchy (``(J,)``; parents topological, ``-1`` for the root).
        joint_world: ``(J, 4, 4)`` world rest matrices of the joints (rotation: identity, or bone-aligned
            when ``joint_orient="bone"``).
        hand_joint: ``(21,)`` joint index of each hand-order joint, ``-1`` for an omitted tip.
        metacarpal: ``(5,)`` joint index of each finger's metacarpal node, ``-1`` when absent (always −1
            for the thumb: its metacarpal *is* its CMC, joint 0).
        vertices, faces: the closed skin mesh ``(V, 3)`` / ``(F, 3)`` (outward winding).
        joints, weights: ``(V, 4)`` LBS influences (indices into ``names``) and weights summing to 1.
        ratio: ``(5,)`` width/thickness ratio of each finger's section.
        unit: ``"m"`` or ``"cm"``; ``up``: ``"y"`` or ``"z"``; ``pose``: ``"t"`` or ``"a"``.
        transform: ``(4, 4)`` the similarity from the canonical hand frame H (palm length 1) to the output.
    """

    seed: int
    side: Side
    style: str
    rest_pos: F64
    bend_axes: F64
    names: list[str]
    parents: I64
    joint_world: F64
    hand_joint: I64
    metacarpal: I64
    vertices: F64
    faces: I64
    joints: I64
    weights: F64
    ratio: F64
    unit: str
    up: str
    pose: str
    transform: F64
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def has_tips(self) -> bool:
        return bool(np.all(self.hand_joint[[4, 8, 12, 16, 20]] >= 0))

    @property
    def splay_axes(self) -> F64:
        """``(5, 3)`` true splay axis at each finger's DIP/IP (joint 2): s = t₂ × b (b ⊥ t₂ here)."""
        t2 = _unit(self.rest_pos[[4, 8, 12, 16, 20]] - self.rest_pos[[3, 7, 11, 15, 19]])
        b = self.bend_axes - np.sum(self.bend_axes * t2, axis=1, keepdims=True) * t2
        return _unit(np.cross(t2, _unit(b)))

    def true_frames(self) -> F64:
        """``(20, 3, 3)`` true TBS frames (columns t, b, s), via :func:`service.geometry.tbs.tbs_frames`."""
        from service.geometry.tbs import tbs_frames

        out: F64 = tbs_frames(self.rest_pos, self.bend_axes)
        return out

    @property
    def joint_positions(self) -> F64:
        return self.joint_world[:, :3, 3].copy()

    def local_trs(self) -> tuple[F64, F64, F64]:
        """Node-local rest ``translation (J, 3)``, ``rotation (J, 4) xyzw`` and ``scale (J, 3)``."""
        from service.geometry.quat import matrix_to_quat

        local = np.zeros_like(self.joint_world)
        for i, p in enumerate(self.parents.tolist()):
            local[i] = (
                self.joint_world[i] if p < 0 else np.linalg.inv(self.joint_world[p]) @ self.joint_world[i]
            )
        rot = matrix_to_quat(local[:, :3, :3])
        return local[:, :3, 3].copy(), np.asarray(rot, dtype=np.float64), np.ones((len(self.names), 3))

    def to_glb(self) -> bytes:
        """The rig as GLB bytes, via the service writer (:func:`~service.rigs.writer.write_rig_glb`)."""
        from service.rigs.writer import write_rig_glb

        t, r, s = self.local_trs()
        data: bytes = write_rig_glb(
            names=self.names,
            parents=self.parents,
            translations=t,
            rotations=r,
            scales=s,
            vertices=self.vertices,
            faces=self.faces,
            joints=self.joints,
            weights=self.weights,
        )
        return data

    def to_scene(self) -> Any:
        """The rig as an in-memory :class:`service.rigs.scene.Scene` (what a reader would return; no I/O)."""
        from service.rigs.scene import Scene, SkinnedMesh

        t, r, s = self.local_trs()
        mesh = SkinnedMesh(
            name="hand_mesh",
            node=len(self.names),
            vertices=self.vertices.copy(),
            faces=self.faces.copy(),
            joints=self.joints.copy(),
            weights=self.weights.copy(),
        )
        world = np.concatenate([self.joint_world, np.eye(4)[None]], axis=0)
        return Scene(
            format="glb",
            names=[*self.names, "hand_mesh"],
            parents=np.append(self.parents, -1).astype(np.int64),
            rest_translation=np.concatenate([t, np.zeros((1, 3))]),
            rest_rotation=np.concatenate([r, np.array([[0.0, 0.0, 0.0, 1.0]])]),
            rest_scale=np.concatenate([s, np.ones((1, 3))]),
            world_rest=world,
            meshes=[mesh],
            unit_to_metres=0.01 if self.unit == "cm" else 1.0,
            up_axis="z" if self.up == "z" else "y",
        )

    def write_glb(self, path: str) -> None:
        """Write :meth:`to_glb` to ``path`` (the only disk I/O of this module)."""
        with open(path, "wb") as fh:
            fh.write(self.to_glb())


# --------------------------------------------------------------------------------------------------- names
def _joint_names(naming: str, side: Side) -> dict[str, str]:
    """Map of generic keys (``wrist``, ``index_meta``, ``index0``..``index3``) to node names."""
    out: dict[str, str] = {}
    s = "l" if side == "left" else "r"
    if naming == "ue5":
        out["wrist"] = f"hand_{s}"
        for f in FINGERS:
            out[f"{f}_meta"] = f"{f}_metacarpal_{s}"
            for j in range(3):
                out[f"{f}{j}"] = f"{f}_0{j + 1}_{s}"
            out[f"{f}3"] = f"{f}_04_leaf_{s}"
    elif naming == "mixamo":
        side_w = "Left" if side == "left" else "Right"
        out["wrist"] = f"mixamorig:{side_w}Hand"
        for f in FINGERS:
            cap = f.capitalize()
            out[f"{f}_meta"] = f"mixamorig:{side_w}Hand{cap}0"
            for j in range(4):
                out[f"{f}{j}"] = f"mixamorig:{side_w}Hand{cap}{j + 1}"
    elif naming == "godot":
        S = s.upper()
        out["wrist"] = f"Wrist_{S}"
        for f in FINGERS:
            cap = "Little" if f == "pinky" else f.capitalize()
            out[f"{f}_meta"] = f"{cap}_Metacarpal_{S}"
            if f == "thumb":
                parts = ("Metacarpal", "Proximal", "Distal", "Tip")
            else:
                parts = ("Proximal", "Intermediate", "Distal", "Tip")
            for j in range(4):
                out[f"{f}{j}"] = f"{cap}_{parts[j]}_{S}"
    elif naming == "anonymous":
        pass  # numbered later
    else:
        raise ValueError(f"unknown naming {naming!r}; choose one of ue5, mixamo, godot, anonymous")
    return out


# --------------------------------------------------------------------------------------------------- sampling
def _sample_params(
    rng: np.random.Generator, style: str, curl: float, splay: float, hard_case_rate: float
) -> dict[str, Any]:
    u = rng.uniform
    p: dict[str, Any] = {"style": style}
    if style == "natural":
        prox = u(0.42, 0.55)
        width = u(0.75, 0.95)
        jit = 0.15
        width_frac = u(0.38, 0.46)
    elif style == "stubby":
        prox = u(0.22, 0.36)
        width = u(0.85, 1.1)
        jit = 0.2
        width_frac = u(0.42, 0.48)
    elif style == "long":
        prox = u(0.6, 0.85)
        width = u(0.6, 0.8)
        jit = 0.2
        width_frac = u(0.3, 0.42)
    elif style == "cartoon":
        prox = u(0.2, 1.0)
        width = u(0.6, 1.3)
        jit = 0.35
        width_frac = u(0.3, 0.48)
    else:
        raise ValueError(f"unknown style {style!r}; choose one of {', '.join(STYLES)} or 'random'")
    p["palm_width"] = width
    p["finger_width_frac"] = width_frac
    # phalanx ratios proximal : middle : distal ≈ 1 : 0.6 : 0.45 with jitter, per finger
    base = np.array([1.0, 0.6, 0.45])
    length_factor = {"middle": 1.0, "ring": u(0.9, 1.0), "pinky": u(0.68, 0.85), "index": u(0.88, 0.98)}
    phal: dict[str, list[float]] = {}
    for f in ("middle", "ring", "pinky", "index"):
        r = base * rng.uniform(1.0 - jit, 1.0 + jit, size=3)
        r[0] = 1.0
        phal[f] = (prox * length_factor[f] * r).tolist()
    tl = prox * u(0.8, 1.1)
    phal["thumb"] = [tl * u(0.75, 1.0), tl * u(0.55, 0.75), tl * u(0.45, 0.65)]
    p["phalanges"] = phal
    # ellipse width/thickness ratio per finger; a share of near-circular hard cases
    ratio = rng.uniform(1.15, 1.5, size=5)
    hard = rng.uniform(size=5) < hard_case_rate
    ratio[hard] = rng.uniform(1.05, 1.15, size=int(hard.sum()))
    p["ratio"] = ratio.tolist()
    # MCP arc (forward positions relative to the middle MCP at x = 1) and dorsal cupping
    p["mcp_x"] = {"index": u(0.94, 1.0), "middle": 1.0, "ring": u(0.93, 0.99), "pinky": u(0.8, 0.92)}
    p["mcp_y"] = {"index": u(-0.01, 0.01), "middle": 0.0, "ring": u(-0.03, 0.0), "pinky": u(-0.06, -0.01)}
    # splay (about the palm normal; + turns the finger towards the thumb side) and hinge roll tilt
    sp = np.radians
    p["splay"] = {
        "index": float(sp(u(2, 10)) * splay),
        "middle": float(sp(u(-3, 3)) * splay),
        "ring": float(-sp(u(2, 8)) * splay),
        "pinky": float(-sp(u(5, 15)) * splay),
    }
    p["roll"] = {f: float(sp(u(-6, 6))) for f in FINGERS}
    p["flex"] = {
        f: (np.radians(rng.uniform([-3, 0, 0], [18, 20, 15])) * curl).tolist()
        for f in ("middle", "ring", "pinky", "index")
    }
    p["flex"]["thumb"] = (np.radians(rng.uniform([0, 0, 0], [12, 18, 20])) * curl).tolist()
    # thumb: CMC position (fractions of palm length / half width), abduction, palmar pitch, opposition roll
    p["thumb_cmc"] = [u(0.08, 0.22), -u(0.02, 0.06), u(0.45, 0.75)]
    p["thumb_abduction"] = float(sp(u(25, 55)))
    p["thumb_pitch"] = float(sp(u(5, 30)))
    p["thumb_opposition"] = float(sp(u(30, 70)))
    p["thumb_width"] = u(1.0, 1.2)
    p["taper"] = u(0.65, 0.9)
    p["palm_thickness"] = u(1.2, 1.7)
    p["metacarpal_frac"] = u(0.1, 0.25)
    return p


# --------------------------------------------------------------------------------------------------- skeleton
def _skeleton(p: dict[str, Any]) -> tuple[F64, F64, F64, F64]:
    """Right hand in H: positions (21, 3), hinge axes (5, 3), section half-width (5,), thumb-side lateral."""
    pos = np.zeros((21, 3))
    bend = np.zeros((5, 3))
    half_w = np.zeros(5)
    n = np.array([0.0, 1.0, 0.0])
    fwd = np.array([1.0, 0.0, 0.0])
    spacing = p["palm_width"] / 4.0
    zpos = {"index": -1.5 * spacing, "middle": -0.5 * spacing, "ring": 0.5 * spacing, "pinky": 1.5 * spacing}
    for f_i, f in enumerate(FINGERS):
        lens = p["phalanges"][f]
        flex = p["flex"][f]
        if f != "thumb":
            x0 = np.array([p["mcp_x"][f], p["mcp_y"][f], zpos[f]])
            d0 = _rot(n, p["splay"][f]) @ fwd
            b_f = _unit(np.cross(n, d0))  # s × t with s = n, t = d0 → towards the thumb side (−z)
            b_f = _rot(d0, p["roll"][f]) @ b_f
            half_w[f_i] = spacing * p["finger_width_frac"]
        else:
            cx, cy, cz = p["thumb_cmc"]
            x0 = np.array([cx, cy, -cz * (p["palm_width"] / 2.0)])
            lateral = np.array([0.0, 0.0, -1.0])
            d0 = _rot(n, p["thumb_abduction"]) @ fwd  # towards the thumb side in the palm plane
            side_axis = _unit(np.cross(d0, n))  # horizontal, ⊥ d0
            d0 = _rot(side_axis, -p["thumb_pitch"]) @ d0  # pitched towards the palm (−y)
            if d0[1] > 0:
                d0 = _rot(side_axis, 2 * p["thumb_pitch"]) @ d0
            n_perp = _ortho(n, d0)
            lat_perp = _ortho(lateral, d0)
            rho = p["thumb_opposition"] + p["roll"][f]
            s_f = np.cos(rho) * n_perp + np.sin(rho) * lat_perp  # nail: dorsal, rolled outwards
            s_f = _ortho(s_f, d0)
            b_f = _unit(np.cross(s_f, d0))
            half_w[f_i] = spacing * p["finger_width_frac"] * p["thumb_width"]
        bend[f_i] = b_f
        h0 = 1 + 4 * f_i
        pos[h0] = x0
        t = d0
        angle = 0.0
        for j in range(3):
            angle += flex[j]
            t = _rot(b_f, angle) @ d0  # positive rotation about +b turns t towards −s (flexion)
            pos[h0 + j + 1] = pos[h0 + j] + lens[j] * t
    return pos, bend, half_w, np.array([0.0, 0.0, -1.0])


# --------------------------------------------------------------------------------------------------- mesh
class _MeshBuilder:
    def __init__(self) -> None:
        self.verts: list[F64] = []
        self.faces: list[I64] = []
        self.joints: list[I64] = []
        self.weights: list[F64] = []
        self.count = 0

    def add(self, v: F64, j: I64, w: F64) -> int:
        start = self.count
        self.verts.append(v)
        self.joints.append(j)
        self.weights.append(w)
        self.count += len(v)
        return start

    def tube(
        self,
        centers: F64,
        bs: F64,
        ss: F64,
        a: F64,
        c: F64,
        infl: list[tuple[tuple[int, ...], tuple[float, ...]]],
        k: int,
        start_cap: tuple[F64, tuple[tuple[int, ...], tuple[float, ...]]],
        end_cap: tuple[F64, tuple[tuple[int, ...], tuple[float, ...]]],
    ) -> None:
        """Rings (R, k) of ellipse points ``c + a cos φ b + c sin φ s``, closed by two apex vertices.

        (b, s, t) is right-handed, so quads (r, i), (r, i+1), (r+1, i) face outwards.
        """
        phi = 2 * np.pi * np.arange(k) / k
        cos, sin = np.cos(phi), np.sin(phi)
        rings = (
            centers[:, None, :]
            + (a[:, None, None] * cos[None, :, None]) * bs[:, None, :]
            + (c[:, None, None] * sin[None, :, None]) * ss[:, None, :]
        )
        nr = len(centers)
        jj = np.zeros((nr, k, 4), dtype=np.int64)
        ww = np.zeros((nr, k, 4))
        for r, (ids, wts) in enumerate(infl):
            jj[r, :, : len(ids)] = ids
            ww[r, :, : len(wts)] = wts
        base = self.add(rings.reshape(-1, 3), jj.reshape(-1, 4), ww.reshape(-1, 4))
        idx = base + np.arange(nr * k).reshape(nr, k)
        nxt = np.roll(idx, -1, axis=1)
        q0, q1, q2, q3 = idx[:-1], nxt[:-1], idx[1:], nxt[1:]
        tris = np.concatenate(
            [np.stack([q0, q1, q2], -1).reshape(-1, 3), np.stack([q1, q3, q2], -1).reshape(-1, 3)]
        )
        self.faces.append(tris)
        for cap, first in ((start_cap, True), (end_cap, False)):
            apex, (ids, wts) = cap
            jv = np.zeros((1, 4), dtype=np.int64)
            wv = np.zeros((1, 4))
            jv[0, : len(ids)] = ids
            wv[0, : len(wts)] = wts
            a_i = self.add(apex[None, :], jv, wv)
            ring = idx[0] if first else idx[-1]
            ring_n = np.roll(ring, -1)
            apex_col = np.full(k, a_i)
            fan = np.stack([ring_n, ring, apex_col], -1) if first else np.stack([ring, ring_n, apex_col], -1)
            self.faces.append(fan.astype(np.int64))

    def arrays(self) -> tuple[F64, I64, I64, F64]:
        return (
            np.concatenate(self.verts),
            np.concatenate(self.faces).astype(np.int64),
            np.concatenate(self.joints),
            np.concatenate(self.weights),
        )


def _finger_tube(
    mb: _MeshBuilder,
    x: F64,
    b_f: F64,
    half_w: float,
    ratio: float,
    taper: float,
    jids: tuple[int, int, int],
    k: int,
    stations: int,
) -> None:
    """Sweep one finger x0 → x3 (dome apex at x3); joint rings use the bisector frame."""
    t = _unit(x[1:] - x[:-1])  # (3, 3)
    lens = np.linalg.norm(x[1:] - x[:-1], axis=1)
    total = lens.sum()
    c_full = half_w / ratio
    centers: list[F64] = []
    tb: list[F64] = []
    params: list[float] = []  # arclength fraction for the taper
    infl: list[tuple[tuple[int, ...], tuple[float, ...]]] = []
    acc = 0.0
    dome = min(c_full * taper, 0.45 * lens[2])
    for j in range(3):
        if j < 2:
            dists = lens[j] * np.arange(stations) / stations
        else:
            dists = np.linspace(0.0, lens[2] - dome, stations + 1)
        for q, dist in enumerate(dists.tolist()):
            if q == 0 and j > 0:
                tt = _unit(t[j - 1] + t[j])
            else:
                tt = t[j]
            centers.append(x[j] + dist * t[j])
            tb.append(tt)
            params.append((acc + dist) / total)
            # LBS: blend over ±25% of a bone around the interior joints
            frac = dist / lens[j]
            if j > 0 and frac < 0.25:
                w_this = 0.5 + 2.0 * frac
                infl.append(((jids[j], jids[j - 1]), (w_this, 1.0 - w_this)))
            elif j < 2 and frac > 0.75:
                w_this = 0.5 + 2.0 * (1.0 - frac)
                infl.append(((jids[j], jids[j + 1]), (w_this, 1.0 - w_this)))
            else:
                infl.append(((jids[j],), (1.0,)))
        acc += lens[j]
    # dome: ellipsoidal cap of semi-length `dome` ending at x3
    d_center = x[3] - dome * t[2]
    n_dome = max(3, stations // 2)
    for q in range(1, n_dome):
        ang = (np.pi / 2) * q / n_dome
        centers.append(d_center + dome * np.sin(ang) * t[2])
        tb.append(t[2])
        params.append(-np.cos(ang))  # marker: scale by cos(ang) below
        infl.append(((jids[2],), (1.0,)))
    cs = np.array(centers)
    ts = np.array(tb)
    bs = np.array([_ortho(b_f, tt) for tt in ts])
    ss = _unit(np.cross(ts, bs))
    pr = np.array(params)
    scale = np.where(pr >= 0, 1.0 - (1.0 - taper) * np.clip(pr, 0, 1), 0.0)
    dome_rows = pr < 0
    scale[dome_rows] = taper * (-pr[dome_rows])
    a = half_w * scale
    c = c_full * scale
    start_apex = x[0] - 0.3 * c_full * t[0]
    mb.tube(
        cs,
        bs,
        ss,
        a,
        c,
        infl,
        k,
        (start_apex, ((jids[0],), (1.0,))),
        (x[3].copy(), ((jids[2],), (1.0,))),
    )


def _palm(mb: _MeshBuilder, pos: F64, half_w: F64, p: dict[str, Any], wrist_id: int, k: int) -> None:
    mcp = pos[[1, 5, 9, 13]]
    hw = float(np.max(np.abs(mcp[:, 2])) + 0.9 * np.max(half_w[:4]))
    c_avg = float(np.mean(half_w[:4] / np.array(p["ratio"][:4])))
    ht = max(c_avg * p["palm_thickness"], abs(p["thumb_cmc"][1]) + 0.5 * c_avg)
    x_end = float(np.max(mcp[:, 0]) + 0.35 * np.max(half_w[:4]))
    x_start = -0.12
    xs = np.linspace(x_start, x_end, 9)
    phi = 2 * np.pi * np.arange(k) / k
    e = 2.0 / 4.0
    cu = np.sign(np.cos(phi)) * np.abs(np.cos(phi)) ** e
    su = np.sign(np.sin(phi)) * np.abs(np.sin(phi)) ** e
    b_ax = np.array([0.0, 0.0, -1.0])
    s_ax = np.array([0.0, 1.0, 0.0])
    y_mid = -0.25 * ht
    rings = np.zeros((len(xs), k, 3))
    for r, xv in enumerate(xs):
        wide = hw * (0.85 + 0.15 * (xv - x_start) / (x_end - x_start))
        rings[r] = np.array([xv, y_mid, 0.0]) + (wide * cu)[:, None] * b_ax + (ht * su)[:, None] * s_ax
    nr = len(xs)
    jj = np.zeros((nr * k, 4), dtype=np.int64)
    jj[:, 0] = wrist_id
    ww = np.zeros((nr * k, 4))
    ww[:, 0] = 1.0
    base = mb.add(rings.reshape(-1, 3), jj, ww)
    idx = base + np.arange(nr * k).reshape(nr, k)
    nxt = np.roll(idx, -1, axis=1)
    q0, q1, q2, q3 = idx[:-1], nxt[:-1], idx[1:], nxt[1:]
    mb.faces.append(
        np.concatenate([np.stack([q0, q1, q2], -1).reshape(-1, 3), np.stack([q1, q3, q2], -1).reshape(-1, 3)])
    )
    for first in (True, False):
        xv = xs[0] - 0.02 if first else xs[-1] + 0.02
        jv = np.array([[wrist_id, 0, 0, 0]], dtype=np.int64)
        wv = np.array([[1.0, 0, 0, 0]])
        a_i = mb.add(np.array([[xv, y_mid, 0.0]]), jv, wv)
        ring = idx[0] if first else idx[-1]
        ring_n = np.roll(ring, -1)
        col = np.full(k, a_i)
        fan = np.stack([ring_n, ring, col], -1) if first else np.stack([ring, ring_n, col], -1)
        mb.faces.append(fan.astype(np.int64))


# --------------------------------------------------------------------------------------------------- public
def generate_hand(
    seed: int,
    *,
    side: Side | None = None,
    style: str = "random",
    hand_length: float | None = None,
    unit: str = "m",
    up: str = "y",
    pose: str = "t",
    tips: bool = True,
    metacarpals: bool = False,
    naming: Naming = "ue5",
    joint_orient: str = "identity",
    curl: float = 1.0,
    splay: float = 1.0,
    hard_case_rate: float = 0.05,
    ring_segments: int = 32,
    stations: int = 4,
    wrist_jitter_deg: float = 10.0,
) -> ProceduralHand:
    """Generate one hand rig, deterministically from ``seed`` and the keyword arguments.

    Args:
        seed: any int; the same seed and arguments give the same hand (bit for bit).
        side: ``"left"``/``"right"``; ``None`` picks one from the seed.
        style: ``"natural"``, ``"stubby"``, ``"long"``, ``"cartoon"`` or ``"random"`` (weighted draw).
        hand_length: wrist → middle fingertip in **metres** (before ``unit``); ``None`` draws log-uniformly
            from 0.05–2 m (centimetre-sized toys to giants).
        unit: ``"m"`` or ``"cm"`` (output numbers ×100).
        up: ``"y"`` (glTF) or ``"z"`` (3ds Max/Blender style; the Y-up result rotated +90° about X).
        pose: ``"t"`` (arm horizontal, palm down) or ``"a"`` (arm 45° down); the wrist gets a random extra
            rotation of up to ``wrist_jitter_deg``.
        tips: add tip joints (``*_04_leaf``); without them the tips still exist in ``rest_pos`` (on the skin).
        metacarpals: add a metacarpal joint for each long finger (between the wrist and the MCP).
        naming: node names: ``"ue5"`` (``index_01_r``), ``"mixamo"`` (``mixamorig:RightHandIndex1``; no
            metacarpals), ``"godot"`` (``Index_Proximal_R``) or ``"anonymous"`` (``joint07``: exercises the
            topological fallback).
        joint_orient: ``"identity"`` (world-aligned rest frames) or ``"bone"`` (each joint's local +Y along
            its bone, like Blender/glTF exports).
        curl, splay: scale the sampled rest curl (0–20° per joint) and MCP splay; 0 gives a flat hand.
        hard_case_rate: share of fingers with a near-circular section (ratio 1.05–1.15).
        ring_segments, stations: mesh resolution (vertices per ring, rings per bone); the default hand has
            about 2.5k vertices.
        wrist_jitter_deg: extra random rotation of the whole hand.

    Returns:
        A :class:`ProceduralHand`.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, 2031]))
    if side is None:
        side = "right" if rng.uniform() < 0.5 else "left"
    elif side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    if style == "random":
        style = str(rng.choice(np.array(STYLES), p=_STYLE_WEIGHTS))
    if unit not in _UNIT_SCALE:
        raise ValueError(f"unit must be 'm' or 'cm', got {unit!r}")
    if up not in ("y", "z") or pose not in ("t", "a") or joint_orient not in ("identity", "bone"):
        raise ValueError("up must be 'y'|'z', pose 't'|'a', joint_orient 'identity'|'bone'")
    if naming == "mixamo" and metacarpals:
        raise ValueError("Mixamo naming has no metacarpal joints")
    p = _sample_params(rng, style, curl, splay, hard_case_rate)
    if hand_length is None:
        hand_length = float(np.exp(rng.uniform(np.log(0.05), np.log(2.0))))
    p["hand_length_m"] = hand_length
    p["side"] = side
    pos, bend, half_w, _lat = _skeleton(p)
    ratio = np.array(p["ratio"])

    # ---- joints (generic keys → index)
    keys: list[str] = ["wrist"]
    parents: list[int] = [-1]
    jpos: list[F64] = [pos[0]]
    meta_idx = np.full(5, -1, dtype=np.int64)
    hand_joint = np.full(21, -1, dtype=np.int64)
    hand_joint[0] = 0
    frac = p["metacarpal_frac"]
    for f_i, f in enumerate(FINGERS):
        par = 0
        h0 = 1 + 4 * f_i
        if metacarpals and f != "thumb":
            keys.append(f"{f}_meta")
            parents.append(0)
            jpos.append(pos[0] + frac * (pos[h0] - pos[0]))
            meta_idx[f_i] = len(keys) - 1
            par = len(keys) - 1
        for j in range(4):
            if j == 3 and not tips:
                break
            keys.append(f"{f}{j}")
            parents.append(par)
            jpos.append(pos[h0 + j])
            hand_joint[h0 + j] = len(keys) - 1
            par = len(keys) - 1
    J = len(keys)

    # ---- mirror for the left hand (z → −z; b → −P b)
    P = np.diag([1.0, 1.0, -1.0])
    jp = np.array(jpos)
    if side == "left":
        pos = pos @ P
        jp = jp @ P
        bend = -(bend @ P)

    # ---- mesh in H
    mb = _MeshBuilder()
    k = int(ring_segments)
    _palm(mb, pos, half_w, p, 0, k)
    for f_i in range(5):
        h0 = 1 + 4 * f_i
        jids = (int(hand_joint[h0]), int(hand_joint[h0 + 1]), int(hand_joint[h0 + 2]))
        _finger_tube(
            mb,
            pos[h0 : h0 + 4],
            bend[f_i],
            float(half_w[f_i]),
            float(ratio[f_i]),
            p["taper"],
            jids,
            k,
            stations,
        )
    verts, faces, vj, vw = mb.arrays()
    vw = vw / vw.sum(axis=1, keepdims=True)

    # ---- global similarity: H → world
    if side == "right":
        G = np.column_stack([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])  # forward → −X, dorsal → +Y
    else:
        G = np.eye(3)  # forward → +X
    if pose == "a":
        down = np.radians(45.0) * (1 if side == "left" else -1)
        G = _rot(np.array([0.0, 0.0, 1.0]), -down) @ G
    jit_axis = _unit(rng.normal(size=3))
    G = G @ _rot(jit_axis, np.radians(rng.uniform(0, wrist_jitter_deg)))
    if up == "z":
        G = _rot(np.array([1.0, 0.0, 0.0]), np.pi / 2) @ G
    hand_len_h = float(np.linalg.norm(pos[4] - pos[0]))
    scale = hand_length / hand_len_h * _UNIT_SCALE[unit]
    origin = rng.uniform(-1.0, 1.0, size=3) * 0.5 * _UNIT_SCALE[unit]
    T = np.eye(4)
    T[:3, :3] = scale * G
    T[:3, 3] = origin

    def tf(x: F64) -> F64:
        out: F64 = x @ (scale * G).T + origin
        return out

    rest_pos = tf(pos)
    bend_w = _unit(bend @ G.T)
    verts_w = tf(verts)
    jp_w = tf(jp)

    # ---- joint world matrices
    jw = np.zeros((J, 4, 4))
    jw[:, 3, 3] = 1.0
    jw[:, :3, 3] = jp_w
    jw[:, :3, :3] = np.eye(3)
    if joint_orient == "bone":
        children: dict[int, list[int]] = {}
        for i, par in enumerate(parents):
            children.setdefault(par, []).append(i)
        for i in range(J):
            kids = children.get(i, [])
            if kids:
                y_ax = _unit(jp_w[kids[-1]] - jp_w[i])
            elif parents[i] >= 0:
                y_ax = _unit(jp_w[i] - jp_w[parents[i]])
            else:
                y_ax = np.array([0.0, 1.0, 0.0])
            roll = rng.uniform(0, 2 * np.pi)
            ref = _ortho(_unit(rng.normal(size=3)), y_ax)
            x_ax = _rot(y_ax, roll) @ ref
            z_ax = np.cross(x_ax, y_ax)
            jw[i, :3, :3] = np.column_stack([x_ax, y_ax, z_ax])

    names_map = _joint_names(naming, side)
    names = [names_map[k_] for k_ in keys] if naming != "anonymous" else [f"joint{i:02d}" for i in range(J)]
    p_out = {k_: (v.tolist() if isinstance(v, np.ndarray) else v) for k_, v in p.items()}
    p_out.update(unit=unit, up=up, pose=pose, tips=tips, metacarpals=metacarpals, naming=naming)
    return ProceduralHand(
        seed=int(seed),
        side=side,
        style=style,
        rest_pos=rest_pos,
        bend_axes=bend_w,
        names=names,
        parents=np.array(parents, dtype=np.int64),
        joint_world=jw,
        hand_joint=hand_joint,
        metacarpal=meta_idx,
        vertices=verts_w,
        faces=faces,
        joints=vj,
        weights=vw,
        ratio=ratio,
        unit=unit,
        up=up,
        pose=pose,
        transform=T,
        params=p_out,
    )


def sample_hands(n: int, seed: int = 0, **style: Any) -> Iterator[ProceduralHand]:
    """``n`` hands from seeds ``seed, seed + 1, ...`` (same keyword arguments as :func:`generate_hand`).

    Lazy: one hand at a time (a natural hand takes a few milliseconds).
    """
    for i in range(int(n)):
        yield generate_hand(int(seed) + i, **style)
