"""The in-memory rig every reader produces (docs/architecture.md, ``service.rigs``).

All arrays are float64 (indices int64), in the file's own units and axes; ``unit_to_metres`` and ``up_axis``
say how to normalise. Quaternions are (x, y, z, w). Node indices are positions in ``names``; they are the
reader's own numbering (for FBX, after the converter's pivot nodes were collapsed), not necessarily the
source file's — ``source_node`` maps back, and ``pivots`` relates node-local transforms on the two trees.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from service.geometry.quat import quat_apply, quat_conj, quat_mul, quat_to_matrix

RigFormat = Literal["glb", "gltf", "vrm", "fbx"]


@dataclass
class SkinnedMesh:
    """One triangle primitive bound to a skin, brought to the world rest pose.

    ``vertices (V, 3)`` world rest positions; ``faces (F, 3)`` int64 into ``vertices``; ``joints (V, 4)``
    int64 **scene node** indices (not skin-joint slots); ``weights (V, 4)`` summing to 1 per vertex;
    ``normals (V, 3)`` world rest unit normals, or None.
    """

    name: str
    node: int
    vertices: NDArray[np.float64]
    faces: NDArray[np.int64]
    joints: NDArray[np.int64]
    weights: NDArray[np.float64]
    normals: NDArray[np.float64] | None = None
    skin: int | None = None


@dataclass
class Skin:
    """A glTF skin: ``joints (J,)`` scene node indices and ``inverse_bind (J, 4, 4)``."""

    name: str
    joints: NDArray[np.int64]
    inverse_bind: NDArray[np.float64]


@dataclass
class Track:
    """Keys of one animated node property: ``times (K,)`` seconds and ``values (K, 4)`` xyzw or ``(K, 3)``.

    CUBICSPLINE samplers keep only their value keys (tangents dropped); ``interpolation`` tells what it was.
    """

    times: NDArray[np.float64]
    values: NDArray[np.float64]
    interpolation: str = "LINEAR"


@dataclass
class Animation:
    """One animation: per-node tracks keyed by scene node index; ``weights`` are the morph target weights of
    mesh nodes (``values (K, targets)``), kept for what the animation moves, not part of the pose."""

    name: str
    rotations: dict[int, Track] = field(default_factory=dict)
    translations: dict[int, Track] = field(default_factory=dict)
    scales: dict[int, Track] = field(default_factory=dict)
    weights: dict[int, Track] = field(default_factory=dict)

    @property
    def tracks(self) -> dict[int, list[Track]]:
        """Every track of every node it moves (morph weights included), by node."""
        out: dict[int, list[Track]] = {}
        for d in (self.rotations, self.translations, self.scales, self.weights):
            for node, track in d.items():
                out.setdefault(node, []).append(track)
        return out

    @property
    def duration(self) -> float:
        return max((float(t.times[-1]) for ts in self.tracks.values() for t in ts), default=0.0)

    def sample(
        self, fps: float
    ) -> tuple[NDArray[np.float64], dict[int, NDArray[np.float64]], dict[int, NDArray[np.float64]]]:
        """Resample at ``fps`` from time 0 to the end: ``(times (T,), {node: (T, 4)}, {node: (T, 3)})``.

        Rotations are slerped (LINEAR; CUBICSPLINE value keys are treated as LINEAR) or held (STEP);
        translations are lerped or held. Before the first / after the last key a track holds its end value.
        """
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps!r}")
        frames = int(np.floor(self.duration * fps + 1e-9)) + 1
        times = np.arange(frames, dtype=np.float64) / fps
        rots = {k: _sample_track(tr, times, rotation=True) for k, tr in self.rotations.items()}
        trans = {k: _sample_track(tr, times, rotation=False) for k, tr in self.translations.items()}
        return times, rots, trans


@dataclass(frozen=True)
class Pivots:
    """Per scene node, the converter's pivot nodes that were collapsed into it (``service.rigs.pivots``).

    A kept node whose file parents were a chain of removed pivot nodes with local product ``P`` has the
    scene-local transform ``P @ file-local``; ``P`` is held as TRS: ``translation (N, 3)``, ``rotation
    (N, 4)`` xyzw, ``scale (N, 3)`` (identity where nothing was collapsed). With ``P`` rigid or uniformly
    scaled (the FBX pivots are), a rotation ``q_file`` of the file's node is ``q_scene = rotation ⊗ q_file``
    on the scene's node and a translation ``t_file`` is ``t_scene = translation + rotation · (scale ⊙
    t_file)``.
    """

    translation: NDArray[np.float64]
    rotation: NDArray[np.float64]
    scale: NDArray[np.float64]

    @classmethod
    def identity(cls, n: int) -> Pivots:
        """No pivots above any of ``n`` nodes."""
        rotation = np.zeros((n, 4))
        rotation[:, 3] = 1.0
        return cls(np.zeros((n, 3)), rotation, np.ones((n, 3)))

    @cached_property
    def moved(self) -> frozenset[int]:
        """The nodes that have collapsed pivots above them (a non-identity ``P``)."""
        rotated = np.any(self.rotation[:, :3] != 0, axis=1)
        moved = rotated | np.any(self.translation != 0, axis=1) | np.any(self.scale != 1, axis=1)
        return frozenset(np.flatnonzero(moved).tolist())

    def scene_rotations(self, nodes: NDArray[np.int64], q_file: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(K, ..., 4)`` rotations of the file's nodes ``nodes (K,)`` → the same rotations of the scene's
        nodes."""
        return quat_mul(self._per_node(self.rotation, nodes, q_file), q_file)

    def file_rotations(self, nodes: NDArray[np.int64], q_scene: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(K, ..., 4)`` rotations of the scene's nodes ``nodes (K,)`` → the same rotations of the file's
        nodes."""
        return quat_mul(quat_conj(self._per_node(self.rotation, nodes, q_scene)), q_scene)

    def file_translations(
        self, nodes: NDArray[np.int64], t_scene: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``(K, ..., 3)`` translations of the scene's nodes ``nodes (K,)`` → those of the file's nodes."""
        r = self._per_node(self.rotation, nodes, t_scene)
        moved = quat_apply(quat_conj(r), t_scene - self._per_node(self.translation, nodes, t_scene))
        out: NDArray[np.float64] = moved / self._per_node(self.scale, nodes, t_scene)
        return out

    @staticmethod
    def _per_node(
        a: NDArray[np.float64], nodes: NDArray[np.int64], like: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``a[nodes]`` shaped to broadcast against ``like (K, ..., C)``."""
        return a[nodes].reshape(len(nodes), *([1] * (like.ndim - 2)), a.shape[-1])


@dataclass
class Scene:
    """Nodes with rest TRS (node-local, file units), skinned meshes, skins, animations, VRM humanoid map."""

    format: RigFormat
    names: list[str]
    parents: NDArray[np.int64]  # (N,), -1 for roots
    rest_translation: NDArray[np.float64]  # (N, 3)
    rest_rotation: NDArray[np.float64]  # (N, 4) xyzw
    rest_scale: NDArray[np.float64]  # (N, 3)
    world_rest: NDArray[np.float64]  # (N, 4, 4), column vectors
    meshes: list[SkinnedMesh] = field(default_factory=list)
    skins: list[Skin] = field(default_factory=list)
    animations: dict[str, Animation] = field(default_factory=dict)
    vrm_humanoid: dict[str, int] = field(default_factory=dict)
    vrm_version: str | None = None  # "0.x" | "1.0"
    unit_to_metres: float = 1.0
    up_axis: Literal["y", "z"] = "y"
    warnings: list[str] = field(default_factory=list)
    source_node: NDArray[np.int64] | None = None  # (N,) node index in the (converted) glTF
    pivots: Pivots | None = None  # the collapsed FBX pivots above each node; None: nothing was collapsed

    def __len__(self) -> int:
        return len(self.names)

    def node_index(self, name: str) -> int:
        """Index of the node called ``name``; KeyError naming it when absent."""
        try:
            return self._name_index()[name]
        except KeyError:
            raise KeyError(f"no node named {name!r}") from None

    def _name_index(self) -> dict[str, int]:
        cache: dict[str, int] | None = self.__dict__.get("_names_cache")
        if cache is None or len(cache) != len(self.names):
            cache = {n: i for i, n in enumerate(self.names)}
            self.__dict__["_names_cache"] = cache
        return cache

    def children(self, node: int) -> list[int]:
        """Direct children of ``node``, in index order."""
        return [int(i) for i in np.flatnonzero(self.parents == node)]

    def topological_order(self) -> list[int]:
        """Every node after its parent (depth-first from the roots, children in index order)."""
        return topological_order(self.parents)

    def descendants(self, node: int) -> Iterator[int]:
        """All nodes below ``node`` (depth-first)."""
        stack = self.children(node)[::-1]
        while stack:
            n = stack.pop()
            yield n
            stack.extend(self.children(n)[::-1])

    @property
    def world_positions(self) -> NDArray[np.float64]:
        """(N, 3) rest world positions of the nodes."""
        return self.world_rest[:, :3, 3].copy()

    def local_matrices(self) -> NDArray[np.float64]:
        """(N, 4, 4) node-local rest matrices from the TRS arrays."""
        m = np.zeros((len(self.names), 4, 4))
        m[:, :3, :3] = quat_to_matrix(self.rest_rotation) * self.rest_scale[:, None, :]
        m[:, :3, 3] = self.rest_translation
        m[:, 3, 3] = 1.0
        return m


def _sample_track(track: Track, times: NDArray[np.float64], rotation: bool) -> NDArray[np.float64]:
    kt, kv = track.times, track.values
    if len(kt) == 1:
        return np.repeat(kv[:1], len(times), axis=0)
    i = np.clip(np.searchsorted(kt, times, side="right") - 1, 0, len(kt) - 2)
    u = np.clip((times - kt[i]) / np.maximum(kt[i + 1] - kt[i], 1e-12), 0.0, 1.0)
    if track.interpolation == "STEP":
        u = np.where(u >= 1.0, 1.0, 0.0)
    a, b = kv[i], kv[i + 1]
    if not rotation:
        out: NDArray[np.float64] = a + (b - a) * u[:, None]
        return out
    dot = np.sum(a * b, axis=1)
    b = np.where(dot[:, None] < 0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-6
    wa = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / np.where(small, 1.0, sin))
    wb = np.where(small, u, np.sin(u * theta) / np.where(small, 1.0, sin))
    q = wa[:, None] * a + wb[:, None] * b
    res: NDArray[np.float64] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return res


def topological_order(parents: NDArray[np.int64]) -> list[int]:
    """Node indices, every node after its parent: depth-first from the roots (−1 parents), children in index
    order. Nodes on a cycle are never reached, so a result shorter than ``parents`` means a cycle."""
    kids: dict[int, list[int]] = {}
    for i, p in enumerate(np.asarray(parents).tolist()):
        kids.setdefault(p, []).append(i)
    out: list[int] = []
    stack = list(reversed(kids.get(-1, [])))
    while stack:
        n = stack.pop()
        out.append(n)
        stack.extend(reversed(kids.get(n, [])))
    return out


def compute_world(
    parents: NDArray[np.int64], local: NDArray[np.float64], order: list[int]
) -> NDArray[np.float64]:
    """(N, 4, 4) world matrices from local ones, visiting ``order`` (parents first)."""
    world = np.zeros_like(local)
    for i in order:
        p = int(parents[i])
        world[i] = local[i] if p < 0 else world[p] @ local[i]
    return world


def unique_names(raw: list[str | None], warnings: list[str]) -> list[str]:
    """Artist names kept; unnamed → ``node{i}``; duplicates get ``.1``, ``.2``... and a warning."""
    names = [n if isinstance(n, str) and n != "" else f"node{i}" for i, n in enumerate(raw)]
    seen: set[str] = set(names)
    count: dict[str, int] = {}
    out: list[str] = []
    used: set[str] = set()
    for n in names:
        if n not in used:
            out.append(n)
            used.add(n)
            continue
        k = count.get(n, 0)
        while True:
            k += 1
            cand = f"{n}.{k}"
            if cand not in seen and cand not in used:
                break
        count[n] = k
        out.append(cand)
        used.add(cand)
        warnings.append(f"duplicate node name {n!r}: renamed one copy to {cand!r}")
    return out
