"""How high can S_finger go on the held-out rigs? A per-frame optimum of the metric itself (issue 4).

Usage::

    python -m models.ceiling                  # test split -> models/CEILING.md (≈ 18 min here)
    python -m models.ceiling --split val --out /tmp/ceiling.md

Issue 4 asks the retargeted hands' S_finger (off-diagonal, method-spec §7.1) to beat TBS Copy's by 0.03 with
no more anatomical violations than TBS Copy (none). This study asks what any method could reach under that
constraint: per frame, it maximises the metric directly, by Levenberg–Marquardt on the target's 45 TBS Euler
angles (§6.3), inside the same bounds as the service's clamp (the §6.3 plausible limits, widened where the
source leaves them: :func:`service.geometry.metrics.limit_bounds`). The residuals are ``û_B − û_A`` for
every ASM vector (§4.2; 380 finger and 180 palm pairs, ``û`` the unit direction), so their squared sum is
``Σ 2 (1 − cos)``: the solver climbs exactly the cosines that S_finger and S_palm average. Two starts per
frame, the network's clamped output and TBS Copy; the better frame counts. Nothing here is used by the
service, and nothing is tuned: the solver has no settings beyond its iteration count. The optimum is local,
so the figures are lower bounds on the true ceiling.

Jacobian (analytic, checked against finite differences in tests/models/test_ceiling.py): an angle about the
world axis ``w`` at joint ``c`` moves the points downstream by ``w × (p − c)`` and rotates the frames of its
joint and those downstream, so ``∂D_{k,m} = (s_m − s_k) F_kᵀ (w × (p_m − c)) / σ`` with ``s_m`` = 1 if point m
moves and ``s_k`` = 1 if frame k rotates (a pair that moves rigidly does not change).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from models import data as mdata
from models import evaluate as ev
from models import motion
from service.geometry import contact as gcontact
from service.geometry import metrics as gmetrics
from service.geometry import tbs as gtbs
from service.geometry.asm import _ANCHOR_MAP, DF_CHANNELS, asm_features
from service.geometry.baselines import tbs_copy
from service.geometry.hand import FINGER_JOINTS, ROTATED, HandModel
from service.geometry.refine import _joint_axes, _pose
from service.inference.model import AsrnModel

MODELS_DIR = Path(__file__).resolve().parent

# _SIGN[k, m, q]: s_m − s_k for ASM frame k (0..19), point m (20 joints, 9 anchors), angle joint q (0..14)
_ROTATES = np.zeros((20, 15))  # frame k turns with the rotated joint q: k's joint is q's or downstream
_MOVES = np.zeros((29, 15))  # point m moves with q: strictly downstream (the palm anchors never move)
for _q, (_f, _j) in enumerate(np.ndindex(5, 3)):
    _ROTATES[FINGER_JOINTS[_f, _j:] - 1, _q] = 1.0
    _MOVES[FINGER_JOINTS[_f, _j + 1 :] - 1, _q] = 1.0
_SIGN = _MOVES[None, :, :] - _ROTATES[:, None, :]  # (20, 29, 15)
_OFF_DIAGONAL = np.ones((20, 29))
_OFF_DIAGONAL[np.arange(20), np.arange(20)] = 0.0
_SIGN_QMK = np.repeat(np.transpose(_SIGN * _OFF_DIAGONAL[..., None], (2, 1, 0)), 3, axis=0)[..., None]
"""``(45, 29, 20, 1)``: the sign in :func:`jacobian`'s order, 0 on the diagonal."""


def asm_vectors(flat: np.ndarray) -> np.ndarray:
    """``(N, 1740)`` ASM (§5.1 layout) → ``(N, 20, 29, 3)``: frame k, point m (20 joints then 9 anchors)."""
    n = len(flat)
    return np.concatenate(
        [flat[:, :DF_CHANNELS].reshape(n, 20, 20, 3), flat[:, DF_CHANNELS:].reshape(n, 20, 9, 3)], axis=2
    )


