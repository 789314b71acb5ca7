"""The contact refinement's Levenberg–Marquardt solve (:mod:`service.geometry.refine`), frame by frame in
the compiled kernel (:mod:`service.geometry.native`): the residuals and rows of
:mod:`service.geometry.contact_objective`, the pose of :func:`service.geometry.kinematics.pose_from_angles`,
each frame stopping at its own convergence.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from service.geometry import native
from service.geometry.contact import _PAIR_A, _PAIR_B, _PAIR_JOINTS, _PAIR_TIP, N_CONTACT_PAIRS
from service.geometry.conventions import FloatArray, IntArray
from service.geometry.hand import HandModel

__all__ = ["LMSettings", "solve_contacts"]


@dataclass(frozen=True)
class LMSettings:
    """The solver's constants.

    Attributes:
        iterations: the most Levenberg–Marquardt steps per frame.
        prior: weight of ``Σ (θ − θ₀)²`` (radians²) against the squared distance residuals (σ²).
        damping: the initial damping (÷ 3 after an accepted step, × 10 after a rejected one).
        converged, relative: a frame stops once an accepted step gains less than ``max(converged,
            relative × cost)``.
    """

    iterations: int
    prior: float
    damping: float
    converged: float
    relative: float


def solve_contacts(
    models: Sequence[HandModel],
    hand: IntArray,
    start: FloatArray,
    ang0: FloatArray,
    bounds: tuple[FloatArray, FloatArray],
    d_src: FloatArray,
    pairs: IntArray,
    near: FloatArray,
    settings: LMSettings,
) -> FloatArray:
    """Levenberg–Marquardt on ``N`` frames, each on its own hand and with its own damping.

    Args:
        models: the hands; ``hand (N,)`` each frame's index into them.
        start: ``(N, 5, 3, 3) float64`` the starting angles (radians, TBS Euler), inside ``bounds``.
        ang0: ``(N, 5, 3, 3)`` the prior's angles.
        bounds: ``(low, high)``, each ``(N, 5, 3, 3)``.
        d_src: ``(N, P)`` the source's distances (σ units) of the contact ``pairs (P,)`` (indices into
            :data:`~service.geometry.contact.CONTACT_PAIRS`); ``near (P,)`` their ``near`` (σ).
        settings: :class:`LMSettings`.

    Returns:
        ``(N, 5, 3, 3) float64`` the solved angles.
    """
    n = len(start)
    sel = np.ascontiguousarray(pairs, dtype=np.int64)
    if sel.size > N_CONTACT_PAIRS:
        raise ValueError(f"at most {N_CONTACT_PAIRS} pairs, got {sel.size}")
    out = np.array(start, dtype=np.float64, order="C").reshape(n, 45)

    def flat(x: Any, width: int) -> FloatArray:
        return np.ascontiguousarray(np.broadcast_to(np.reshape(x, (-1, width)), (n, width)), dtype=np.float64)

    status = native.lm_solve(
        n,
        np.ascontiguousarray(hand, dtype=np.int64),
        _stacked(tuple(models), "R"),
        _stacked(tuple(models), "M"),
        _stacked(tuple(models), "rest_offsets"),
        np.array([m.sigma for m in models], dtype=np.float64),
        out,
        flat(ang0, 45),
        flat(bounds[0], 45),
        flat(bounds[1], 45),
        flat(d_src, sel.size) if sel.size else np.zeros((n, 1)),
        sel.size,
        np.ascontiguousarray(_PAIR_TIP[sel]),
        np.ascontiguousarray(_PAIR_A[sel]),
        np.ascontiguousarray(_PAIR_B[sel]),
        np.ascontiguousarray(_PAIR_JOINTS[sel]),
        np.ascontiguousarray(near, dtype=np.float64) if sel.size else np.zeros(1),
        settings.iterations,
        settings.prior,
        settings.damping,
        settings.converged,
        settings.relative,
    )
    if status != 0:
        raise ValueError("the contact solver refused its input")
    return out.reshape(n, 5, 3, 3)


def _stacked(models: tuple[HandModel, ...], field: str) -> FloatArray:
    return np.ascontiguousarray(np.stack([getattr(m, field) for m in models]), dtype=np.float64)
