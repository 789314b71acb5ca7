"""Automatic twist-bend-splay annotation (method-spec §2.2 ray fan, §2.5 fallbacks) and mesh fingertips.

The §2.2 tool, without its GUI and with two documented changes:

* the fan basis uses the rig's palm normal ``n_palm`` (§2.8) instead of the code's world (0, 1, 0), so
  Z-up, A-pose and arbitrarily oriented hands behave like the Mixamo T-pose;
* the sign of s is fixed automatically (§2.5 item 1): long fingers flip s when ``s · n_palm < 0``; the
  thumb uses a direction *away from the palm* (``n_palm`` plus the palm-centre → thumb direction, both
  orthogonalised against the thumb's twist), because an opposed thumb's nail faces sideways.

A ray that misses the skin does not stop anything (the original tool raised): misses are counted in the
diagnostics, caliper widths use the hits, and a finger with too few hits falls back to the §2.5 skeleton
rule with a warning.

Ray queries go through trimesh's Embree wrapper (``embreex``, ``trimesh.ray.ray_pyembree``) when it imports,
else through :class:`NumpyRayCaster` (trimesh's own fallback needs ``rtree``, which we do not depend on):
exact, but O(rays × triangles) — see docs/rigs.md for the measured cost.

The ray fan's bend axis is one estimate of the finger's hinge among several: :mod:`service.rigs.hinges`
adds the rig's joint orientation, its stored animations and the rest curl plane, and
:func:`annotate_positions` keeps the one :func:`~service.rigs.hinges.choose_hinge` picks, recording which
in each finger's diagnostics (``source``, ``hinges``; docs/rigs.md "Hinge axes").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from service.rigs.hinges import (
    MIN_CONFIDENCE,
    HingeChoice,
    HingeEvidence,
    all_estimates,
    angle_deg,
    choose_hinge,
    hinge_evidence,
)
from service.rigs.partial import complete_bend, complete_positions

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

N_RAYS = 360
HALF_WINDOW = 15  # ± degrees around the perpendicular of the widest caliper direction (§2.2 step 5)
MIN_HIT_RATIO = 0.5  # below this the mesh answer is not trusted → skeleton rule
WARN_HIT_RATIO = 0.95
WARN_WIDTH_RATIO = 1.08  # nearly circular section: warn
# When the caliper step is not trusted, the window is centred on the skeleton rule's splay (§2.2 step 7 with
# the §2.5 rule as the preset): always below NO_CALIPER_RATIO; below WEAK_WIDTH_RATIO when a long finger's
# mesh answer is more than WEAK_DEVIATION_DEG from the rule; at any ratio beyond MAX_PRIOR_DEVIATION_DEG.
NO_CALIPER_RATIO = 1.06
WEAK_WIDTH_RATIO = 1.15
WEAK_DEVIATION_DEG = 15.0
MAX_PRIOR_DEVIATION_DEG = 40.0
PRIOR_WINDOW = {"long": 15, "thumb": 30}  # half-widths (degrees) of the prior-centred window
WARN_SCORE = 0.9  # normal alignment of the chosen splay ray
THUMB_ROLL_DEG = 70.0  # §2.5 skeleton rule: the thumb frame rolled about its twist (60–90°)
CURL_MIN_DEG = 10.0  # a finger whose first two bones bend more than this uses the curl plane (§2.5)

AnnotationMode = Literal["mesh", "skeleton", "override"]

_embree: Any
try:  # pragma: no cover - depends on the wheel
    from trimesh.ray import ray_pyembree as _embree

    _embree.RayMeshIntersector  # noqa: B018
    HAS_EMBREE = True
except Exception:  # pragma: no cover
    _embree = None
    HAS_EMBREE = False


def _unit(v: F64) -> F64:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    out: F64 = v / np.where(n > 0, n, 1.0)
    return out


def _ortho(v: F64, t: F64) -> F64:
    return _unit(v - np.dot(v, t) * t)


def rotate_about(v: F64, axis: F64, angle: float) -> F64:
    """Rotate vector ``v`` about unit ``axis`` by ``angle`` radians (right hand rule)."""
    a = _unit(np.asarray(axis, dtype=np.float64))
    out: F64 = (
        v * math.cos(angle) + np.cross(a, v) * math.sin(angle) + a * np.dot(a, v) * (1 - math.cos(angle))
    )
    return out


# --------------------------------------------------------------------------------------------------- meshes
def _norm(v: F64) -> F64:
    out: F64 = np.sqrt(np.einsum("...i,...i->...", v, v))
    return out


def smooth_vertex_normals(vertices: F64, faces: I64) -> F64:
    """``(V, 3)`` angle-weighted vertex normals (§2.2 step 6), unit (zero for unreferenced vertices)."""
    tri = vertices[faces]  # (F, 3, 3)
    edges = np.stack(
        [tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], axis=1
    )  # (F, 3, 3)
    lengths = _norm(edges)  # (F, 3)
    fn = np.cross(edges[:, 0], -edges[:, 2])
    fl = _norm(fn)
    fn = fn / np.where(fl > 0, fl, 1.0)[:, None]
    prev = np.roll(edges, 1, axis=1)  # corner c lies between edge c (outgoing) and edge c-1 (incoming)
    denom = lengths * np.roll(lengths, 1, axis=1)
    cosang = -np.einsum("fci,fci->fc", edges, prev) / np.where(denom > 0, denom, 1.0)
    ang = np.arccos(np.clip(cosang, -1.0, 1.0))  # (F, 3)
    idx = faces.reshape(-1)
    contrib = (fn[:, None, :] * ang[:, :, None]).reshape(-1, 3)
    normals: F64 = np.zeros((len(vertices), 3))
    for k in range(3):
        normals[:, k] = np.bincount(idx, weights=contrib[:, k], minlength=len(vertices))
    nl = _norm(normals)
    out: F64 = normals / np.where(nl > 0, nl, 1.0)[:, None]
    return out


@dataclass
class SkinSoup:
    """Every skinned mesh of a scene merged: vertices, faces, normals and per-vertex node weights."""

    vertices: F64
    faces: I64
    normals: F64
    joints: I64
    weights: F64

    @classmethod
    def from_meshes(cls, meshes: Sequence[Any]) -> SkinSoup | None:
        vs, fs, js, ws = [], [], [], []
        off = 0
        for m in meshes:
            v = np.asarray(m.vertices, dtype=np.float64)
            f = np.asarray(m.faces, dtype=np.int64)
            if len(v) == 0 or len(f) == 0:
                continue
            vs.append(v)
            fs.append(f + off)
            js.append(np.asarray(m.joints, dtype=np.int64))
            ws.append(np.asarray(m.weights, dtype=np.float64))
            off += len(v)
        if not vs:
            return None
        v = np.concatenate(vs)
        f = np.concatenate(fs)
        ok = np.all(np.isfinite(v), axis=1)
        f = f[np.all(ok[f], axis=1)]
        return cls(v, f, smooth_vertex_normals(v, f), np.concatenate(js), np.concatenate(ws))

    def sub(self, nodes: Sequence[int], min_weight: float = 0.0) -> FingerMesh | None:
        """Faces whose three vertices all carry weight > ``min_weight`` on ``nodes`` (§2.2 step 1)."""
        ids = np.asarray(list(nodes), dtype=np.int64)
        mask = np.zeros(int(max(self.joints.max(initial=0), ids.max(initial=0))) + 1, dtype=bool)
        mask[ids[ids >= 0]] = True
        w = np.where(mask[np.clip(self.joints, 0, None)] & (self.joints >= 0), self.weights, 0.0).sum(axis=1)
        keep = w > min_weight
        faces = self.faces[np.all(keep[self.faces], axis=1)]
        if len(faces) < 8:
            return None
        return FingerMesh(self.vertices, faces, self.normals)


class NumpyRayCaster:
    """First-hit ray casting without Embree: vectorised Möller–Trumbore over all (ray, triangle) pairs.

    trimesh's own fallback (``ray_triangle``) needs ``rtree``, which the service does not depend on. This
    one is exact in float64 and costs O(rays × triangles); for a fan (one origin, coplanar rays) only the
    triangles crossing the fan's plane are tested, which makes it a few ms per finger.
    """

    def __init__(self, vertices: F64, faces: I64, chunk: int = 2_000_000) -> None:
        tri = vertices[faces]
        self.v0 = tri[:, 0]
        self.e1 = tri[:, 1] - tri[:, 0]
        self.e2 = tri[:, 2] - tri[:, 0]
        self.chunk = chunk

    def intersects_id(
        self, origins: F64, dirs: F64, multiple_hits: bool = False, return_locations: bool = True
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], F64]:
        v0, e1, e2, index = self.v0, self.e1, self.e2, None
        if len(dirs) > 2 and np.allclose(origins, origins[0]):
            # a fan: only triangles crossing its plane can be hit
            n = np.cross(dirs[0], dirs[len(dirs) // 4])
            if np.linalg.norm(n) > 1e-9 and np.all(np.abs(dirs @ n) < 1e-9 * np.linalg.norm(n) + 1e-12):
                d0 = (v0 - origins[0]) @ n
                d1 = d0 + e1 @ n
                d2 = d0 + e2 @ n
                lo = np.minimum(np.minimum(d0, d1), d2)
                hi = np.maximum(np.maximum(d0, d1), d2)
                index = np.flatnonzero((lo <= 0) & (hi >= 0))
                v0, e1, e2 = v0[index], e1[index], e2[index]
        n_tri = len(v0)
        step = max(1, self.chunk // max(n_tri, 1))
        best_t = np.full(len(dirs), np.inf)
        best_f = np.full(len(dirs), -1, dtype=np.int64)
        for a in range(0, len(dirs), step):
            d = dirs[a : a + step, None, :]
            o = origins[a : a + step, None, :]
            p = np.cross(d, e2[None])
            det = np.sum(e1[None] * p, axis=-1)
            ok = np.abs(det) > 1e-300
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            tv = o - v0[None]
            u = np.sum(tv * p, axis=-1) * inv
            q = np.cross(tv, e1[None])
            v = np.sum(d * q, axis=-1) * inv
            t = np.sum(e2[None] * q, axis=-1) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-12)
            t = np.where(hit, t, np.inf)
            j = np.argmin(t, axis=1)
            tj = t[np.arange(len(t)), j]
            best_t[a : a + step] = tj
            best_f[a : a + step] = np.where(np.isfinite(tj), j, -1)
        rays = np.flatnonzero(best_f >= 0)
        loc = origins[rays] + best_t[rays, None] * dirs[rays]
        tris = best_f[rays] if index is None else index[best_f[rays]]
        return tris.astype(np.int64), rays.astype(np.int64), loc


class FingerMesh:
    """A triangle subset with smooth normals and a first-hit ray caster (Embree when available).

    For a fan (one origin, coplanar rays) only the triangles crossing the fan's plane are handed to the
    caster, which keeps the Embree BVH (or the numpy brute force) small.
    """

    def __init__(self, vertices: F64, faces: I64, normals: F64) -> None:
        used = np.unique(faces)
        remap = np.full(len(vertices), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        self.vertices = vertices[used]
        self.faces = remap[faces]
        self.normals = normals[used]
        self.engine = "embree" if HAS_EMBREE and _embree is not None else "numpy"
        self._full: Any = None

    def _caster(self, faces: I64) -> Any:
        if self.engine == "embree":
            import trimesh

            mesh = trimesh.Trimesh(self.vertices, faces, process=False, validate=False)
            return _embree.RayMeshIntersector(mesh)
        return NumpyRayCaster(self.vertices, faces)

    def _fan_faces(self, origins: F64, dirs: F64) -> NDArray[np.int64] | None:
        if len(dirs) <= 2 or not np.allclose(origins, origins[0]):
            return None
        n = np.cross(dirs[0], dirs[len(dirs) // 4])
        nn = float(np.linalg.norm(n))
        if nn < 1e-9 or not np.all(np.abs(dirs @ n) < 1e-9 * nn + 1e-12):
            return None
        d = (self.vertices - origins[0]) @ n
        df = d[self.faces]
        return np.flatnonzero((df.min(axis=1) <= 0) & (df.max(axis=1) >= 0))

    def first_hits(self, origins: F64, dirs: F64) -> tuple[F64, F64, NDArray[np.bool_]]:
        """First hit per ray: ``points (R, 3)``, interpolated unit ``normals (R, 3)``, ``hit (R,)``."""
        import trimesh

        n = len(dirs)
        pts = np.zeros((n, 3))
        nrm = np.zeros((n, 3))
        hit = np.zeros(n, dtype=bool)
        subset = self._fan_faces(origins, dirs)
        if subset is not None:
            if len(subset) == 0:
                return pts, nrm, hit
            caster = self._caster(self.faces[subset])
        else:
            if self._full is None:
                self._full = self._caster(self.faces)
            caster = self._full
        tri, ray, loc = caster.intersects_id(origins, dirs, multiple_hits=False, return_locations=True)
        if len(ray) == 0:
            return pts, nrm, hit
        ray = np.asarray(ray, dtype=np.int64)
        tri = np.asarray(tri, dtype=np.int64)
        if subset is not None:
            tri = subset[tri]
        loc = np.asarray(loc, dtype=np.float64)
        # keep the nearest hit per ray (the intersectors already do, this guards duplicates)
        order = np.lexsort((np.linalg.norm(loc - origins[ray], axis=1), ray))
        ray, tri, loc = ray[order], tri[order], loc[order]
        first = np.ones(len(ray), dtype=bool)
        first[1:] = ray[1:] != ray[:-1]
        ray, tri, loc = ray[first], tri[first], loc[first]
        corners = self.vertices[self.faces[tri]]
        bary = trimesh.triangles.points_to_barycentric(corners, loc)  # type: ignore[no-untyped-call]
        bary = np.where(np.isfinite(bary), bary, 1.0 / 3.0)
        nn = np.einsum("rk,rkc->rc", bary, self.normals[self.faces[tri]])
        pts[ray] = loc
        nrm[ray] = _unit(nn)
        hit[ray] = True
        return pts, nrm, hit


# --------------------------------------------------------------------------------------------------- ray fan
@dataclass
class FanResult:
    """The §2.2 ray fan at one finger's DIP/IP: the chosen splay ray and the evidence."""

    splay: F64  # (3,) unit, sign not yet fixed
    hit_ratio: float
    width_ratio: float  # caliper width of the widest direction / width of its perpendicular
    score: float  # normal · ray of the chosen splay ray
    widest: int
    splay_index: int
    window: str = "caliper"  # "caliper" (§2.2 step 5) | "prior" (centred on the skeleton rule's splay)
    dirs: F64 = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    normals: F64 = field(default_factory=lambda: np.zeros((0, 3)), repr=False)
    hit: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool), repr=False)


