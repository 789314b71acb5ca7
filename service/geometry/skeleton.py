"""Skeletons with topologically ordered parents and batched forward kinematics (method-spec §3).

FK is vectorised over the leading (frame/batch) dims and over all joints of one tree *depth* at a time,
so a hand (depth 4) costs five batched matrix products whatever the number of frames.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.conventions import FloatArray, IntArray, ShapeError, SkeletonError, check_shape

__all__ = ["Skeleton", "forward_kinematics", "validate_parents"]


def validate_parents(parents: ArrayLike) -> IntArray:
    """Check a parent array and return it as int64.

    Args:
        parents: ``(J,)`` parent indices; ``parents[0] == -1`` and ``parents[j] < j`` for ``j > 0``.

    Returns:
        ``(J,) int64``.

    Raises:
        SkeletonError: empty, not 1-D, root not first, or not topologically ordered.
    """
    p = np.asarray(parents)
    if p.ndim != 1 or p.size == 0:
        raise SkeletonError(f"parents must be a non-empty 1-D array, got shape {p.shape}")
    if not np.issubdtype(p.dtype, np.integer):
        raise SkeletonError(f"parents must be integers, got dtype {p.dtype}")
    p = p.astype(np.int64)
    if p[0] != -1:
        raise SkeletonError(f"parents[0] must be -1 (the root), got {p[0]}")
    idx = np.arange(p.size)
    bad = (p[1:] < 0) | (p[1:] >= idx[1:])
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0]) + 1
        raise SkeletonError(f"parents must be topological (0 <= parents[j] < j): parents[{j}] = {p[j]}")
    return p


@lru_cache(maxsize=64)
def _checked(parents: tuple[int, ...]) -> tuple[int, ...]:
    validate_parents(np.array(parents, dtype=np.int64))
    return parents


def _parents_key(parents: ArrayLike) -> tuple[int, ...]:
    """:func:`validate_parents` as a tuple, remembered per parent list (FK runs on the same few, often)."""
    p = np.asarray(parents)
    if p.ndim == 1 and p.size and np.issubdtype(p.dtype, np.integer):
        return _checked(tuple(p.tolist()))
    return tuple(validate_parents(p).tolist())


Indexer = slice | IntArray


def _as_indexer(idx: list[int]) -> Indexer:
    """A slice when ``idx`` is an arithmetic progression (a view, no gather), else an index array."""
    if len(idx) == 1 or all(v == idx[0] for v in idx):
        return slice(idx[0], idx[0] + 1)  # one joint, or one shared parent (broadcasts)
    step = idx[1] - idx[0]
    if step > 0 and all(b - a == step for a, b in itertools.pairwise(idx)):
        return slice(idx[0], idx[-1] + 1, step)
    return np.array(idx, dtype=np.int64)


@lru_cache(maxsize=64)
def _levels(parents: tuple[int, ...]) -> tuple[tuple[Indexer, Indexer], ...]:
    """Joints grouped by depth (root excluded): ``((joints, their parents), ...)`` per level."""
    depth = [0] * len(parents)
    for j in range(1, len(parents)):
        depth[j] = depth[parents[j]] + 1
    levels = []
    for d in range(1, max(depth) + 1):
        js = [j for j in range(len(parents)) if depth[j] == d]
        levels.append((_as_indexer(js), _as_indexer([parents[j] for j in js])))
    return tuple(levels)


def forward_kinematics(
    parents: ArrayLike,
    offsets: ArrayLike,
    local_rot: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """Batched forward kinematics (§3): ``G_j = G_par(j) L_j``, ``p_j = p_par(j) + G_par(j) o_j``.

    The root gets ``G_0 = L_0`` and ``p_0 = o_0`` (for a hand: ``L_0 = I`` and ``o_0 = 0``, so the wrist is
    the identity at the origin, as in §3).

    Args:
        parents: ``(J,)`` int, topological (``parents[0] == -1``, ``parents[j] < j``).
        offsets: ``(J, 3)`` or ``(..., J, 3)`` float64 rest offsets (rig units), broadcast against
            ``local_rot``'s leading dims; ``offsets[0]`` is the root position.
        local_rot: ``(..., J, 3, 3)`` float64 local rotations relative to the rest pose (world-aligned rest
            frames, §0.2).

    Returns:
        ``(global_rot (..., J, 3, 3) float64, pos (..., J, 3) float64)`` — rig units.

    Raises:
        SkeletonError: bad parents.
        ShapeError: shapes inconsistent with ``J``.
    """
    par = _parents_key(parents)
    n_j = len(par)
    rot = check_shape(local_rot, f"... {n_j} 3 3", "local_rot")
    off = check_shape(offsets, f"... {n_j} 3", "offsets")
    batch = np.broadcast_shapes(rot.shape[:-3], off.shape[:-2])
    rot = np.broadcast_to(rot, (*batch, n_j, 3, 3))
    off = np.broadcast_to(off, (*batch, n_j, 3))
    g = np.zeros((*batch, n_j, 3, 3), dtype=np.float64)
    p = np.zeros((*batch, n_j, 3), dtype=np.float64)
    g[..., 0, :, :] = rot[..., 0, :, :]
    p[..., 0, :] = off[..., 0, :]
    for js, ps in _levels(par):
        gp = g[..., ps, :, :]  # (..., n, 3, 3)
        g[..., js, :, :] = gp @ rot[..., js, :, :]
        o = off[..., js, :]  # (..., n, 3)
        p[..., js, :] = p[..., ps, :] + (
            gp[..., 0] * o[..., 0:1] + gp[..., 1] * o[..., 1:2] + gp[..., 2] * o[..., 2:3]
        )  # G_par o_j as three column axpys (faster than a batched matvec)
    return g, p


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A named skeleton with topological parents and rest offsets.

    Attributes:
        names: ``(J,)`` joint names (data, not magic indices).
        parents: ``(J,) int64``, ``parents[0] == -1``, ``parents[j] < j``.
        rest_offsets: ``(J, 3) float64`` offsets from each joint's parent in the rest pose (rig units);
            row 0 is the root position.
    """

    names: tuple[str, ...]
    parents: IntArray
    rest_offsets: FloatArray
    _index: dict[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        par = validate_parents(self.parents)
        n_j = par.size
        if len(self.names) != n_j:
            raise SkeletonError(f"{len(self.names)} names for {n_j} joints")
        if len(set(self.names)) != n_j:
            raise SkeletonError("joint names must be unique")
        off = np.asarray(self.rest_offsets, dtype=np.float64)
        if off.shape != (n_j, 3):
            raise ShapeError("rest_offsets", f"{n_j} 3", off.shape)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "parents", par)
        object.__setattr__(self, "rest_offsets", off.copy())
        object.__setattr__(self, "_index", {n: i for i, n in enumerate(self.names)})

    @property
    def n_joints(self) -> int:
        """Number of joints J."""
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of a joint by name (``KeyError`` if absent)."""
        return self._index[name]

    def rest_positions(self) -> FloatArray:
        """Rest positions ``(J, 3) float64`` (FK with identity local rotations)."""
        eye = np.broadcast_to(np.eye(3), (self.n_joints, 3, 3))
        return forward_kinematics(self.parents, self.rest_offsets, eye)[1]

    def fk(self, local_rot: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """:func:`forward_kinematics` with this skeleton's parents and offsets."""
        return forward_kinematics(self.parents, self.rest_offsets, local_rot)
