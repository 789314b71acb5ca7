"""Differentiable torch twins of the service.geometry maths used inside the losses.

Everything is batched over leading dims ``...`` and uses rotation matrices (column vectors, ``p' = R @ p``).
Hand order, parents and index tables are those of §1.1 (fingers middle, ring, pinky, index, thumb;
h = 1 + 4f + j).
The numpy implementations in :mod:`service.geometry` are the reference; ``tests/models`` checks agreement.

* :func:`forward_kinematics` — §3: G_h = G_par L_h, p_h = p_par + G_par o_h.
* :func:`local_from_tbs` — §2.7: L_k = R_k M_k Q_k M_kᵀ for the 15 rotated joints, identity elsewhere.
* :func:`asm` / :func:`asm_flat` — §4: D^F_{k,m} = F_kᵀ (p_m − p_k) / σ, D^P_{k,n} = F_kᵀ (a_n − p_k) / σ.
* :func:`sixd_to_matrix` / :func:`matrix_to_sixd` — §0.2 (pytorch3d rows convention).
* :func:`tbs_euler` — §0.2 / §6.3 intrinsic XYZ with the *correct* asin clamp (``compat_asin_bug`` reproduces
  the released code's [−π/2, 2/π] clamp).
* :func:`limit_angles` — of the two Euler solutions of each joint, the one nearer the limits
  (:func:`service.geometry.metrics.limit_angles`): a flexion past 90° stays a flexion.
* :func:`semantic_weights`, :func:`cosine`, :func:`anatomical_loss` — §4.3, §6.2, §6.3 (per-joint bend
  maxima, :data:`service.geometry.metrics.ANATOMICAL_LIMITS`).
"""

from __future__ import annotations

import math
from functools import cache

import torch

from service.geometry.metrics import ANATOMICAL_LIMITS, AnatomicalLimits

HAND_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9, 10, 11, 0, 13, 14, 15, 0, 17, 18, 19)
ROTATED: tuple[int, ...] = tuple(1 + 4 * f + j for f in range(5) for j in range(3))  # 15 hand indices
FINGER_ROOTS: tuple[int, ...] = (1, 5, 9, 13, 17)  # middle, ring, pinky, index MCP; thumb CMC
EPS = 1e-12


def _levels(parents: tuple[int, ...]) -> list[list[int]]:
    """Joints grouped by depth (root excluded) so FK runs one batched matmul per level."""
    depth = [0] * len(parents)
    for h in range(1, len(parents)):
        depth[h] = depth[parents[h]] + 1
    return [[h for h in range(len(parents)) if depth[h] == d] for d in range(1, max(depth) + 1)]


def forward_kinematics(
    offsets: torch.Tensor, local_rot: torch.Tensor, parents: tuple[int, ...] = HAND_PARENTS
) -> tuple[torch.Tensor, torch.Tensor]:
    """§3. offsets (..., J, 3), local_rot (..., J, 3, 3) -> global_rot (..., J, 3, 3), pos (..., J, 3).

    Root: G_0 = L_0, p_0 = o_0 (the hand's wrist has L_0 = I and o_0 = 0).
    """
    shape = torch.broadcast_shapes(offsets.shape[:-2], local_rot.shape[:-3])
    offsets = offsets.expand(*shape, *offsets.shape[-2:])
    local_rot = local_rot.expand(*shape, *local_rot.shape[-3:])
    G: dict[int, torch.Tensor] = {0: local_rot[..., 0, :, :]}
    p: dict[int, torch.Tensor] = {0: offsets[..., 0, :]}
    for level in _levels(parents):
        par = [parents[h] for h in level]
        Gp = torch.stack([G[q] for q in par], dim=-3)  # (..., n, 3, 3)
        pp = torch.stack([p[q] for q in par], dim=-2)  # (..., n, 3)
        Gh = Gp @ local_rot[..., level, :, :]  # (..., n, 3, 3)
        ph = pp + (Gp @ offsets[..., level, :, None])[..., 0]  # (..., n, 3)
        for i, h in enumerate(level):
            G[h], p[h] = Gh[..., i, :, :], ph[..., i, :]
    J = len(parents)
    return torch.stack([G[h] for h in range(J)], dim=-3), torch.stack([p[h] for h in range(J)], dim=-2)


def local_from_tbs(Q: torch.Tensor, R: torch.Tensor, M: torch.Tensor) -> torch.Tensor:
    """§2.7. Q (..., 5, 3, 3, 3), R (..., 21, 3, 3), M (..., 20, 3, 3) -> L (..., 21, 3, 3).

    L_k = R_k M_k Q_k M_kᵀ for the 15 rotated joints; wrist and tips are the identity.
    """
    rot = list(ROTATED)
    Rk = R[..., rot, :, :]  # (..., 15, 3, 3)
    Mk = M[..., [h - 1 for h in rot], :, :]  # (..., 15, 3, 3)
    Qk = Q.reshape(*Q.shape[:-4], 15, 3, 3)  # (..., 5, 3, 3, 3) -> (..., 15, 3, 3)
    L_rot = Rk @ Mk @ Qk @ Mk.transpose(-1, -2)  # (..., 15, 3, 3)
    eye = torch.eye(3, dtype=L_rot.dtype, device=L_rot.device).expand(*L_rot.shape[:-3], 1, 3, 3)
    table = torch.cat([L_rot, eye], dim=-3)  # (..., 16, 3, 3); index 15 is the identity
    gather = [rot.index(h) if h in rot else 15 for h in range(21)]
    return table[..., gather, :, :]  # (..., 21, 3, 3)


