"""Canonical wrist frame and the network's static input (method-spec §5.1, §10.2, §10.3).

The canonical frame (a documented deviation, §10.2): ``x = u`` (palm forward, §2.8), ``y = n_palm``
(dorsal), ``z = x × y``. For a right hand z points from the index side towards the pinky; for a left hand
it points from the pinky towards the index. Expressing the static inputs in this frame removes any dependence
on Y-up/Z-up, T-/A-pose or arm direction; the ASM and Q_tbs are invariant already.

Mirroring (§10.3, derived): if the left hand is ``P`` × the right hand (any reflection P), then
``n_L = P n_R`` and ``u_L = P u_R`` but ``z_L = −P z_R``, so ``C_L = P C_R D`` with ``D = diag(1, 1, −1)``.
Canonical left coordinates are therefore the right ones reflected by **D** (the lateral axis, z), and the
left TBS columns map as ``C_Lᵀ M_L = D (C_Rᵀ M_R) S`` with ``S = diag(1, −1, 1)``. A left hand's static input
is made right-equivalent by ``o ← D o`` and ``M ← D M S`` (reflect, then negate the b column).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.conventions import FloatArray, check_shape
from service.geometry.hand import MIDDLE1, HandModel, check_side
from service.geometry.mirror import MIRROR_TBS
from service.geometry.tbs import palm_forward, palm_normal

__all__ = [
    "CANONICAL_MIRROR",
    "STATIC_CHANNELS",
    "canonical_frame",
    "canonical_rest",
    "static_input",
]

STATIC_CHANNELS = 243
"""63 normalised offsets (channel h·3 + xyz) + 180 M entries (channel 63 + k·9 + row·3 + col), §5.1."""

CANONICAL_MIRROR: FloatArray = np.diag([1.0, 1.0, -1.0])
"""``D``: the left ↔ right reflection *in the canonical frame* (the lateral z axis)."""
CANONICAL_MIRROR.setflags(write=False)


def canonical_frame(rest_pos: ArrayLike, side: str) -> FloatArray:
    """The canonical wrist frame ``C`` (§10.2): columns ``x = u``, ``y = n_palm``, ``z = x × y``.

    Args:
        rest_pos: ``(..., 21, 3) float64`` rest positions in hand order (armature frame).
        side: ``"left"`` or ``"right"``.

    Returns:
        ``C : (..., 3, 3) float64`` rotation; ``v_armature = C v_canonical``, ``v_canonical = Cᵀ v_armature``.
    """
    p = check_shape(rest_pos, "... 21 3", "rest_pos")
    n = palm_normal(p, side)
    u = palm_forward(p, side)
    return np.stack([u, n, np.cross(u, n)], axis=-1)


def canonical_rest(model: HandModel, mirror_left: bool = True) -> tuple[FloatArray, FloatArray]:
    """Rest offsets and TBS frames of a hand in its canonical frame, normalised by ``‖o_Middle1‖``.

    Args:
        model: the hand.
        mirror_left: for a left hand, return the right-hand equivalent (``D o``, ``D M S``; module docstring).

    Returns:
        ``(offsets (21, 3) float64 dimensionless, M (20, 3, 3) float64 columns t, b, s)``.
    """
    side = check_side(model.side)
    c = canonical_frame(model.rest_pos, side)
    off = model.rest_offsets @ c / float(np.linalg.norm(model.rest_offsets[MIDDLE1]))  # (21, 3) = Cᵀ o
    m = c.T @ model.M  # (20, 3, 3)
    if side == "left" and mirror_left:
        off = off @ CANONICAL_MIRROR
        m = CANONICAL_MIRROR @ m @ MIRROR_TBS
    return off, m


def static_input(model: HandModel) -> FloatArray:
    """The network's static vector (§5.1) in the canonical frame, right-hand equivalent for left hands.

    Layout: channels ``h·3 + xyz`` (h = 0..20) hold ``Cᵀ o_h / ‖o_Middle1‖`` (wrist 0, tips included);
    channels ``63 + k·9 + 3·row + col`` hold ``(Cᵀ M_k)[row, col]`` (row-major, axes as columns:
    ``[t_x b_x s_x t_y b_y s_y t_z b_z s_z]``). Left hands: see :func:`canonical_rest`.

    Args:
        model: the target hand.

    Returns:
        ``(243,) float64``.
    """
    off, m = canonical_rest(model)
    return np.concatenate([off.reshape(63), m.reshape(180)])
