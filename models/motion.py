"""Finger-motion generators in TBS Euler space (method-spec §11.3).

A pose is an array ``(..., 5, 3, 3)`` of Euler angles (radians) per finger f (middle, ring, pinky, index,
thumb), rotated joint j (MCP/CMC, PIP/MCP, DIP/IP) and component (twist, bend, splay), with
Q_tbs = Rx(twist) Ry(bend) Rz(splay) (§0.2, the decomposition the anatomical loss uses, §6.3). Positive
bend is flexion (s dorsal, §2.1); positive splay turns a long finger towards its bend axis b (the thumb side
of a right hand). These poses are rig-independent; :mod:`models.data` turns them into each rig's local
rotations with §2.7 (service.geometry).

Generators (all 30 fps native, seeded with ``numpy.random.Generator``):

1. :func:`random_clip` — anatomically bounded random keyframes (§11.3.1) joined by minimum-jerk transitions;
2. :func:`synergy_clip` — a low-dimensional synergy basis (closure, spread, pointing, thumb opposition)
   driven by smooth random curves (§11.3.2);
3. :func:`gesture_clip` — a gesture library (fist, point, thumbs-up, OK, pinch, V, counting 1–5, spread, …)
   with holds, minimum-jerk transitions and jitter (§11.3.3);
4. :func:`solve_contacts` + :func:`contact_clip` — contact poses (thumb pulp on a fingertip, OK ring,
   fingertips to the palm) solved per rig by a small batched IK, giving true cross-rig semantic targets
   (§11.3.4).

Every pose stays inside the §6.3 limits with anatomical per-joint flexion maxima
(:data:`service.geometry.metrics.ANATOMICAL_LIMITS`: MCP 100°, PIP 115°, DIP 90°, thumb 90°), so the ground
truth never violates the anatomical loss, and fingers flex as far as real ones do (fists included): no joint
is capped at 90°.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from models import torch_kinematics as tk
from service.geometry.metrics import ANATOMICAL_LIMITS

FPS = 30
D = math.pi / 180  # degrees → radians

# Bounds of the random poses, degrees (§11.3.1; inside ANATOMICAL_LIMITS).
MCP_BEND = (-10.0, 100.0)
MCP_SPLAY = (-20.0, 20.0)
PIP_BEND = (0.0, 110.0)
DIP_RATIO = (0.5, 0.85)
THUMB_CMC_BEND = (-30.0, 50.0)
THUMB_CMC_SPLAY = (-45.0, 45.0)
THUMB_MCP_BEND = (0.0, 60.0)
THUMB_IP_BEND = (0.0, 80.0)
TWIST_NOISE = 2.0


def euler_to_matrix(e: np.ndarray) -> np.ndarray:
    """(..., 3) (twist, bend, splay) -> (..., 3, 3) = Rx(twist) Ry(bend) Rz(splay) (§0.2)."""
    out: np.ndarray = tk.euler_to_matrix(torch.from_numpy(np.asarray(e, dtype=np.float64))).numpy()
    return out


def min_jerk(t: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1]."""
    t = np.clip(t, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t**2)


def join_keyframes(
    keys: list[np.ndarray],
    holds: list[float],
    moves: list[float],
    rng: np.random.Generator,
    jitter: float = 0.0,
) -> np.ndarray:
    """Hold key i for ``holds[i]`` s, then move to key i+1 over ``moves[i]`` s (min-jerk) -> (T, 5, 3, 3)."""
    frames: list[np.ndarray] = []
    for i, key in enumerate(keys):
        n_hold = max(1, round(holds[i] * FPS))
        frames.extend([key] * n_hold)
        if i + 1 < len(keys):
            n_move = max(2, round(moves[i] * FPS))
            s = min_jerk(np.arange(1, n_move + 1) / n_move)[:, None, None, None]  # (n, 1, 1, 1)
            frames.extend(list(key + s * (keys[i + 1] - key)))
    clip = np.stack(frames)  # (T, 5, 3, 3)
    if jitter > 0:
        clip = clip + smooth_noise(rng, clip.shape, sigma=jitter * D, cutoff_s=0.3)
    return clip_to_limits(clip)


