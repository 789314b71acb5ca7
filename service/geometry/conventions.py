"""Conventions of the geometry core, declared once (method-spec §0.2, style §3.2).

* **Quaternions** are ``(x, y, z, w)``, scalar last, Hamilton product, at every boundary. The method's own
  code is ``(w, x, y, z)``; the only converters are :func:`service.geometry.quat.xyzw_to_wxyz` and
  :func:`service.geometry.quat.wxyz_to_xyzw`. Signs are not canonicalised except by ``quat_canonical``.
* **Rotation matrices** act on column vectors, ``p' = R @ p``; right-handed; batched as ``(..., 3, 3)``.
  A matrix whose *columns* are (twist, bend, splay) maps TBS-local coordinates to the rest frame (§2.1).
* **6D** rotations are the first two *rows* of the matrix, ``[R00 R01 R02 R10 R11 R12]`` (pytorch3d, §0.2).
* **Units**: radians, seconds; lengths in the rig's units unless divided by the hand size σ (§4.2).
* **dtype**: float64 inside geometry; float32 only at the ONNX boundary (not here).
* **Hand order** (§1.1): fingers middle, ring, pinky, index, thumb (f = 0..4), joints j = 0..3 (3 = tip),
  hand index h = 1 + 4f + j (h = 0 the wrist), ASM index k = h − 1.

Axis letters used in docstrings (``local_rot : (T, J, 3, 3) float64``):

=======  ============================================================
letter   meaning
=======  ============================================================
``...``  any leading batch dimensions (broadcast where stated)
``T``    frames
``J``    joints of a generic skeleton
``H``    the 21 hand joints (hand order)
``K``    the 20 finger joints (ASM index k = h − 1)
``F``    the 5 fingers
``N``    the 9 palm anchors
``C``    flattened channels
=======  ============================================================
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

Side = Literal["left", "right"]
"""Which hand: ``"left"`` or ``"right"``."""

SIDES: tuple[Side, ...] = ("left", "right")

AXIS_LETTERS: dict[str, str] = {
    "...": "any leading batch dimensions",
    "T": "frames",
    "J": "joints of a generic skeleton",
    "H": "the 21 hand joints in hand order (§1.1)",
    "K": "the 20 finger joints, k = h - 1 (§1.1)",
    "F": "the 5 fingers (middle, ring, pinky, index, thumb)",
    "N": "the 9 palm anchors (§4.1)",
    "C": "flattened channels",
}

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Tolerances:
    """Every numeric tolerance of the geometry core, in one place (style §3.2).

    Attributes:
        normalize_eps: floor on a vector norm before division; a zero vector normalises to zero (§4.2, §7.1).
        nan_guard: below this ``‖d × d'‖`` the minimal rotation is the identity (§2.8 gotcha).
        degenerate: below this a length/norm is treated as degenerate and an error is raised (rig input).
        orthonormal: accepted deviation of ``RᵀR`` from ``I`` when validating rotation inputs in tests.
    """

    normalize_eps: float = 1e-12
    nan_guard: float = 1e-8
    degenerate: float = 1e-9
    orthonormal: float = 1e-6


TOL = Tolerances()


class GeometryError(ValueError):
    """Base class of the typed errors raised by :mod:`service.geometry`."""


class ShapeError(GeometryError):
    """An array argument has the wrong shape.

    Attributes:
        name: the argument's name.
        expected: the expected shape pattern, e.g. ``"... 21 3 3"``.
        actual: the shape that was passed.
    """

    def __init__(self, name: str, expected: str, actual: tuple[int, ...]) -> None:
        self.name = name
        self.expected = expected
        self.actual = actual
        super().__init__(f"{name}: expected shape ({expected}), got {actual}")


class SkeletonError(GeometryError):
    """A skeleton is malformed (parents not topological, wrong lengths, ...)."""


class DegenerateHandError(GeometryError):
    """A hand's rest geometry is degenerate (zero-length bone, bend axis parallel to a bone, σ = 0, ...)."""


_TOKEN = re.compile(r"^(\.\.\.|\d+|[A-Za-z_]\w*)$")


@lru_cache(maxsize=512)
def _parse_spec(spec: str) -> tuple[bool, tuple[int | str, ...]]:
    """A :func:`check_shape` pattern as (leading ``...``, the other tokens: sizes as ints, letters as str)."""
    tokens = spec.split()
    for tok in tokens:
        if not _TOKEN.match(tok):  # pragma: no cover - programming error
            raise ValueError(f"bad shape token {tok!r} in {spec!r}")
    ellipsis = bool(tokens) and tokens[0] == "..."
    fixed = tokens[1:] if ellipsis else tokens
    return ellipsis, tuple(int(t) if t.isdigit() else t for t in fixed)


def check_shape(
    x: ArrayLike,
    spec: str,
    name: str,
    dims: dict[str, int] | None = None,
) -> FloatArray:
    """Validate ``x`` against a shape pattern and return it as a float64 array.

    Args:
        x: the array-like argument.
        spec: space-separated pattern; ``...`` (first token only) matches any leading dims, integers match
            exactly, letters match any size and, when ``dims`` is given, bind consistently across calls.
        name: the argument's name, for the error message.
        dims: optional binding table for letter dimensions, updated in place.

    Returns:
        ``np.asarray(x, dtype=float64)``.

    Raises:
        ShapeError: the shape does not match.
    """
    arr = np.asarray(x, dtype=np.float64)
    ellipsis, fixed = _parse_spec(spec)
    shape = arr.shape
    if (ellipsis and len(shape) < len(fixed)) or (not ellipsis and len(shape) != len(fixed)):
        raise ShapeError(name, spec, shape)
    tail = shape[len(shape) - len(fixed) :] if fixed else ()
    for tok, size in zip(fixed, tail, strict=True):
        if isinstance(tok, int):
            if tok != size:
                raise ShapeError(name, spec, shape)
        elif dims is not None:
            bound = dims.setdefault(tok, size)
            if bound != size:
                raise ShapeError(name, f"{spec} with {tok}={bound}", shape)
    return arr


def cross(a: NDArray[Any], b: NDArray[Any], axis: int = -1) -> NDArray[Any]:
    """``a × b`` with the components on ``axis`` (−1 or −2), broadcast, in the inputs' dtype: the products of
    ``np.cross`` without its axis handling, which dominates on the solvers' small batches.

    Args:
        a, b: ``(..., 3)`` (``axis=-1``) or ``(..., 3, M)`` (``axis=-2``).

    Returns:
        the broadcast shape, laid out as the inputs (no transposed copy).
    """
    tail: tuple[slice, ...] = (slice(None),) * (-1 - axis)

    def at(i: int) -> tuple[Any, ...]:  # component i's index
        return (Ellipsis, i, *tail)

    out = np.zeros(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b))
    out[at(0)] = a[at(1)] * b[at(2)] - a[at(2)] * b[at(1)]
    out[at(1)] = a[at(2)] * b[at(0)] - a[at(0)] * b[at(2)]
    out[at(2)] = a[at(0)] * b[at(1)] - a[at(1)] * b[at(0)]
    return out


def normalize(v: FloatArray, eps: float = TOL.normalize_eps) -> FloatArray:
    """Unit vectors along the last axis; a vector shorter than ``eps`` maps to zero (§4.2).

    Args:
        v: ``(..., D) float64``.
        eps: norm floor.

    Returns:
        ``(..., D) float64``.
    """
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    out: FloatArray = v / np.maximum(n, eps)
    return out
