"""The package's compiled kernels: ``_kernels.c`` (plain C99, built with the package by ``setup.py``, loaded
with :mod:`ctypes`, so it runs without the GIL). Their work per frame is small (FK of 21 joints and 1,740 ASM
numbers; the contact refinement's 45 angles, FK of 15 joints, a few pair distances and their Jacobian rows;
a rig's chain of 30-odd nodes), so numpy spends it in array-call overhead; the kernels run the same
arithmetic frame by frame (CHANGELOG.md has the figures).

Callers, which document the arrays: :func:`service.geometry.asm.hand_features`,
:func:`service.geometry.contact.pair_distances`, :func:`service.geometry.contact.posed_pair_distances`,
:func:`service.geometry.contact_solver.solve_contacts`, :func:`service.geometry.quat.quat_to_matrix` and
:func:`~service.geometry.quat.matrix_to_quat`, :func:`service.geometry.metrics.limit_angles` and
:func:`~service.geometry.metrics.euler_to_tbs`, :func:`service.retarget.nodes.hand_local_rotations` and the
pipeline's scores (``service.retarget.pipeline._cosine_sums``).
"""

from __future__ import annotations

import ctypes
import importlib.util
from functools import cache
from typing import Any

import numpy as np

from service.geometry.conventions import FloatArray, IntArray

__all__ = [
    "cosine_sums",
    "euler_to_tbs",
    "hand_features",
    "hand_local",
    "library",
    "limit_angles",
    "lm_solve",
    "matrix_to_quat",
    "pair_distances",
    "posed_distances",
    "quat_to_matrix",
]

_I64, _F64 = ctypes.c_int64, ctypes.c_double
_INTS, _FLOATS = np.dtype(np.int64), np.dtype(np.float64)  # array arguments: C-contiguous, checked in _call
_SIGNATURES: dict[str, tuple[list[Any], Any]] = {  # argument kinds and result type of each kernel
    "s2h_pair_distances": ([_I64, _FLOATS, _FLOATS, _I64, _INTS, _INTS, _INTS, _FLOATS], None),
    "s2h_solve_contacts": (
        [_I64, _INTS, *[_FLOATS] * 9, _I64, *[_INTS] * 4, _FLOATS, _I64, _F64, _F64, _F64, _F64],
        ctypes.c_int,
    ),
    "s2h_hand_features": ([_I64, *[_FLOATS] * 5], _I64),
    "s2h_posed_distances": ([_I64, *[_FLOATS] * 3, _F64, _FLOATS, _I64, *[_INTS] * 3, _FLOATS], None),
    "s2h_matrix_to_quat": ([_I64, _FLOATS, _FLOATS], None),
    "s2h_quat_to_matrix": ([_I64, _FLOATS, _FLOATS], None),
    "s2h_cosine_sums": ([_I64, _FLOATS, _FLOATS, _FLOATS, _FLOATS], None),
    "s2h_limit_angles": ([_I64, *[_FLOATS] * 4], None),
    "s2h_euler_to_tbs": ([_I64, _FLOATS, _FLOATS], None),
    "s2h_hand_local": ([_I64, _I64, _INTS, _INTS, *[_FLOATS] * 3, _I64, _INTS, _INTS, _FLOATS], ctypes.c_int),
}


@cache
def library() -> Any:
    """The loaded kernel (ctypes); raises ``ImportError`` when the package was installed without building it
    (worker processes load it at start-up, so a missing build shows as a worker that cannot start)."""
    spec = importlib.util.find_spec("service.geometry._kernels")
    if spec is None or spec.origin is None:
        raise ImportError("service.geometry._kernels is not built: reinstall the package (pip install -e .)")
    lib = ctypes.CDLL(spec.origin)
    for name, (kinds, result) in _SIGNATURES.items():
        function = getattr(lib, name)
        function.argtypes = [ctypes.c_void_p if isinstance(k, np.dtype) else k for k in kinds]
        function.restype = result
    return lib


def _call(name: str, *args: Any) -> Any:
    """The kernel ``name`` on ``args``, each array checked against its kind (dtype, C order) and passed as its
    address: cheaper per array than numpy's ``ndpointer`` (≈ 100 arrays a 30-frame request)."""
    kinds, _ = _SIGNATURES[name]
    passed = []
    for kind, arg in zip(kinds, args, strict=True):
        if isinstance(kind, np.dtype):
            if not (isinstance(arg, np.ndarray) and arg.dtype == kind and arg.flags.c_contiguous):
                raise TypeError(f"{name}: expected a C-contiguous {kind} array, got {type(arg).__name__}")
            arg = arg.ctypes.data
        passed.append(arg)
    return getattr(library(), name)(*passed)


def _floats(x: Any) -> FloatArray:
    return np.ascontiguousarray(x, dtype=np.float64)


def _ints(x: Any) -> IntArray:
    return np.ascontiguousarray(x, dtype=np.int64)


