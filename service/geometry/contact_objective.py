"""The contact refinement's objective (:mod:`service.geometry.refine`) as residuals and Jacobian rows that a
Gauss–Newton solver adds to its own: the contact pass solves it alone (the same arithmetic, frame by frame,
in :mod:`service.geometry.contact_solver`'s kernel; the tests check one against the other), the semantic pass
(:mod:`service.geometry.semantic`) may add it to its ASM objective (:class:`ContactTerms`), so the fingers
that the source holds together are kept together while the ASM directions are matched (beyond the paper;
method-spec §9).

A pair nearer than ``near`` σ in the source is pulled to the source's distance (fully below ``near``/2,
fading out towards ``near``), its error counting ∝ 1 / (d_src + 0.15 σ); a pair nearer in the result than
in the source (up to ``near``) is pushed back out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from service.geometry.contact import pair_distances, pair_gradients
from service.geometry.conventions import FloatArray, IntArray, cross
from service.geometry.hand import ROTATED
from service.geometry.kinematics import MOVES, Hands, joint_axes

__all__ = ["ContactTerms", "contact_jacobian", "contact_residuals", "distance_rows", "padded_jacobian"]

_CLOSE = 0.15  # σ: a pair's distance error counts ∝ 1 / (d_src + _CLOSE) (full at contact, ½ at 0.15 σ)


def contact_residuals(d: FloatArray, d_src: FloatArray, near: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Weighted residuals ``(N, 2, P)`` (pull, push) of the distances ``d (N, P)`` against the source's
    ``d_src (N, P)`` (σ units), and their weights (the residual's ∂/∂d); ``near (P,)`` σ."""
    fade = np.clip((near - d_src) / (0.5 * near), 0.0, 1.0)  # 1 below near/2, 0 from near on
    pull_w = np.sqrt(fade) * _CLOSE / (d_src + _CLOSE)  # the closer the pair, the more its error counts
    push_to = np.minimum(d_src, near)
    pull = pull_w * (d - d_src)
    push_w = np.where(d < push_to, np.sqrt(1.0 - fade), 0.0)
    push = push_w * (d - push_to)
    return np.stack([pull, push], axis=1), np.stack([pull_w, push_w], axis=1)


def distance_rows(
    axes: FloatArray, p: FloatArray, frame: IntArray, joints: IntArray, grad: FloatArray
) -> FloatArray:
    """∂d/∂θ of ``M`` pair distances: ``(M, 45)``.

    ``axes (N, 15, 3, 3)`` the world axes of the angles (:func:`~service.geometry.kinematics.joint_axes`),
    ``p (N, 21, 3)`` the positions, ``frame (M,)``, ``joints (M, 3)`` the hand indices each distance depends
    on, ``grad (M, 3, 3)`` its gradient per joint. With ``w`` a joint's axis and ``g`` the gradient at a point
    ``p_h`` downstream of it, ``g · (w × (p_h − p_k)) = w · ((p_h − p_k) × g)``: a sum over the pair's points,
    one dot per angle.
    """
    moved = MOVES[joints]  # (M, 3, 15): point s is downstream of rotated joint q
    g = grad[:, :, None, :] * moved[..., None]  # (M, 3, 15, 3)
    moments = cross(p[frame[:, None], joints], grad)  # (M, 3, 3): p_h × g
    v = np.einsum("msq,msx->mqx", moved, moments) - cross(p[frame][:, ROTATED], g.sum(axis=1))
    out: FloatArray = np.einsum("mqcx,mqx->mqc", axes[frame], v).reshape(len(frame), 45)
    return out


def padded_jacobian(
    frame: IntArray, rows: FloatArray, residuals: FloatArray, frames: int
) -> tuple[FloatArray, FloatArray]:
    """Per-frame Jacobian rows ``rows (M, 45)`` sorted by ``frame (M,)`` and their residuals ``(M,)`` as a
    zero-padded ``J (frames, K, 45)`` and ``r (frames, K)`` (K the most rows of one frame, ≥ 1)."""
    counts = np.bincount(frame, minlength=frames)
    slot = np.arange(frame.size) - np.repeat(np.cumsum(counts) - counts, counts)
    J = np.zeros((frames, max(int(counts.max(initial=0)), 1), 45))
    J[frame, slot] = rows
    r = np.zeros(J.shape[:2])
    r[frame, slot] = residuals
    return J, r


def contact_jacobian(
    model: Hands,
    pose: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    d_src: FloatArray,
    near: FloatArray,
    pairs: IntArray | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The weighted residuals of the contact ``pairs`` (default all 115) at ``pose``: the angles
    ``(N, 5, 3, 3)`` with ``Q, G, p`` from :func:`~service.geometry.kinematics.pose_from_angles`;
    ``d_src (N, P)``, ``near (P,)``.

    Returns ``r (N, 2, P)`` (:func:`contact_residuals`) and the rows with a weight as a zero-padded Jacobian
    ``J (N, K, 45)`` (∂r/∂θ = w ∂d/∂θ, the weights held fixed: Gauss–Newton) with their residuals
    ``(N, K)``."""
    ang, Q, G, p = pose
    d, joints, grad = pair_gradients(p, model.sigma, pairs)
    r, w = contact_residuals(d, d_src, near)
    frame, _, pair = np.nonzero(w > 0)  # only the weighted residuals (a few per frame), sorted by frame
    rows = distance_rows(joint_axes(model, ang, Q, G), p, frame, joints[pair], grad[frame, pair])
    J, res = padded_jacobian(frame, rows * w[w > 0][:, None], r[w > 0], len(ang))
    return r, J, res


@dataclass(frozen=True)
class ContactTerms:
    """``weight ×`` the contact objective (module docstring) of ``N`` frames, over all 115 pairs, for a
    Gauss–Newton solver over the 45 TBS Euler angles.

    Attributes:
        d_src: ``(N, 115) float64`` the source's contact distances (σ units).
        near: ``(115,)`` σ, each pair's ``near`` (``ContactRefinement.pair_near`` of
            :mod:`service.geometry.refine`).
        weight: the terms' weight against the other solver's squared residuals.
    """

    d_src: FloatArray
    near: FloatArray
    weight: float

    def take(self, idx: IntArray | slice) -> ContactTerms:
        return ContactTerms(self.d_src[idx], self.near, self.weight)

    def cost(self, model: Hands, p: FloatArray) -> FloatArray:
        """``(N,)`` weighted sum of squared residuals at the positions ``p (N, 21, 3)``."""
        r, _ = contact_residuals(pair_distances(p, model.sigma), self.d_src, self.near)
        out: FloatArray = self.weight * np.sum(r**2, axis=(1, 2))
        return out

    def normal_equations(
        self, model: Hands, ang: FloatArray, Q: FloatArray, G: FloatArray, p: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Gauss–Newton ``JᵀJ (N, 45, 45)`` and ``Jᵀr (N, 45, 1)`` of the weighted residuals at angles
        ``ang (N, 5, 3, 3)`` posed as ``Q, G, p`` (:func:`~service.geometry.kinematics.pose_from_angles`)."""
        _, J, res = contact_jacobian(model, (ang, Q, G, p), self.d_src, self.near)
        Jt = np.swapaxes(J, 1, 2)
        JtJ: FloatArray = self.weight * (Jt @ J)
        Jtr: FloatArray = self.weight * (Jt @ res[..., None])
        return JtJ, Jtr
