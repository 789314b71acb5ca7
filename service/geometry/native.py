"""The package's compiled kernels: ``_contacts.c`` (plain C99, built with the package by ``setup.py``, loaded
with :mod:`ctypes`, so it runs without the GIL). The contact refinement's work per frame is small (45
angles, FK of 15 joints, a few pair distances and their Jacobian rows), so numpy spends it in array-call
overhead; the kernel runs the same arithmetic frame by frame (docs/performance.md has the figures).

Callers: :func:`service.geometry.contact.pair_distances` and
:func:`service.geometry.contact_solver.solve_contacts`, which document the arrays.
"""

from __future__ import annotations

import ctypes
import importlib.util
from functools import cache
from typing import Any

import numpy as np

from service.geometry.conventions import FloatArray, IntArray

__all__ = ["library", "lm_solve", "pair_distances"]

_I64, _F64 = ctypes.c_int64, ctypes.c_double
_INTS = np.ctypeslib.ndpointer(np.int64, flags="C_CONTIGUOUS")
_FLOATS = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")


@cache
def library() -> Any:
    """The loaded kernel (ctypes); raises ``ImportError`` when the package was installed without building it
    (worker processes load it at start-up, so a missing build shows as a worker that cannot start)."""
    spec = importlib.util.find_spec("service.geometry._contacts")
    if spec is None or spec.origin is None:
        raise ImportError("service.geometry._contacts is not built: reinstall the package (pip install -e .)")
    lib = ctypes.CDLL(spec.origin)
    lib.s2h_pair_distances.argtypes = [_I64, _FLOATS, _FLOATS, _I64, _INTS, _INTS, _INTS, _FLOATS]
    lib.s2h_pair_distances.restype = None
    lib.s2h_solve_contacts.argtypes = [
        _I64, _INTS, *[_FLOATS] * 9, _I64, *[_INTS] * 4, _FLOATS, _I64, _F64, _F64, _F64, _F64
    ]  # fmt: skip
    lib.s2h_solve_contacts.restype = ctypes.c_int
    return lib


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
