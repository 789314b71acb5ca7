"""The Copy, TBS Copy (method-spec §7.3) and direction-copy baselines.

* **Copy**: the source's hand-local rotations of the 15 finger joints go straight into the target rig (wrist
  and tips identity), then FK.
* **TBS Copy**: ``Q_A = tbs_from_local(L_A)`` on the source, then ``L_B = R_B M_B Q_A M_Bᵀ`` on the target
  (§2.7). Between a left and a right hand Q is mirrored by conjugation (§10.3).
* **Direction copy** (not in the paper: what engines' aligned retargeters give): each target finger bone
  takes the direction of the source's bone in the palm frame (the canonical wrist frames of §10.2, mirrored
  across sides), by the swing-only rotation from where its parent left it, root to tip.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.canonical import CANONICAL_MIRROR, canonical_frame
from service.geometry.conventions import FloatArray, check_shape, cross, normalize
from service.geometry.hand import FINGER_JOINTS, HAND_PARENTS, ROTATED, HandModel
from service.geometry.mirror import mirror_tbs
from service.geometry.skeleton import forward_kinematics
from service.geometry.tbs import local_from_tbs, tbs_from_local

__all__ = ["copy_retarget", "direction_copy", "swing", "tbs_copy"]


def copy_retarget(L_src: ArrayLike) -> FloatArray:
    """Copy baseline (§7.3): keep the 15 rotated joints' local rotations; wrist and tips identity.

    Args:
        L_src: ``(..., 21, 3, 3) float64`` source hand-local rotations.

    Returns:
        ``L_dst : (..., 21, 3, 3) float64`` for the target rig (run its FK for positions).
    """
    src = check_shape(L_src, "... 21 3 3", "L_src")
    out = np.zeros_like(src)
    out[..., :, 0, 0] = out[..., :, 1, 1] = out[..., :, 2, 2] = 1.0
    out[..., ROTATED, :, :] = src[..., ROTATED, :, :]
    return out


def tbs_copy(L_src: ArrayLike, src: HandModel, dst: HandModel) -> FloatArray:
    """TBS Copy baseline (§7.3): copy Q_tbs from the source hand to the target hand.

    Args:
        L_src: ``(..., 21, 3, 3) float64`` source hand-local rotations.
        src: the source hand.
        dst: the target hand; if its side differs from ``src``'s, Q is mirrored (``S Q S``, §10.3).

    Returns:
        ``L_dst : (..., 21, 3, 3) float64``; wrist and tips identity.
    """
    q = tbs_from_local(L_src, src.R, src.M)
    if src.side != dst.side:
        q = mirror_tbs(q)
    return local_from_tbs(q, dst.R, dst.M)


def swing(a: FloatArray, b: FloatArray) -> FloatArray:
    """The shortest rotation taking unit vectors ``a`` to ``b`` (``(..., 3)`` each): ``(..., 3, 3) float64``.
    Opposite vectors turn by π about an axis perpendicular to ``a``."""
    axis = cross(a, b)
    sin = np.linalg.norm(axis, axis=-1)
    cos = np.sum(a * b, axis=-1)
    helper = np.where(np.abs(a[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    fallback = normalize(cross(a, helper))
    k = np.where((sin > 1e-12)[..., None], axis / np.maximum(sin, 1e-300)[..., None], fallback)
    return rotation_about(k, np.arctan2(sin, cos))


def rotation_about(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Rotations ``(..., 3, 3) float64`` by ``angle (...)`` radians about unit ``axis (..., 3)``
    (Rodrigues)."""
    K = np.zeros((*axis.shape[:-1], 3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = axis[..., 2], -axis[..., 1], axis[..., 0]
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    out: FloatArray = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    return out


def direction_copy(L_src: ArrayLike, src: HandModel, dst: HandModel) -> FloatArray:
    """Direction-copy baseline: the target's finger bones point where the source's do, in the palm frame.

    Args:
        L_src: ``(..., 21, 3, 3) float64`` source hand-local rotations.
        src: the source hand.
        dst: the target hand; if its side differs from ``src``'s, the directions are mirrored across the
            palm's lateral axis (``C_B D C_Aᵀ``, §10.2).

    Returns:
        ``L_dst : (..., 21, 3, 3) float64``; wrist and tips identity, each rotated joint a swing (no twist
        about its bone beyond what its parents' swings carry).
    """
    L = check_shape(L_src, "... 21 3 3", "L_src")
    G_src = forward_kinematics(HAND_PARENTS, src.rest_offsets, L)[0]
    mirror = CANONICAL_MIRROR if src.side != dst.side else np.eye(3)
    to_dst = canonical_frame(dst.rest_pos, dst.side) @ mirror @ canonical_frame(src.rest_pos, src.side).T
    out = np.zeros_like(L)
    out[..., :, :, :] = np.eye(3)
    G = out.copy()  # the target's global rotations, filled root to tip
    for j in range(3):
        h = FINGER_JOINTS[:, j]  # (5,) this level's joints
        c = FINGER_JOINTS[:, j + 1]  # their children
        parent = G[..., HAND_PARENTS[h], :, :]  # (..., 5, 3, 3)
        want = normalize(np.einsum("ab,...fbc,fc->...fa", to_dst, G_src[..., h, :, :], src.rest_offsets[c]))
        have = normalize(np.einsum("...fab,fb->...fa", parent, dst.rest_offsets[c]))
        G[..., h, :, :] = swing(have, want) @ parent
        out[..., h, :, :] = np.swapaxes(parent, -1, -2) @ G[..., h, :, :]
    return out