def tbs_from_local(L: torch.Tensor, R: torch.Tensor, M: torch.Tensor) -> torch.Tensor:
    """§2.7 inverse. L (..., 21, 3, 3) -> Q (..., 5, 3, 3, 3), Q_k = M_kᵀ R_kᵀ L_k M_k."""
    rot = list(ROTATED)
    Rk, Lk = R[..., rot, :, :], L[..., rot, :, :]  # (..., 15, 3, 3)
    Mk = M[..., [h - 1 for h in rot], :, :]
    Q = Mk.transpose(-1, -2) @ Rk.transpose(-1, -2) @ Lk @ Mk  # (..., 15, 3, 3)
    return Q.reshape(*Q.shape[:-3], 5, 3, 3, 3)


def palm_anchors(pos: torch.Tensor) -> torch.Tensor:
    """§4.1. pos (..., 21, 3) -> anchors (..., 9, 3)."""
    w = pos[..., 0:1, :]  # (..., 1, 3)
    roots = pos[..., list(FINGER_ROOTS[:4]), :]  # (..., 4, 3)
    thumb = pos[..., FINGER_ROOTS[4] : FINGER_ROOTS[4] + 1, :]  # (..., 1, 3)
    return torch.cat([(2 * w + roots) / 3, (w + 2 * roots) / 3, (w + thumb) / 2], dim=-2)