def _best(res: FanResult, cand: NDArray[np.int64]) -> tuple[int, float] | None:
    scores = np.where(res.hit[cand], np.sum(res.normals[cand] * res.dirs[cand], axis=1), -np.inf)
    if not np.isfinite(scores).any():
        return None
    best = int(np.argmax(scores))
    return int(cand[best]), float(scores[best])


def ray_fan(mesh: FingerMesh, origin: F64, t: F64, ref: F64) -> FanResult | None:
    """Steps 3-6 of §2.2 at ``origin`` with twist ``t``; ``ref`` (n_palm) replaces the code's (0, 1, 0).

    Returns None when fewer than :data:`MIN_HIT_RATIO` of the rays hit or no splay candidate hits.
    """
    px = np.cross(t, ref)
    if np.linalg.norm(px) < 1e-6:  # finger along the reference: any perpendicular
        px = np.cross(t, np.eye(3)[int(np.argmin(np.abs(t)))])
    px = _unit(px)
    py = _unit(np.cross(t, px))
    theta = 2 * np.pi * np.arange(N_RAYS) / N_RAYS
    dirs = np.cos(theta)[:, None] * px + np.sin(theta)[:, None] * py
    origins = np.broadcast_to(origin, dirs.shape).copy()
    pts, nrm, hit = mesh.first_hits(origins, dirs)
    hit_ratio = float(hit.mean())
    if hit_ratio < MIN_HIT_RATIO:
        return None
    rel = pts[hit] - origin
    proj = rel @ dirs[: N_RAYS // 2].T  # (H, 180)
    width = proj.max(axis=0) - proj.min(axis=0)
    widest = int(np.argmax(width))
    perp = width[(widest + 90) % 180]
    width_ratio = float(width[widest] / perp) if perp > 0 else float("inf")
    res = FanResult(np.zeros(3), hit_ratio, width_ratio, -1.0, widest, -1, "caliper", dirs, nrm, hit)
    cand = (widest + 90 + np.arange(-HALF_WINDOW, HALF_WINDOW + 1)) % N_RAYS
    cand = np.concatenate([cand, (cand + 180) % N_RAYS])
    got = _best(res, cand)
    if got is None:
        return None
    res.splay_index, res.score = got
    res.splay = dirs[got[0]].copy()
    return res


def reselect_near(res: FanResult, prior: F64, half_window: int) -> FanResult | None:
    """§2.2 step 7 with the skeleton rule as the preset: candidates within ±``half_window``° of ``prior``."""
    centre = int(np.argmax(res.dirs @ prior))
    cand = (centre + np.arange(-half_window, half_window + 1)) % N_RAYS
    # a weak section cannot outvote the rule: the normal score is blended with the closeness to the prior
    align = np.where(res.hit[cand], np.sum(res.normals[cand] * res.dirs[cand], axis=1), -np.inf)
    blended = align + res.dirs[cand] @ prior
    if not np.isfinite(blended).any():
        return None
    best = int(np.argmax(blended))
    idx = int(cand[best])
    return replace(res, splay=res.dirs[idx].copy(), splay_index=idx, score=float(align[best]), window="prior")


# --------------------------------------------------------------------------------------------------- rules
def palm_centre(rest_pos: F64) -> F64:
    """Mean of the wrist and the four long-finger MCPs (hand order rows 0, 1, 5, 9, 13)."""
    out: F64 = rest_pos[[0, 1, 5, 9, 13]].mean(axis=0)
    return out


def dorsal_reference(rest_pos: F64, n_palm: F64, finger: int) -> F64:
    """The direction s must agree with (§2.5 item 1): n_palm, or for the thumb "away from the palm"."""
    x = rest_pos[1 + 4 * finger : 5 + 4 * finger]
    t = _unit(x[3] - x[2])
    if finger != 4:
        return _ortho(n_palm, t)
    away = _ortho(x[2] - palm_centre(rest_pos), t)
    return _ortho(_ortho(n_palm, t) + away, t)


def skeleton_bend(rest_pos: F64, n_palm: F64, finger: int, thumb_roll_deg: float = THUMB_ROLL_DEG) -> F64:
    """§2.5 item 3: a bend axis from the skeleton alone (unit, with s = t × b dorsal)."""
    x = rest_pos[1 + 4 * finger : 5 + 4 * finger]
    t = _unit(x[3] - x[2])
    s0 = _ortho(n_palm, t)
    if finger == 4:
        away = _ortho(x[2] - palm_centre(rest_pos), t)
        roll = math.radians(thumb_roll_deg)
        cands = [rotate_about(s0, t, roll), rotate_about(s0, t, -roll)]
        s = max(cands, key=lambda c: float(np.dot(c, away)))
        return _unit(np.cross(s, t))
    b = _unit(np.cross(s0, t))
    t0, t1 = _unit(x[1] - x[0]), _unit(x[2] - x[1])
    curl = np.cross(t0, t1)
    if np.linalg.norm(curl) > math.sin(math.radians(CURL_MIN_DEG)):
        bc = _ortho(_unit(curl), t)
        if abs(float(np.dot(bc, b))) > math.cos(math.radians(45.0)):
            b = bc if np.dot(bc, b) > 0 else -bc
    return b


def splay_rotation(bend: F64, t: F64, degrees: float) -> F64:
    """The bend axis rotated about the twist axis ``t`` by ``degrees`` (the API's per-finger override)."""
    b = _ortho(bend, _unit(t))
    return _unit(rotate_about(b, _unit(t), math.radians(degrees)))


@dataclass
class FingerDiagnostics:
    """How one finger's bend axis was found.

    ``mode``: what the §2.2 step did (``"mesh"`` | ``"skeleton"`` | ``"override"``); ``source``: which hinge
    estimate the bend axis in use came from (:data:`service.rigs.hinges.SOURCES`, or ``"a+b"`` for the
    confidence-weighted mean of two that agree; None in records written before estimates were compared,
    meaning the mesh/skeleton answer); ``hinges``: per estimate its angle to the axis in use, its confidence
    and evidence (:meth:`service.rigs.hinges.HingeChoice.to_dict`).
    """

    mode: str  # "mesh" | "skeleton" | "override"
    hit_ratio: float | None = None
    width_ratio: float | None = None
    score: float | None = None
    flipped: bool | None = None
    splay_rotation_deg: float = 0.0
    window: str | None = None
    source: str | None = None
    hinges: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "mode": self.mode,
            "hit_ratio": self.hit_ratio,
            "width_ratio": None if self.width_ratio is None else float(min(self.width_ratio, 1e6)),
            "score": self.score,
            "flipped": self.flipped,
            "splay_rotation_deg": self.splay_rotation_deg,
            "window": self.window,
        }
        if self.source is not None:
            out["source"] = self.source
        if self.hinges is not None:
            out["hinges"] = self.hinges
        return out