def smooth_noise(
    rng: np.random.Generator, shape: tuple[int, ...], sigma: float, cutoff_s: float
) -> np.ndarray:
    """Gaussian noise along axis 0, low-passed by a moving Gaussian of width ``cutoff_s`` seconds."""
    T = shape[0]
    width = max(1, round(cutoff_s * FPS))
    k = np.exp(-0.5 * (np.arange(-3 * width, 3 * width + 1) / width) ** 2)
    k /= np.sqrt((k**2).sum())
    raw = rng.normal(size=(T + len(k) - 1, *shape[1:]))
    out = np.apply_along_axis(lambda x: np.convolve(x, k, mode="valid"), 0, raw)  # (T, ...)
    return sigma * out


_MARGIN = 1e-3  # radians inside every limit
TWIST_CLIP = 4 * D  # the twist noise may reach this (the loss penalises any twist a little)
DISTAL_SPLAY_CLIP = 2 * D


def _clip_bounds() -> tuple[np.ndarray, np.ndarray]:
    """``(low, high) (5, 3, 3)``: :data:`ANATOMICAL_LIMITS` with a small margin, twist within ±4° and distal
    splay within ±2° (the small noise of imperfect rigs, §11.3.1)."""
    low, high = ANATOMICAL_LIMITS.bounds()
    low, high = low + _MARGIN, high - _MARGIN
    low[..., 0], high[..., 0] = -TWIST_CLIP, TWIST_CLIP
    low[:, 1:, 2], high[:, 1:, 2] = -DISTAL_SPLAY_CLIP, DISTAL_SPLAY_CLIP
    return low, high


CLIP_LOW, CLIP_HIGH = _clip_bounds()


def clip_to_limits(p: np.ndarray) -> np.ndarray:
    """Clamp a pose (..., 5, 3, 3) into :data:`CLIP_LOW`, :data:`CLIP_HIGH` (the §6.3 limits with anatomical
    per-joint flexion maxima: MCP 100°, PIP 115°, DIP 90°, thumb 90°; twist ±4°, distal splay ±2°)."""
    out: np.ndarray = np.clip(p, CLIP_LOW, CLIP_HIGH)
    return out


# ----------------------------------------------------------------------------------------------------------
# 1. bounded random poses


def random_pose(rng: np.random.Generator) -> np.ndarray:
    """One anatomically bounded random pose (5, 3, 3), radians (§11.3.1)."""
    p = np.zeros((5, 3, 3))
    for f in range(4):
        p[f, 0, 1] = rng.uniform(*MCP_BEND)
        p[f, 0, 2] = rng.uniform(*MCP_SPLAY)
        p[f, 1, 1] = rng.uniform(*PIP_BEND)
        p[f, 2, 1] = rng.uniform(*DIP_RATIO) * p[f, 1, 1] + rng.normal(0, 5)
    p[4, 0, 1] = rng.uniform(*THUMB_CMC_BEND)
    p[4, 0, 2] = rng.uniform(*THUMB_CMC_SPLAY)
    p[4, 1, 1] = rng.uniform(*THUMB_MCP_BEND)
    p[4, 2, 1] = rng.uniform(*THUMB_IP_BEND)
    p[..., 0] = rng.normal(0, TWIST_NOISE, size=(5, 3))
    return clip_to_limits(p * D)


def random_clip(rng: np.random.Generator, seconds: float = 8.0) -> np.ndarray:
    """Random keyframes every 0.4–1.2 s with short holds, min-jerk joined -> (T, 5, 3, 3)."""
    keys, holds, moves, total = [], [], [], 0.0
    while total < seconds:
        keys.append(random_pose(rng))
        holds.append(float(rng.uniform(0.0, 0.4)))
        moves.append(float(rng.uniform(0.4, 1.2)))
        total += holds[-1] + moves[-1]
    return join_keyframes(keys, holds, moves, rng, jitter=1.5)