def hand_features(L: FloatArray, offsets: FloatArray, M: FloatArray) -> tuple[FloatArray, FloatArray, int]:
    """FK and flat ASM of ``L (N, 21, 3, 3)`` on one hand (``offsets (21, 3)``, ``M (20, 3, 3)``):
    ``(pos (N, 21, 3), flat (N, 1740), status)``, status 0 or 1 + the first frame whose σ < ε."""
    n = len(L)
    pos, flat = np.zeros((n, 21, 3)), np.zeros((n, 1740))
    status = int(_call("s2h_hand_features", n, _floats(L), _floats(offsets), _floats(M), pos, flat))
    return pos, flat, status


def posed_distances(
    R: FloatArray, M: FloatArray, offsets: FloatArray, sigma: float, ang: FloatArray,
    tip: IntArray, a: IntArray, b: IntArray,
) -> FloatArray:  # fmt: skip
    """``(N, P)``: the pair distances (÷ max(σ, ε)) of one hand (``R (21, 3, 3)``, ``M (20, 3, 3)``,
    ``offsets (21, 3)``) posed with the TBS Euler angles ``ang (N, 45)``."""
    n = len(ang)
    out = np.zeros((n, len(tip)))
    _call(
        "s2h_posed_distances",
        n, _floats(R), _floats(M), _floats(offsets), float(sigma), _floats(ang), len(tip), tip, a, b, out,
    )  # fmt: skip
    return out


def pair_distances(pos: FloatArray, sigma: FloatArray, tip: IntArray, a: IntArray, b: IntArray) -> FloatArray:
    """``(N, P)``: the distance of each pair's tip to its segment ``[a, b]`` (indices into the 21 joints of
    ``pos (N, 21, 3)`` and then its 9 palm anchors), ÷ ``max(sigma (N,), ε)``."""
    n = len(pos)
    out = np.zeros((n, len(tip)))
    _call("s2h_pair_distances", n, _floats(pos), _floats(sigma), len(tip), tip, a, b, out)
    return out


def matrix_to_quat(m: FloatArray) -> FloatArray:
    """``(N, 4)`` xyzw quaternions of the rotation matrices ``m (N, 3, 3)``."""
    q = np.zeros((len(m), 4))
    _call("s2h_matrix_to_quat", len(m), _floats(m), q)
    return q


def quat_to_matrix(q: FloatArray) -> FloatArray:
    """``(N, 3, 3)`` rotation matrices of the quaternions ``q (N, 4)`` (xyzw, normalised)."""
    m = np.zeros((len(q), 3, 3))
    _call("s2h_quat_to_matrix", len(q), _floats(q), m)
    return m


def limit_angles(Q: FloatArray, low: FloatArray, high: FloatArray) -> FloatArray:
    """``(N, 3)`` TBS Euler angles of the joint rotations ``Q (N, 3, 3)``, row i in whichever Euler solution
    lies nearer the limits ``low``, ``high (15, 3)`` of joint i mod 15."""
    out = np.zeros((len(Q), 3))
    _call("s2h_limit_angles", len(Q), _floats(Q), _floats(low), _floats(high), out)
    return out


def euler_to_tbs(ang: FloatArray) -> FloatArray:
    """``(N, 3, 3)`` ``Rx(twist) Ry(bend) Rz(splay)`` of the angles ``ang (N, 3)``."""
    out = np.zeros((len(ang), 3, 3))
    _call("s2h_euler_to_tbs", len(ang), _floats(ang), out)
    return out


def hand_local(
    frames: int, parent: IntArray, posed_index: IntArray, posed: FloatArray, rest_local: FloatArray,
    rest_world: FloatArray, a: IntArray, b: IntArray,
) -> FloatArray:  # fmt: skip
    """``(frames, J, 3, 3)`` ``delta_aᵀ delta_b`` of the J joints ``a``, ``b (J,)`` (positions in a chain of
    nodes, parents first: ``parent (C,)``, −1 for a root); node n's local rotation is the quaternion
    ``posed[posed_index[n]] ((k, frames, 4))``, or ``rest_local[n] (C, 3, 3)`` where the index is −1;
    ``delta = world · rest_world[n]ᵀ`` (``rest_world (C, 3, 3)``)."""
    out = np.zeros((frames, len(a), 3, 3))
    status = _call(
        "s2h_hand_local",
        frames, len(parent), _ints(parent), _ints(posed_index), _floats(posed), _floats(rest_local),
        _floats(rest_world), len(a), _ints(a), _ints(b), out,
    )  # fmt: skip
    if status != 0:
        raise MemoryError("the hand-local kernel could not allocate its chain")
    return out


def cosine_sums(a: FloatArray, b: FloatArray) -> tuple[FloatArray, float]:
    """The cosines of the vector pairs of two flat ASMs ``(N, 1740)``, summed over the frames:
    ``(the 400 D^F pairs (400,), the 180 D^P pairs' total)``."""
    pairs, palm = np.zeros(400), np.zeros(1)
    _call("s2h_cosine_sums", len(a), _floats(a), _floats(b), pairs, palm)
    return pairs, float(palm[0])


def lm_solve(*args: Any) -> int:
    """``s2h_solve_contacts`` (see ``_kernels.c``) with the arguments in its order; returns its status."""
    status: int = _call("s2h_solve_contacts", *args)
    return status