def asm(global_rot: torch.Tensor, pos: torch.Tensor, M: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """§4.2. global_rot (..., 21, 3, 3), pos (..., 21, 3), M (..., 20, 3, 3)
    -> D_F (..., 20, 20, 3), D_P (..., 20, 9, 3)."""
    F = global_rot[..., 1:, :, :] @ M  # (..., 20, 3, 3) world TBS frames F_k = G_h(k) M_k
    pos = pos - pos[..., :1, :]  # wrist-relative
    sigma = torch.linalg.vector_norm(pos[..., 1, :], dim=-1)  # (...,) σ = ‖p_Middle1 − p_wrist‖
    pts = torch.cat([pos[..., 1:, :], palm_anchors(pos)], dim=-2)  # (..., 29, 3): 20 joints, 9 anchors
    proj = F.transpose(-1, -2) @ pts[..., None, :, :].transpose(-1, -2)  # (..., 20, 3, 29) = F_kᵀ p_q
    own = torch.diagonal(proj[..., :20], dim1=-3, dim2=-1)  # (..., 3, 20) = F_kᵀ p_k
    rel = (proj - own.transpose(-1, -2)[..., None]).transpose(-1, -2)  # (..., 20, 29, 3)
    rel = rel / sigma[..., None, None, None]
    D_F, D_P = rel[..., :20, :], rel[..., 20:, :]  # (..., 20, 20, 3), (..., 20, 9, 3)
    return D_F, D_P


def asm_flat(D_F: torch.Tensor, D_P: torch.Tensor) -> torch.Tensor:
    """§5.1 channel layout: (..., 20, 20, 3), (..., 20, 9, 3) -> (..., 1740)."""
    return torch.cat([D_F.flatten(-3), D_P.flatten(-3)], dim=-1)  # 1200 + 540


def asm_unflat(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of :func:`asm_flat`: (..., 1740) -> D_F (..., 20, 20, 3), D_P (..., 20, 9, 3)."""
    return x[..., :1200].unflatten(-1, (20, 20, 3)), x[..., 1200:].unflatten(-1, (20, 9, 3))


def sixd_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """§0.2: (..., 6) -> (..., 3, 3) with rows b1, b2, b3 (Gram–Schmidt)."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = torch.nn.functional.normalize(a1, dim=-1, eps=EPS)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1, eps=EPS)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-2)


def matrix_to_sixd(R: torch.Tensor) -> torch.Tensor:
    """§0.2: (..., 3, 3) -> (..., 6), the first two rows."""
    return R[..., :2, :].flatten(-2)


def rot6d_to_tbs(rot6d: torch.Tensor) -> torch.Tensor:
    """Network output (B, 90, T) -> Q_tbs (B, T, 5, 3, 3, 3), channel (f·3 + j)·6 + d (§5.1)."""
    x = rot6d.transpose(1, 2).unflatten(-1, (5, 3, 6))  # (B, T, 90) -> (B, T, 5, 3, 6)
    return sixd_to_matrix(x)  # (B, T, 5, 3, 3, 3)


def tbs_euler(
    Q: torch.Tensor, compat_asin_bug: bool = False
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """§0.2 intrinsic XYZ, R = Rx(twist) Ry(bend) Rz(splay): (..., 3, 3) -> (twist, bend, splay) each (...).

    The bend uses asin(R02) clamped to [−1 + 1e-7, 1 − 1e-7] (§6.3). ``compat_asin_bug`` clamps to
    [−π/2 + 1e-7, 2/π − 1e-7] like the released code (bend saturates at 39.5°).
    """
    lo, hi = (-math.pi / 2 + 1e-7, 2 / math.pi - 1e-7) if compat_asin_bug else (-1 + 1e-7, 1 - 1e-7)
    twist = torch.atan2(-Q[..., 1, 2], Q[..., 2, 2])
    bend = torch.asin(Q[..., 0, 2].clamp(lo, hi))
    splay = torch.atan2(-Q[..., 0, 1], Q[..., 0, 0])
    return twist, bend, splay


def limit_angles(Q: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """TBS Euler angles (twist, bend, splay) of each joint in the Euler solution nearer the limits (§6.3).

    Q (..., 5, 3, 3, 3); low, high (5, 3, 3) -> (..., 5, 3, 3). Every rotation has two XYZ solutions,
    (t, b, s) from :func:`tbs_euler` and (t ∓ π, ±π − b, s ∓ π); a 95° flexion comes out of the first as an
    85° bend with twist and splay near ±π. Per joint, the one whose summed excess over [low, high] is
    smaller is taken (the first on a tie), exactly as :func:`service.geometry.metrics.limit_angles`.
    """
    tw, be, sp = tbs_euler(Q)
    ang = torch.stack([tw, be, sp], dim=-1)  # (..., 5, 3, 3)
    alt = torch.stack(
        [
            tw - math.pi * torch.sign(tw),
            math.pi * torch.where(be < 0, -1.0, 1.0).to(be.dtype) - be,
            sp - math.pi * torch.sign(sp),
        ],
        dim=-1,
    )

    def excess(a: torch.Tensor) -> torch.Tensor:
        return (torch.relu(a - high) + torch.relu(low - a)).sum(-1)

    return torch.where((excess(alt) < excess(ang))[..., None], alt, ang)


@cache
def _bounds(limits: AnatomicalLimits) -> tuple[torch.Tensor, torch.Tensor]:
    low, high = limits.bounds()
    return torch.from_numpy(low), torch.from_numpy(high)


def anatomical_loss(
    Q: torch.Tensor, compat_asin_bug: bool = False, limits: AnatomicalLimits = ANATOMICAL_LIMITS
) -> torch.Tensor:
    """§6.3. Q (B, T, 5, 3, 3, 3) -> scalar: squared excess over ``limits`` summed over fingers, joints and
    terms, mean over (B, T).

    The angles are :func:`limit_angles` (the Euler solution nearer the limits), and the upper bends are
    per joint (:data:`~service.geometry.metrics.ANATOMICAL_LIMITS`: MCP 100°, PIP 115°, DIP 90°, thumb 90°),
    so a fist is neither capped at 90° nor read as a twist. With :data:`CODE_LIMITS
    <service.geometry.metrics.CODE_LIMITS>` the terms are the code's table. ``compat_asin_bug``: the released
    code's decomposition (plain solution, saturating asin). Equal to
    :func:`service.geometry.metrics.anatomical_loss` (tests/models).
    """
    low, high = (b.to(Q.dtype) for b in _bounds(limits))
    if compat_asin_bug:
        ang = torch.stack(tbs_euler(Q, compat_asin_bug), dim=-1)
    else:
        ang = limit_angles(Q, low, high)
    excess = torch.relu(ang - high) + torch.relu(low - ang)  # (..., 5, 3, 3)
    return excess.square().sum((-3, -2, -1)).mean()


def semantic_weights(D_F: torch.Tensor, unweighted: float = 0.05) -> torch.Tensor:
    """§4.3: w_{k,m} = softmin_m ‖D^F_{k,m}‖ + 0.05. (..., 20, 20, 3) -> (..., 20, 20)."""
    return torch.softmax(-torch.linalg.vector_norm(D_F, dim=-1), dim=-1) + unweighted


def cosine(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """ĉ(u, v) over the last axis; a zero vector gives 0 (eps 1e-12, §4.2)."""
    nu = torch.linalg.vector_norm(u, dim=-1).clamp_min(EPS)
    nv = torch.linalg.vector_norm(v, dim=-1).clamp_min(EPS)
    return (u * v).sum(-1) / (nu * nv)


def euler_to_matrix(e: torch.Tensor) -> torch.Tensor:
    """§0.2: (..., 3) (twist, bend, splay) -> (..., 3, 3) = Rx(twist) Ry(bend) Rz(splay)."""
    cx, cy, cz = torch.cos(e).unbind(-1)
    sx, sy, sz = torch.sin(e).unbind(-1)
    row0 = torch.stack([cy * cz, -cy * sz, sy], dim=-1)
    row1 = torch.stack([cx * sz + sx * sy * cz, cx * cz - sx * sy * sz, -sx * cy], dim=-1)
    row2 = torch.stack([sx * sz - cx * sy * cz, sx * cz + cx * sy * sz, cx * cy], dim=-1)
    return torch.stack([row0, row1, row2], dim=-2)