@dataclass
class HandAnnotation:
    """One bend axis per finger ``(5, 3)`` (at the DIP/IP) with per-finger diagnostics and warnings."""

    bend: F64
    fingers: list[FingerDiagnostics]
    warnings: list[str] = field(default_factory=list)
    engine: str | None = None
    hinges: list[HingeChoice] = field(default_factory=list)  # per finger: every estimate and the choice

    @property
    def mode(self) -> str:
        """``mesh``, ``skeleton`` or ``mixed`` over the fingers the hand has (absent ones left out)."""
        modes = {f.mode for f in self.fingers if f.mode != "absent"}
        return modes.pop() if len(modes) == 1 else "mixed"


FINGER_NAMES = ("middle", "ring", "pinky", "index", "thumb")


def annotate_positions(
    rest_pos: F64,
    n_palm: F64,
    finger_meshes: Sequence[FingerMesh | None],
    *,
    side_label: str = "",
    hand_mesh: FingerMesh | None = None,
    evidence: HingeEvidence | None = None,
    absent: Sequence[int] = (),
) -> HandAnnotation:
    """Annotate the five fingers of one hand from rest positions ``(21, 3)`` and per-finger sub-meshes.

    ``absent``: fingers the hand lacks (their rows hold stand-ins, :mod:`service.rigs.partial`): no rays,
    no warnings, mode ``"absent"``, the bend axis from the fingers present (:func:`~service.rigs.partial.
    complete_bend`).

    The §2.2 ray fan (§2.5 skeleton rule without a usable skin) gives each finger's mesh estimate; with
    ``evidence`` (:func:`service.rigs.hinges.hinge_evidence`: the rig's joint orientation and stored motion)
    the bend axis is then chosen among the estimates by :func:`service.rigs.hinges.choose_hinge`, and each
    finger's diagnostics say which (``source``) and how the others compared (``hinges``). Without it the
    choice is among the rest-pose estimates only (the mesh/skeleton answer and the curl plane).
    """
    bend = np.zeros((5, 3))
    diags: list[FingerDiagnostics] = []
    warns: list[str] = []
    engine = None
    label = f"{side_label} " if side_label else ""
    for f in range(5):
        if f in absent:
            bend[f] = skeleton_bend(rest_pos, n_palm, f)  # replaced below, from the fingers present
            diags.append(FingerDiagnostics("absent"))
            continue
        x = rest_pos[1 + 4 * f : 5 + 4 * f]
        t = _unit(x[3] - x[2])
        ref = dorsal_reference(rest_pos, n_palm, f)
        mesh = finger_meshes[f] if f < len(finger_meshes) else None
        res = ray_fan(mesh, x[2], t, n_palm) if mesh is not None else None
        if (res is None or res.hit_ratio < WARN_HIT_RATIO) and hand_mesh is not None:
            alt = ray_fan(hand_mesh, x[2], t, n_palm)  # the finger's own skin has holes: use the hand's
            if alt is not None and (res is None or alt.hit_ratio > res.hit_ratio):
                res, mesh = alt, hand_mesh
        if mesh is not None:
            engine = mesh.engine
        if res is None:
            bend[f] = skeleton_bend(rest_pos, n_palm, f)
            diags.append(FingerDiagnostics("skeleton"))
            why = "no skin bound to it" if mesh is None else "too few ray hits on its skin"
            warns.append(f"{label}{FINGER_NAMES[f]}: {why}; bend axis from the skeleton (§2.5)")
            continue
        s_prior = _unit(np.cross(t, skeleton_bend(rest_pos, n_palm, f)))
        s = res.splay if np.dot(res.splay, ref) >= 0 else -res.splay
        deviation = math.degrees(math.acos(float(np.clip(np.dot(s, s_prior), -1.0, 1.0))))
        distrust = res.width_ratio < NO_CALIPER_RATIO or (
            f < 4
            and (
                deviation > MAX_PRIOR_DEVIATION_DEG
                or (res.width_ratio < WEAK_WIDTH_RATIO and deviation > WEAK_DEVIATION_DEG)
            )
        )
        if distrust:
            again = reselect_near(res, s_prior, PRIOR_WINDOW["thumb" if f == 4 else "long"])
            if again is not None:
                if res.width_ratio >= NO_CALIPER_RATIO:
                    warns.append(
                        f"{label}{FINGER_NAMES[f]}: the mesh splay axis was {deviation:.0f}° from the "
                        "skeleton's; "
                        "searched near the skeleton's instead"
                    )
                res = again
        s = res.splay
        flipped = bool(np.dot(s, ref) < 0)
        if flipped:
            s = -s
        bend[f] = _unit(np.cross(s, t))
        diags.append(
            FingerDiagnostics("mesh", res.hit_ratio, res.width_ratio, res.score, flipped, window=res.window)
        )
        if res.hit_ratio < WARN_HIT_RATIO:
            warns.append(
                f"{label}{FINGER_NAMES[f]}: only {res.hit_ratio:.0%} of the annotation rays hit the skin"
            )
        if res.width_ratio < WARN_WIDTH_RATIO:
            warns.append(
                f"{label}{FINGER_NAMES[f]}: nearly circular section (width/thickness {res.width_ratio:.2f}); "
                "the splay axis is uncertain, consider an override"
            )
        if res.score < WARN_SCORE:
            warns.append(
                f"{label}{FINGER_NAMES[f]}: poor normal alignment ({res.score:.2f}) at the splay ray"
            )
    choices = choose_hinges(rest_pos, n_palm, bend, diags, evidence, warns, label, absent)
    if absent:
        bend[:] = complete_bend(bend, absent)
    return HandAnnotation(bend, diags, warns, engine, choices)