# ----------------------------------------------------------------------------------------------------------
# 2. synergy model


def synergy_basis() -> tuple[np.ndarray, np.ndarray]:
    """Mean pose and 5 synergy directions (5, 5, 3, 3), radians per unit coefficient (§11.3.2)."""
    mean = np.zeros((5, 3, 3))
    mean[:4, :, 1] = [20, 25, 15]  # relaxed curl
    mean[4, 0, 1], mean[4, 1, 1], mean[4, 2, 1] = 10, 10, 10
    basis = np.zeros((5, 5, 3, 3))
    basis[0, :4, :, 1] = [35, 45, 30]  # grasp closure, long fingers
    basis[0, 4, :, 1] = [10, 15, 20]
    basis[1, :4, 0, 2] = [0, -8, -15, 12]  # spreading
    basis[1, 4, 0, 2] = 15
    basis[2, 3, :, 1] = [-30, -40, -25]  # pointing: index opens, the others close
    basis[2, :3, :, 1] = [[20, 25, 15]] * 3
    basis[3, 4, 0, 1], basis[3, 4, 0, 2], basis[3, 4, 1, 1], basis[3, 4, 2, 1] = 25, 20, 15, 10  # opposition
    basis[4, :, :, 1] = [[10, 10, 5], [15, 15, 10], [20, 20, 15], [0, 0, 0], [0, 0, 0]]  # ulnar fingers
    return mean * D, basis * D


def synergy_clip(rng: np.random.Generator, seconds: float = 8.0) -> np.ndarray:
    """Synergy coefficients as smooth random curves (0.15–0.6 s correlation) -> (T, 5, 3, 3)."""
    mean, basis = synergy_basis()
    T = round(seconds * FPS)
    coeff = np.stack(
        [
            smooth_noise(rng, (T,), sigma=1.0, cutoff_s=float(rng.uniform(0.15, 0.6)))
            for _ in range(len(basis))
        ]
    )  # (5, T)
    coeff[0] = 0.5 + 0.9 * coeff[0]  # closure centred at half-closed
    pose = mean + np.einsum("st,sfjc->tfjc", coeff, basis)  # (T, 5, 3, 3)
    pose = pose + smooth_noise(rng, pose.shape, sigma=3 * D, cutoff_s=0.25)
    pose[..., 0] = rng.normal(0, TWIST_NOISE * D, size=(5, 3))
    return clip_to_limits(pose)


# ----------------------------------------------------------------------------------------------------------
# 3. gesture library


def _hand(
    long: list[tuple[float, float, float, float]], thumb: tuple[float, float, float, float]
) -> np.ndarray:
    """Build a pose from per-finger (mcp, pip, dip, splay) in degrees, fingers middle, ring, pinky, index,
    and thumb (cmc_bend, cmc_splay, mcp, ip)."""
    p = np.zeros((5, 3, 3))
    for f, (mcp, pip, dip, splay) in enumerate(long):
        p[f, :, 1] = [mcp, pip, dip]
        p[f, 0, 2] = splay
    p[4, 0, 1], p[4, 0, 2], p[4, 1, 1], p[4, 2, 1] = thumb
    return p * D


STRAIGHT = (0.0, 5.0, 3.0, 0.0)
CURLED = (92.0, 105.0, 72.0, 0.0)  # not exactly 90°: Euler XYZ's gimbal lock, where twist and splay are one
FIST = (100.0, 110.0, 88.0, 0.0)  # a tight fist: every long-finger joint near its anatomical maximum