def _unit(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(D, axis=-1, keepdims=True)
    return D / np.maximum(norm, 1e-12), norm


def residuals(
    model: HandModel, ang: np.ndarray, u_src: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """``(N, 20, 29, 3)`` residuals ``û_B − û_A`` (0 on the diagonal) of angles ``(N, 5, 3, 3)`` and the pose
    ``(Q, G, p, û_B, ‖D_B‖)`` they were computed at; ``u_src (N, 20, 29, 3)`` the source's unit vectors."""
    Q, G, p = _pose(model, ang)
    u, norm = _unit(asm_vectors(asm_features(G, p, model.M)))
    return (u - u_src) * _OFF_DIAGONAL[..., None], (Q, G, p, u, norm)


def jacobian(model: HandModel, ang: np.ndarray, pose: tuple[np.ndarray, ...]) -> np.ndarray:
    """``(N, 45, 29, 20, 3)``: ∂(û_B)_{k,m,c}/∂θ_q of :func:`residuals` (module docstring), in
    ``(q, m, k, c)`` order (one batched matrix product per frame)."""
    Q, G, p, u, norm = pose
    n = len(ang)
    axes = _joint_axes(model, ang, Q, G).reshape(n, 45, 3)  # world axis of every Euler angle
    pn = (p - p[:, :1]) / model.sigma  # wrist-relative, σ units (as the ASM)
    pts = np.concatenate([pn[:, 1:], np.einsum("ah,nhx->nax", _ANCHOR_MAP, pn)], axis=1)  # (N, 29, 3)
    pivot = np.repeat(pn[:, ROTATED], 3, axis=1)  # (N, 45, 3)
    moved = np.cross(axes[:, :, None, :], pts[:, None, :, :] - pivot[:, :, None, :])  # (N, 45, 29, 3)
    frames = np.swapaxes(G[:, 1:] @ model.M, 1, 2).reshape(n, 3, 60)  # F_k as (x, (k, c))
    dD = (moved.reshape(n, 45 * 29, 3) @ frames).reshape(n, 45, 29, 20, 3)  # F_kᵀ (w × (p_m − c))
    dD *= _SIGN_QMK
    u_mk, norm_mk = np.swapaxes(u, 1, 2), np.swapaxes(norm, 1, 2)  # (N, 29, 20, 3), (N, 29, 20, 1)
    along = np.einsum("nmkc,nqmkc->nqmk", u_mk, dD)
    dD -= u_mk[:, None] * along[..., None]
    dD /= np.maximum(norm_mk, 1e-12)[:, None]
    return dD


def optimise(
    model: HandModel,
    ang0: np.ndarray,
    src_flat: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    iterations: int = 20,
    chunk: int = 16,
) -> tuple[np.ndarray, np.ndarray]:
    """Maximise the ASM cosines against the source per frame, inside ``bounds``.

    Args:
        model: the target hand.
        ang0: ``(T, 5, 3, 3) float64`` starting TBS Euler angles (radians), inside ``bounds``.
        src_flat: ``(T, 1740)`` the source's ASM (§5.1 layout; same side as the target).
        bounds: ``(low, high)`` radians, each ``(T, 5, 3, 3)``.
        iterations: Levenberg–Marquardt iterations (damping ×10 after a rejected step, ÷3 after an
            accepted one).
        chunk: frames solved together.

    Returns:
        ``(T, 5, 3, 3)`` angles and ``(T,)`` their costs ``Σ ‖û_B − û_A‖²``.
    """
    ang = ang0.copy()
    cost = np.zeros(len(ang))
    u_src = _unit(asm_vectors(src_flat))[0]
    for s in range(0, len(ang), chunk):
        sl = slice(s, s + chunk)
        ang[sl], cost[sl] = _solve(model, ang[sl], u_src[sl], bounds[0][sl], bounds[1][sl], iterations)
    return ang, cost


def _solve(
    model: HandModel, ang: np.ndarray, u_src: np.ndarray, lo: np.ndarray, hi: np.ndarray, iterations: int
) -> tuple[np.ndarray, np.ndarray]:
    n = len(ang)
    lam = np.full(n, 1e-2)
    r, pose = residuals(model, ang, u_src)
    cost = np.sum(r**2, axis=(1, 2, 3))
    for _ in range(iterations):
        Jt = jacobian(model, ang, pose).reshape(n, 45, 1740)
        A = Jt @ np.swapaxes(Jt, 1, 2) + lam[:, None, None] * np.eye(45)
        g = (Jt @ np.swapaxes(r, 1, 2).reshape(n, 1740, 1))[..., 0]
        cand = np.clip(ang + np.linalg.solve(A, -g[..., None])[..., 0].reshape(ang.shape), lo, hi)
        rc, pose_c = residuals(model, cand, u_src)
        cost_c = np.sum(rc**2, axis=(1, 2, 3))
        better = cost_c < cost
        ang[better], r[better], cost[better] = cand[better], rc[better], cost_c[better]
        pose = tuple(np.where(_lead(better, x), xc, x) for x, xc in zip(pose, pose_c, strict=True))
        lam = np.where(better, lam / 3.0, lam * 10.0)
    return ang, cost


def _lead(mask: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``(N,)`` mask shaped to broadcast against ``x (N, ...)``."""
    return mask.reshape(-1, *[1] * (x.ndim - 1))


METHODS = ("TBS Copy", "ASRN", ev.SERVICE_DEFAULT, "optimum (best of two starts)")


def run_pairs(
    model: AsrnModel,
    rigs: list[mdata.Rig],
    per_rig: list[list[tuple[str, np.ndarray, int]]],
    on_rig: list[list[np.ndarray]],
    targets: dict[int, list[int]],
    iterations: int,
) -> dict[str, dict[str, float]]:
    """Like :func:`models.evaluate.run_pairs`, with the optimum as a method."""
    accs = {m: ev.Accumulator() for m in METHODS}
    step = motion.FPS // 5
    for src, dst, kind, L5, asm30, truth in ev.clips(rigs, per_rig, on_rig, targets):
        Q_src = gtbs.tbs_from_local(L5, src.model.R, src.model.M)
        G_a, p_a = src.model.fk(L5)
        d_src = gcontact.pair_distances(p_a)
        L_asrn, Q_asrn = ev.asrn_local(model, asm30[::step], dst)
        bounds = gmetrics.limit_bounds(gmetrics.PLAUSIBLE_LIMITS, allow=Q_src)
        src_flat = asm_features(G_a, p_a, src.model.M)
        starts = [np.clip(gmetrics.limit_angles(Q), *bounds) for Q in (Q_asrn, Q_src)]
        (a1, c1), (a2, c2) = (optimise(dst.model, a, src_flat, bounds, iterations) for a in starts)
        best = np.where((c1 <= c2)[:, None, None, None], a1, a2)
        outs = {
            "TBS Copy": tbs_copy(L5, src.model, dst.model),
            "ASRN": L_asrn,
            ev.SERVICE_DEFAULT: ev.constrained(Q_asrn, dst, Q_src, d_src, contacts=True),
            "optimum (best of two starts)": gtbs.local_from_tbs(
                gmetrics.euler_to_tbs(best[..., 0], best[..., 1], best[..., 2]), dst.model.R, dst.model.M
            ),
        }
        for m, L_dst in outs.items():
            ev.score(accs[m], src, dst, L5, L_dst, kind, truth)
    return {m: accs[m].result() for m in METHODS}


def study(cfg: ev.EvalConfig, iterations: int) -> dict[str, Any]:
    model = AsrnModel(cfg.model, intra_op_threads=1)
    proc = mdata.procedural_rigs(cfg.split, cfg.n_test_rigs)
    real = mdata.real_rigs(mdata.REAL_TEST) if cfg.real_rigs and cfg.split == "test" else []
    rigs = proc + real
    per_rig, on_rig = ev.build_motions(cfg, rigs)
    targets = {"procedural": ev.procedural_targets(cfg, len(proc))}
    if real:
        targets["real"] = ev.real_targets(len(proc), len(rigs))
    tables = {k: run_pairs(model, rigs, per_rig, on_rig, t, iterations) for k, t in targets.items()}
    return {"config": {**vars(cfg), "iterations": iterations}, "tables": tables}


def report(result: dict[str, Any]) -> str:
    cfg = result["config"]
    lines = [
        "# S_finger ceiling study (issue 4)",
        "",
        "Generated by `make ceiling-study` (`python -m models.ceiling`); see its docstring for the method. "
        "Do not edit by hand.",
        "",
        f"Split `{cfg['split']}`, the same rigs, pairs, motions and 5 fps frames as `models/REPORT.md`; "
        f"{cfg['iterations']} Levenberg–Marquardt iterations per start. The optimum row maximises the "
        "metric itself, frame by frame, inside the anatomical bounds (so 0 violations): no method that "
        "keeps the hand inside those limits is known to do better, but the optimum is local, so it is a "
        "lower bound on the ceiling.",
        "",
    ]
    for split, t in result["tables"].items():
        tbs = t["TBS Copy"]["s_finger_offdiag"]
        lines += [
            f"## {split} rigs",
            "",
            "| method | S_finger (off-diag) ↑ | over TBS Copy | S_palm ↑ | contact F1 ↑ "
            "| anat. violations ↓ |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for m, row in t.items():
            s = row["s_finger_offdiag"]
            lines.append(
                f"| {m} | {s:.4f} | {s - tbs:+.4f} | {row['s_palm']:.4f} | {row['contact_f1']:.3f} | "
                f"{row['violation_rate']:.4f} |"
            )
        lines += ["", f"Issue 4's bound: TBS Copy + 0.03 = {tbs + 0.03:.4f}.", ""]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", choices=["test", "val"], default="test")
    ap.add_argument("--out", default=str(MODELS_DIR / "CEILING.md"))
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--n_test_rigs", type=int, default=ev.EvalConfig.n_test_rigs)
    args = ap.parse_args()
    cfg = ev.EvalConfig(
        split=args.split,
        n_test_rigs=args.n_test_rigs,
        seed=ev.EvalConfig.seed if args.split == "test" else ev.EvalConfig.seed + 100,
    )
    t0 = time.time()
    result = study(cfg, args.iterations)
    result["seconds"] = time.time() - t0
    out = Path(args.out)
    out.write_text(report(result) + f"\nRun time: {result['seconds'] / 60:.1f} min on this 2-core CPU.\n")
    print(out.read_text())


if __name__ == "__main__":
    main()