def choose_hinges(
    rest_pos: F64,
    n_palm: F64,
    bend: F64,
    diags: Sequence[FingerDiagnostics],
    evidence: HingeEvidence | None,
    warns: list[str],
    label: str = "",
    absent: Sequence[int] = (),
) -> list[HingeChoice]:
    """Replace ``bend (5, 3)`` in place by the chosen hinge estimates (``hinges.choose_hinge``, docs/rigs.md
    "Hinge axes") and record the choice in ``diags``; a warning where the rig's joint orientation
    was consistent but too far from the mesh to be used. Returns the choices (every estimate per finger)."""
    refs = np.array([dorsal_reference(rest_pos, n_palm, f) for f in range(5)])
    per = all_estimates(rest_pos, refs, bend, diags, evidence)
    choices = []
    for f in range(5):
        choice = choose_hinge(per[f])
        choices.append(choice)
        if f in absent:
            continue
        if choice.source not in ("mesh", "skeleton"):
            bend[f] = choice.axis
        diags[f].source = choice.source
        diags[f].hinges = choice.to_dict()["estimates"]
        orient = per[f].get("orientation")
        base = per[f].get("mesh") or per[f]["skeleton"]
        if (
            orient is not None
            and orient.axis is not None
            and base.axis is not None
            and orient.confidence >= MIN_CONFIDENCE
            and choice.source == base.source
        ):
            axis = orient.detail.get("local_axis")
            warns.append(
                f"{label}{FINGER_NAMES[f]}: the joint orientation's hinge ({axis}) is "
                f"{angle_deg(orient.axis, base.axis):.0f}° from the mesh's; the mesh's is used"
            )
    return choices


