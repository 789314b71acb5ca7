"""The package's compiled kernels: ``_kernels.c`` (plain C99, built with the package by ``setup.py``, loaded
with :mod:`ctypes`, so it runs without the GIL). Their work per frame is small (FK of 21 joints and 1,740 ASM
numbers; the contact refinement's 45 angles, FK of 15 joints, a few pair distances and their Jacobian rows),
so numpy spends it in array-call overhead; the kernels run the same arithmetic frame by frame
(docs/performance.md has the figures).

Callers: :func:`service.geometry.asm.hand_features`, :func:`service.geometry.contact.pair_distances`,
:func:`service.geometry.contact.posed_pair_distances` and
:func:`service.geometry.contact_solver.solve_contacts`, which document the arrays.
"""

from __future__ import annotations

import ctypes
import importlib.util
from functools import cache
from typing import Any

import numpy as np

from service.geometry.conventions import FloatArray, IntArray

__all__ = ["hand_features", "library", "lm_solve", "pair_distances", "posed_distances"]

_I64, _F64 = ctypes.c_int64, ctypes.c_double
_INTS = np.ctypeslib.ndpointer(np.int64, flags="C_CONTIGUOUS")
_FLOATS = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")


@cache
def library() -> Any:
    """The loaded kernel (ctypes); raises ``ImportError`` when the package was installed without building it
    (worker processes load it at start-up, so a missing build shows as a worker that cannot start)."""
    spec = importlib.util.find_spec("service.geometry._kernels")
    if spec is None or spec.origin is None:
        raise ImportError("service.geometry._kernels is not built: reinstall the package (pip install -e .)")
    lib = ctypes.CDLL(spec.origin)
    lib.s2h_pair_distances.argtypes = [_I64, _FLOATS, _FLOATS, _I64, _INTS, _INTS, _INTS, _FLOATS]
    lib.s2h_pair_distances.restype = None
    lib.s2h_solve_contacts.argtypes = [
        _I64, _INTS, *[_FLOATS] * 9, _I64, *[_INTS] * 4, _FLOATS, _I64, _F64, _F64, _F64, _F64
    ]  # fmt: skip
    lib.s2h_solve_contacts.restype = ctypes.c_int
    lib.s2h_hand_features.argtypes = [_I64, *[_FLOATS] * 5]
    lib.s2h_hand_features.restype = _I64
    lib.s2h_posed_distances.argtypes = [_I64, *[_FLOATS] * 3, _F64, _FLOATS, _I64, *[_INTS] * 3, _FLOATS]
    lib.s2h_posed_distances.restype = None
    return lib


def _floats(x: Any) -> FloatArray:
    return np.ascontiguousarray(x, dtype=np.float64)


def hand_features(L: FloatArray, offsets: FloatArray, M: FloatArray) -> tuple[FloatArray, FloatArray, int]:
    """FK and flat ASM of ``L (N, 21, 3, 3)`` on one hand (``offsets (21, 3)``, ``M (20, 3, 3)``):
    ``(pos (N, 21, 3), flat (N, 1740), status)``, status 0 or 1 + the first frame whose σ < ε."""
    n = len(L)
    pos, flat = np.zeros((n, 21, 3)), np.zeros((n, 1740))
    status = int(library().s2h_hand_features(n, _floats(L), _floats(offsets), _floats(M), pos, flat))
    return pos, flat, status


def posed_distances(
    R: FloatArray, M: FloatArray, offsets: FloatArray, sigma: float, ang: FloatArray,
    tip: IntArray, a: IntArray, b: IntArray,
) -> FloatArray:  # fmt: skip
    """``(N, P)``: the pair distances (÷ max(σ, ε)) of one hand (``R (21, 3, 3)``, ``M (20, 3, 3)``,
    ``offsets (21, 3)``) posed with the TBS Euler angles ``ang (N, 45)``."""
    n = len(ang)
    out = np.zeros((n, len(tip)))
    library().s2h_posed_distances(
        n, _floats(R), _floats(M), _floats(offsets), float(sigma), _floats(ang), len(tip), tip, a, b, out
    )
    return out


def pair_distances(pos: FloatArray, sigma: FloatArray, tip: IntArray, a: IntArray, b: IntArray) -> FloatArray:
    """``(N, P)``: the distance of each pair's tip to its segment ``[a, b]`` (indices into the 21 joints of
    ``pos (N, 21, 3)`` and then its 9 palm anchors), ÷ ``max(sigma (N,), ε)``."""
    n = len(pos)
    out = np.zeros((n, len(tip)))
    library().s2h_pair_distances(
        n, np.ascontiguousarray(pos, dtype=np.float64), np.ascontiguousarray(sigma, dtype=np.float64),
        len(tip), tip, a, b, out,
    )  # fmt: skip
    return out


def lm_solve(*args: Any) -> int:
    """``s2h_solve_contacts`` (see ``_contacts.c``) with the arguments in its order; returns its status."""
    status: int = library().s2h_solve_contacts(*args)
    return status
