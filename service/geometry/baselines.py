"""The Copy and TBS Copy baselines (method-spec §7.3).

* **Copy**: the source's hand-local rotations of the 15 finger joints go straight into the target rig (wrist
  and tips identity), then FK.
* **TBS Copy**: ``Q_A = tbs_from_local(L_A)`` on the source, then ``L_B = R_B M_B Q_A M_Bᵀ`` on the target
  (§2.7). Between a left and a right hand Q is mirrored by conjugation (§10.3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.conventions import FloatArray, check_shape
from service.geometry.hand import ROTATED, HandModel
from service.geometry.mirror import mirror_tbs
from service.geometry.tbs import local_from_tbs, tbs_from_local

__all__ = ["copy_retarget", "tbs_copy"]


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