# --------------------------------------------------------------------------------------------------- tips
def mesh_tip(mesh: FingerMesh | None, dip: F64, pip: F64) -> F64 | None:
    """The skin point along the last bone from the DIP (§1.2 substitute), or None when no sane hit."""
    if mesh is None:
        return None
    seg = dip - pip
    length = float(np.linalg.norm(seg))
    if length <= 0:
        return None
    t = seg / length
    pts, _n, hit = mesh.first_hits(dip[None, :], t[None, :])
    if not hit[0]:
        return None
    d = float(np.linalg.norm(pts[0] - dip))
    if not (0.2 * length <= d <= 3.0 * length):
        return None
    out: F64 = pts[0]
    return out


def extrapolated_tip(dip: F64, pip: F64, factor: float = 0.8) -> F64:
    """DIP + ``factor`` × the last bone (PIP → DIP)."""
    out: F64 = dip + factor * (dip - pip)
    return out


# -------------------------------------------------------------------------------------------- scene level
def finger_meshes(
    scene: Any, mapping: Any, soup: SkinSoup | None
) -> tuple[list[FingerMesh | None], FingerMesh | None]:
    """Per-finger sub-meshes (skin weighted to the finger's nodes) and the whole-hand sub-mesh."""
    if soup is None:
        return [None] * 5, None
    per = [soup.sub(mapping.finger_nodes(f, scene)) for f in range(5)]
    hand = soup.sub(mapping.hand_nodes(scene))
    return per, hand