GESTURES: dict[str, np.ndarray] = {
    "flat": _hand([STRAIGHT] * 4, (0, 0, 0, 0)),
    "relaxed": _hand([(20, 25, 15, 0), (22, 28, 16, -3), (25, 30, 18, -6), (15, 20, 12, 4)], (10, 5, 10, 10)),
    "spread": _hand([(0, 3, 2, 0), (0, 3, 2, -10), (0, 3, 2, -18), (0, 3, 2, 15)], (-10, 35, 0, 0)),
    "fist_thumb_out": _hand([CURLED] * 4, (20, -20, 25, 20)),
    "fist_thumb_in": _hand([CURLED] * 4, (45, 25, 45, 50)),
    "fist_tight": _hand([FIST] * 4, (30, -15, 45, 60)),
    "fist_tight_thumb_in": _hand([FIST] * 4, (50, 25, 50, 55)),
    "point": _hand([CURLED, CURLED, CURLED, STRAIGHT], (35, 20, 35, 40)),
    "thumbs_up": _hand([CURLED] * 4, (-20, -30, 0, 0)),
    "v_sign": _hand([(0, 3, 2, -5), CURLED, CURLED, (0, 3, 2, 10)], (40, 25, 40, 45)),
    "pistol": _hand([CURLED, CURLED, CURLED, STRAIGHT], (-15, -30, 0, 0)),
    "horns": _hand([CURLED, CURLED, (0, 3, 2, -12), (0, 3, 2, 8)], (40, 25, 40, 45)),
    "call_me": _hand([CURLED, CURLED, (0, 3, 2, -20), CURLED], (-20, -35, 0, 0)),
    "count_1": _hand([CURLED, CURLED, CURLED, STRAIGHT], (40, 25, 40, 45)),
    "count_2": _hand([STRAIGHT, CURLED, CURLED, (0, 3, 2, 6)], (40, 25, 40, 45)),
    "count_3": _hand([STRAIGHT, (0, 3, 2, -6), CURLED, (0, 3, 2, 6)], (40, 25, 40, 45)),
    "count_4": _hand([STRAIGHT, (0, 3, 2, -6), (0, 3, 2, -12), (0, 3, 2, 8)], (45, 30, 45, 50)),
    "count_5": _hand([STRAIGHT, (0, 3, 2, -6), (0, 3, 2, -12), (0, 3, 2, 8)], (-10, 30, 0, 0)),
    "claw": _hand([(10, 80, 60, 0), (10, 80, 60, -5), (10, 80, 60, -10), (10, 80, 60, 5)], (10, 20, 30, 40)),
    "hook": _hand([(0, 95, 70, 0)] * 4, (10, 10, 10, 10)),
    "tripod_open": _hand(
        [(30, 35, 20, 0), (60, 80, 50, 0), (70, 92, 55, 0), (25, 30, 20, 3)], (25, 10, 15, 15)
    ),
    "cup": _hand([(35, 30, 15, 0), (35, 30, 15, -4), (35, 30, 15, -8), (30, 30, 15, 5)], (20, 15, 15, 20)),
}
"""Named keyframes (5, 3, 3), radians. Contact gestures (OK, pinch, …) are solved per rig, see
:data:`CONTACTS`; their initial guesses live in :data:`CONTACT_INIT`."""


def gesture_clip(
    rng: np.random.Generator, seconds: float = 8.0, library: dict[str, np.ndarray] | None = None
) -> np.ndarray:
    """Random gesture sequence with holds (0.2–1 s), min-jerk moves (0.3–0.8 s) and jitter -> (T, 5, 3, 3).

    ``library`` defaults to :data:`GESTURES`; :func:`models.data.gesture_library` adds the real fixture poses.
    """
    lib = library or GESTURES
    pool = sorted(lib)
    keys, holds, moves, total = [], [], [], 0.0
    while total < seconds:
        key = lib[pool[int(rng.integers(len(pool)))]]
        keys.append(clip_to_limits(key + rng.normal(0, 4 * D, size=key.shape)))
        holds.append(float(rng.uniform(0.2, 1.0)))
        moves.append(float(rng.uniform(0.3, 0.8)))
        total += holds[-1] + moves[-1]
    return join_keyframes(keys, holds, moves, rng, jitter=1.0)


# ----------------------------------------------------------------------------------------------------------
# 4. contact poses, solved per rig


@dataclass(frozen=True)
class Contact:
    """A contact gesture: joint pairs (hand indices) that touch, or joints that touch a palm point."""

    pairs: tuple[tuple[int, int], ...] = ()  # (h_a, h_b): ‖p_a − p_b‖ → gap·σ
    palm: tuple[int, ...] = ()  # tips pressed to the palm point under their own finger
    gap: float = 0.02  # target distance between joint centres, σ units (contact metric threshold: 0.05)


