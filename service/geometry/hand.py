"""The canonical 21-joint hand (method-spec §1.1) and :class:`HandModel`, the per-rig cache (§12 step 1).

Hand order: fingers ``middle, ring, pinky, index, thumb`` (f = 0..4), joints j = 0..3 (j = 3 the tip),
hand index ``h = 1 + 4f + j`` (``h = 0`` the wrist), ASM index ``k = h − 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.conventions import (
    DegenerateHandError,
    FloatArray,
    Side,
    check_shape,
)
from service.geometry.layout import (
    FINGER_JOINTS,
    FINGER_ROOTS,
    FINGERS,
    HAND_PARENTS,
    JOINT_NAMES,
    K_OF_ROTATED,
    MIDDLE1,
    N_FINGER_JOINTS,
    N_HAND,
    ROTATED,
    TIPS,
    WRIST,
    check_side,
    hand_index,
)
from service.geometry.skeleton import Skeleton, forward_kinematics
from service.geometry.tbs import flattening, tbs_frames

__all__ = [
    "FINGERS",
    "FINGER_JOINTS",
    "FINGER_ROOTS",
    "HAND_PARENTS",
    "JOINT_NAMES",
    "K_OF_ROTATED",
    "MIDDLE1",
    "N_FINGER_JOINTS",
    "N_HAND",
    "ROTATED",
    "TIPS",
    "WRIST",
    "HandModel",
    "check_side",
    "hand_index",
]


def _offsets_from_positions(rest_pos: FloatArray) -> FloatArray:
    off = rest_pos - rest_pos[..., HAND_PARENTS, :]
    off[..., 0, :] = 0.0
    return off


@dataclass(frozen=True, eq=False)
class HandModel:
    """Everything the method caches for one hand of one rig at registration (§12 step 1).

    Build it with :meth:`HandModel.build`; the fields are read-only arrays.

    Attributes:
        side: ``"left"`` or ``"right"`` (chooses the palm-normal sign, §2.8).
        rest_offsets: ``(21, 3) float64`` hand-order rest offsets ``o_h = p_h − p_par(h)`` in the armature
            frame (rig units); ``o_0 = 0``.
        rest_pos: ``(21, 3) float64`` wrist-relative rest positions (FK of ``rest_offsets`` with L = I).
        M: ``(20, 3, 3) float64`` rest TBS frames, columns (twist, bend, splay), tips included (§2.2 step 10,
            §2.6).
        R: ``(21, 3, 3) float64`` flattening rotations; identity for the wrist and the tips (§2.8).
        sigma: hand size ``‖o_Middle1‖`` in rig units (§4.2).
    """

    side: Side
    rest_offsets: FloatArray
    rest_pos: FloatArray
    M: FloatArray
    R: FloatArray
    sigma: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "side", check_side(self.side))
        for name, spec in (("rest_offsets", "21 3"), ("rest_pos", "21 3"), ("M", "20 3 3"), ("R", "21 3 3")):
            arr = check_shape(getattr(self, name), spec, name).copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "sigma", float(self.sigma))

    @classmethod
    def build(cls, rest_pos: ArrayLike, bend_axes: ArrayLike, side: str) -> HandModel:
        """Compute the cached quantities of a hand from its rest joints and one bend axis per finger.

        Args:
            rest_pos: ``(21, 3) float64`` rest joint positions in hand order, armature frame (rig units, any
                origin: the wrist is subtracted).
            bend_axes: ``(5, 3) float64`` one bend (hinge) axis per finger, armature frame, any length; it is
                Gram–Schmidt-orthogonalised per joint (§2.2 step 10). Its sign decides the sign of s
                (s = t × b must point dorsally for positive bend = flexion, §2.1); it is not altered here.
            side: ``"left"`` or ``"right"``.

        Returns:
            A :class:`HandModel`.

        Raises:
            ShapeError: wrong shapes.
            DegenerateHandError: zero-length bones, σ = 0, a degenerate palm, or a bend axis parallel
                to a bone.
        """
        s = check_side(side)
        pos = check_shape(rest_pos, "21 3", "rest_pos")
        bend = check_shape(bend_axes, "5 3", "bend_axes")
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(bend))):
            raise DegenerateHandError("rest_pos and bend_axes must be finite")
        pos = pos - pos[WRIST]
        offsets = _offsets_from_positions(pos)
        return cls.from_offsets(offsets, bend, s)

    @classmethod
    def from_offsets(cls, rest_offsets: ArrayLike, bend_axes: ArrayLike, side: str) -> HandModel:
        """As :meth:`build`, from hand-order rest offsets ``(21, 3)`` (``o_0`` is ignored and set to 0)."""
        s = check_side(side)
        off = check_shape(rest_offsets, "21 3", "rest_offsets").copy()
        bend = check_shape(bend_axes, "5 3", "bend_axes")
        if not (np.all(np.isfinite(off)) and np.all(np.isfinite(bend))):
            raise DegenerateHandError("rest_offsets and bend_axes must be finite")
        off[WRIST] = 0.0
        lengths = np.linalg.norm(off[1:], axis=-1)
        if np.any(lengths <= 0.0) or np.min(lengths) < 1e-9 * max(float(np.max(lengths)), 1e-300):
            h = int(np.argmin(lengths)) + 1
            raise DegenerateHandError(f"zero-length bone into joint {JOINT_NAMES[h]}")
        pos = forward_kinematics(HAND_PARENTS, off, np.broadcast_to(np.eye(3), (N_HAND, 3, 3)))[1]
        sigma = float(np.linalg.norm(off[MIDDLE1]))
        M = tbs_frames(pos, bend)
        R = flattening(off, s)
        return cls(s, off, pos, M, R, sigma)

    @property
    def bend_axes(self) -> FloatArray:
        """``(5, 3) float64`` the bend axis of each finger at its DIP/IP (``M[4f + 2][:, 1]``)."""
        out: FloatArray = self.M[FINGER_JOINTS[:, 2] - 1, :, 1].copy()
        return out

    def skeleton(self) -> Skeleton:
        """This hand as a :class:`~service.geometry.skeleton.Skeleton` (names :data:`JOINT_NAMES`)."""
        return Skeleton(JOINT_NAMES, HAND_PARENTS, self.rest_offsets)

    def fk(self, local_rot: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """FK (§3) of hand-local rotations ``(..., 21, 3, 3)`` on this hand.

        Returns ``(global_rot (..., 21, 3, 3), pos (..., 21, 3))`` float64, rig units.

        The wrist's rotation is used as given (pass the identity, §0.2); positions are wrist-relative.
        """
        return forward_kinematics(HAND_PARENTS, self.rest_offsets, local_rot)