def distal_apex(soup: SkinSoup | None, dip_node: int, dip: F64, pip: F64) -> F64 | None:
    """The apex of the distal skin: among the vertices mostly bound to the DIP and within 60° of the last
    bone, the one farthest along a direction that starts as the last bone (PIP → DIP) and is re-aimed at the
    previous answer until it settles (a fixed point is where the skin faces away from the DIP: the tip).

    On a curled finger this finds the fingertip, where a ray along the middle phalanx would leave the distal
    phalanx on its pulp side.
    """
    if soup is None:
        return None
    seg = dip - pip
    length = float(np.linalg.norm(seg))
    if length <= 0:
        return None
    w = np.where(soup.joints == dip_node, soup.weights, 0.0).sum(axis=1)
    cand = soup.vertices[w >= 0.5]
    if len(cand) == 0:
        return None
    rel = cand - dip
    d = _norm(rel)
    ok = (rel @ (seg / length) > math.cos(math.radians(60.0)) * d) & (d >= 0.2 * length) & (d <= 3.0 * length)
    if not ok.any():
        return None
    rel, cand = rel[ok], cand[ok]
    direction = seg / length
    i = -1
    for _ in range(8):
        j = int(np.argmax(rel @ direction))
        if j == i:
            break
        i = j
        direction = rel[i] / float(np.linalg.norm(rel[i]))
    out: F64 = cand[i].copy()
    return out