THUMB_TIP, INDEX_TIP, MIDDLE_TIP, RING_TIP, PINKY_TIP = 20, 16, 4, 8, 12
INDEX_DIP = 15

CONTACTS: dict[str, Contact] = {
    "ok": Contact(pairs=((THUMB_TIP, INDEX_TIP),)),
    "pinch_tight": Contact(pairs=((THUMB_TIP, INDEX_TIP),)),
    "pinch_middle": Contact(pairs=((THUMB_TIP, MIDDLE_TIP),)),
    "pinch_ring": Contact(pairs=((THUMB_TIP, RING_TIP),)),
    "pinch_pinky": Contact(pairs=((THUMB_TIP, PINKY_TIP),)),
    "tripod": Contact(pairs=((THUMB_TIP, INDEX_TIP), (THUMB_TIP, MIDDLE_TIP))),
    "key_pinch": Contact(pairs=((THUMB_TIP, INDEX_DIP),)),
    "tips_to_palm": Contact(palm=(MIDDLE_TIP, RING_TIP, PINKY_TIP, INDEX_TIP), gap=0.03),
}

CONTACT_INIT: dict[str, np.ndarray] = {
    "ok": _hand([(5, 5, 3, 0), (5, 5, 3, -5), (5, 5, 3, -10), (35, 50, 35, 3)], (25, 15, 20, 20)),
    "pinch_tight": _hand([CURLED, CURLED, CURLED, (30, 35, 25, 0)], (20, 10, 15, 15)),
    "pinch_middle": _hand(
        [(40, 45, 30, 0), (10, 10, 5, -5), (10, 10, 5, -10), (10, 10, 5, 5)], (35, 25, 20, 15)
    ),
    "pinch_ring": _hand(
        [(10, 10, 5, 0), (45, 50, 30, 0), (10, 10, 5, -10), (10, 10, 5, 5)], (40, 30, 25, 15)
    ),
    "pinch_pinky": _hand(
        [(10, 10, 5, 0), (10, 10, 5, -5), (50, 55, 35, 0), (10, 10, 5, 5)], (45, 35, 30, 20)
    ),
    "tripod": _hand([(30, 40, 25, 0), (70, 85, 50, -3), (75, 92, 55, -5), (30, 40, 25, 3)], (25, 15, 20, 15)),
    "key_pinch": _hand([CURLED, CURLED, CURLED, (60, 70, 40, 0)], (0, -10, 10, 10)),
    "tips_to_palm": _hand(
        [(70, 92, 40, 0), (70, 92, 40, 0), (70, 92, 40, 0), (70, 92, 40, 0)], (10, 10, 10, 10)
    ),
}


def _palm_targets(pos: torch.Tensor, normal: torch.Tensor, gap: float, sigma: torch.Tensor) -> torch.Tensor:
    """Palm point under each long finger: anchor at 2/3 wrist→MCP, moved palmar by gap·σ -> (..., 4, 3)."""
    anchors = tk.palm_anchors(pos)[..., 4:8, :]  # (..., 4, 3) middle, ring, pinky, index
    return anchors - gap * sigma[..., None, None] * normal[..., None, :]