def synthesise_tips(
    scene: Any,
    mapping: Any,
    meshes: Sequence[FingerMesh | None],
    hand_mesh: FingerMesh | None = None,
    soup: SkinSoup | None = None,
) -> tuple[F64, list[str]]:
    """Tip positions ``(5, 3)`` and their source per finger: ``"joint"``, ``"mesh"`` or ``"extrapolated"``
    (``"absent"``, NaN, for a finger the hand lacks; a present finger's joints are nodes down to the DIP:
    a virtual joint comes only with a tip node, :func:`service.rigs.handfind._chain_finger`).

    Mesh tips: the distal skin's apex (:func:`distal_apex`) when ``soup`` is given, else the skin point
    along the last bone from the DIP (:func:`mesh_tip`), first on the finger's skin, then the hand's.
    """
    world = scene.world_rest[:, :3, 3]
    tips = np.zeros((5, 3))
    sources: list[str] = []
    for f, fm in enumerate(mapping.fingers):
        if getattr(fm, "absent", False):
            tips[f] = np.nan  # the stand-in's, service.rigs.partial
            sources.append("absent")
            continue
        if fm.tip is not None:
            tips[f] = world[fm.tip]
            sources.append("joint")
            continue
        pip, dip = world[fm.joints[1]], world[fm.joints[2]]
        hit = distal_apex(soup, fm.joints[2], dip, pip)
        if hit is None:
            hit = mesh_tip(meshes[f] if f < len(meshes) else None, dip, pip)
        if hit is None and hand_mesh is not None:
            hit = mesh_tip(hand_mesh, dip, pip)
        if hit is not None:
            tips[f] = hit
            sources.append("mesh")
        else:
            tips[f] = extrapolated_tip(dip, pip)
            sources.append("extrapolated")
    return tips, sources


def annotate_hand(
    scene: Any,
    mapping: Any,
    rest_pos: F64 | None = None,
    soup: SkinSoup | None = None,
    rig_hinges: bool = True,
) -> HandAnnotation:
    """Bend axes ``(5, 3)`` of one hand (§2.2 on its skin, §2.5 without) with diagnostics.

    ``rest_pos (21, 3)`` defaults to the mapping's joints with mesh/extrapolated tips. ``rig_hinges``: also
    weigh the rig's joint orientation and stored animations (:func:`service.rigs.hinges.hinge_evidence`);
    False: only what the rest pose says (the mesh, the curl plane), as :func:`annotate_positions` without
    ``evidence``. Today's mesh answer alone is always in ``hinges[f].estimates["mesh"]``.
    """
    from service.geometry.tbs import palm_normal

    if soup is None:
        soup = SkinSoup.from_meshes(getattr(scene, "meshes", []))
    per, hand = finger_meshes(scene, mapping, soup)
    if rest_pos is None:
        tips, _src = synthesise_tips(scene, mapping, per, hand, soup)
        rest_pos = mapping.positions(scene.world_rest[:, :3, 3], tips)
    assert rest_pos is not None
    absent = tuple(getattr(mapping, "absent", ()))
    rest_pos = complete_positions(rest_pos, absent)
    n_palm = palm_normal(rest_pos, mapping.side)
    evidence = hinge_evidence(scene, mapping) if rig_hinges else None
    return annotate_positions(
        rest_pos, n_palm, per, side_label=mapping.side, hand_mesh=hand, evidence=evidence, absent=absent
    )