def solve_contacts(
    offsets: np.ndarray, R: np.ndarray, M: np.ndarray, palm_normal: np.ndarray, iters: int = 300
) -> dict[str, np.ndarray]:
    """Batched IK: for every rig and contact gesture, Euler angles near :data:`CONTACT_INIT` that close the
    contacts. offsets (N, 21, 3), R (N, 21, 3, 3), M (N, 20, 3, 3), palm_normal (N, 3) dorsal unit normals
    in the armature frame -> {name: (N, 5, 3, 3) radians}. Uses the torch FK (tested against
    service.geometry)."""
    names = sorted(CONTACTS)
    off = torch.from_numpy(offsets)[:, None]  # (N, 1, 21, 3)
    Rt, Mt = torch.from_numpy(R)[:, None], torch.from_numpy(M)[:, None]
    normal = torch.from_numpy(palm_normal)[:, None]  # (N, 1, 3)
    init = torch.from_numpy(np.stack([CONTACT_INIT[n] for n in names]))  # (G, 5, 3, 3)
    theta = init.expand(len(offsets), -1, -1, -1, -1).clone().requires_grad_(True)  # (N, G, 5, 3, 3)
    free = torch.zeros(5, 3, 3, dtype=torch.float64)
    free[..., 1] = 1.0
    free[:, 0, 2] = 1.0  # bends everywhere, splay at MCP/CMC; twist and distal splay fixed
    opt = torch.optim.Adam([theta], lr=0.03)
    for _ in range(iters):
        opt.zero_grad()
        e = init + free * (theta - init)
        Q = tk.euler_to_matrix(e)  # (N, G, 5, 3, 3, 3)
        _, p = tk.forward_kinematics(off, tk.local_from_tbs(Q, Rt, Mt))
        sigma = torch.linalg.vector_norm(p[..., 1, :] - p[..., 0, :], dim=-1)  # (N, G)
        loss = torch.zeros((), dtype=torch.float64)
        for g, name in enumerate(names):
            c = CONTACTS[name]
            for a, b in c.pairs:
                d = torch.linalg.vector_norm(p[:, g, a] - p[:, g, b], dim=-1) / sigma[:, g]
                loss = loss + ((d - c.gap) ** 2).sum()
            if c.palm:
                target = _palm_targets(p[:, g], normal[:, 0], c.gap, sigma[:, g])  # (N, 4, 3)
                d = torch.linalg.vector_norm(p[:, g, list(c.palm)] - target, dim=-1) / sigma[:, g, None]
                loss = loss + (d**2).sum()
        loss = loss + 0.002 * ((e - init) ** 2).sum() + 10.0 * tk.anatomical_loss(Q) * Q.shape[0] * Q.shape[1]
        loss.backward()
        opt.step()
    angles = (init + free * (theta - init)).detach().numpy()
    return {n: clip_to_limits(angles[:, g]) for g, n in enumerate(names)}


def contact_schedule(rng: np.random.Generator, seconds: float = 8.0) -> list[tuple[str, float, float]]:
    """A rig-independent plan [(key, hold_s, move_s)]: alternate open gestures with contact gestures."""
    plan: list[tuple[str, float, float]] = []
    total = 0.0
    opens = ["relaxed", "flat", "spread", "cup"]
    contacts = sorted(CONTACTS)
    while total < seconds:
        key = opens[int(rng.integers(len(opens)))] if len(plan) % 2 == 0 else contacts[int(rng.integers(8))]
        plan.append((key, float(rng.uniform(0.3, 1.0)), float(rng.uniform(0.4, 0.8))))
        total += plan[-1][1] + plan[-1][2]
    return plan


def contact_clip(
    plan: list[tuple[str, float, float]], solved: dict[str, np.ndarray], rig: int, rng: np.random.Generator
) -> np.ndarray:
    """The plan realised on one rig (its own IK solutions) -> (T, 5, 3, 3). Same timing on every rig, so the
    clip on rig B is the semantic ground truth for the clip on rig A frame by frame."""
    keys = [solved[k][rig] if k in solved else GESTURES[k] for k, _, _ in plan]
    return join_keyframes(keys, [h for _, h, _ in plan], [m for _, _, m in plan], rng, jitter=0.0)


def to_5fps(clip: np.ndarray) -> np.ndarray:
    """30 fps -> 5 fps by taking every 6th frame (§5.3, §8.3)."""
    return clip[:: FPS // 5]


def windows(n_frames: int, length: int = 8, stride: int = 4) -> list[tuple[int, int]]:
    """§8.3: ⌊len/4⌋ − 1 windows [4i, 4i + 8) (only the complete ones)."""
    return [(s, s + length) for s in range(0, n_frames - length + 1, stride)]
