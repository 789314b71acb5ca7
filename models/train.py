"""Train the ASRN (TBSRecon, method-spec §5) on procedural rigs and generated motion (§11).

Usage::

    python -m models.train                      # the full run (TrainConfig defaults) -> models/runs/full/
    python -m models.train --config smoke       # ~1–2 minutes, for CI and for trying things
    python -m models.train --steps 500 --lr 3e-4 --out_dir models/runs/try   # any field can be overridden

then ``python -m models.export --ckpt models/runs/full/best.pt``.

Per step (code-faithful losses, §6, plus skeleton↔skeleton cross-rig pairs as §10.2 recommends):

* self pairs (window on rig A → rig A): L_rec (MSE on the raw 6D, §6.1) + L_rf + L_rp (§6.2) + 0.1 L_ana
  (§6.3, correct asin);
* cross pairs (window on rig A → another training rig B): L_rf + L_rp + 0.1 L_ana, plus, for contact
  windows, ``lambda_contact_rec`` × MSE against the same contact plan solved on rig B by IK (§11.3.4).

Adam, gradient-norm clipping 0.5, fixed seed; the checkpoint with the best validation
``semi_rf`` (weighted L_rf of cross pairs between *validation* rigs, §6.6) is kept. Checkpoints describe
themselves (model_args, training config, data description, metrics, a small real input batch for the export
parity check).
"""

from __future__ import annotations

import os

# Idle OpenMP threads sleep instead of spinning. On this shared 2-core machine spinning threads made a step
# 8× slower (0.27 vs 2.5 it/s at batch 32); must be set before torch loads OpenMP.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse
import dataclasses
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models import data as mdata
from models import torch_kinematics as tk
from models.net import NetConfig, TBSRecon, param_count


@dataclass(frozen=True)
class TrainConfig:
    out_dir: str = "models/runs/full"
    seed: int = 9923
    # data (§11)
    n_train_rigs: int = 64
    n_val_rigs: int = 8
    clips_per_kind: int = 3
    clip_seconds: float = 8.0
    n_plans: int = 24
    real_rigs: bool = True  # add the REAL_TRAIN fixture rigs (models.data) to the training rigs
    real_poses: bool = True  # add the godot-xr-hand poses of models.data.GODOT_TRAIN_POSES to the gestures
    # optimisation (§6.5)
    batch_size: int = 32
    steps: int = 2400
    lr: float = 5e-4  # the paper's 1e-4 learns too slowly for our step budget (models/README.md)
    lr_min_ratio: float = 0.1  # cosine decay to lr · ratio (1.0 = constant lr)
    grad_clip: float = 0.5
    lambda_ana: float = 0.1
    lambda_contact_rec: float = 1.0
    lambda_dist: float = 0.0  # proximity term on cross pairs (0 = off, the paper's losses only)
    lambda_sf: float = 0.0  # −S_finger (unweighted finger cosine) on cross pairs; 0 = the paper's losses
    init_ckpt: str = ""  # start from this checkpoint's weights (a fine-tuning stage); "" = from scratch
    select_by: str = "semi_rf"  # validation metric that picks the kept checkpoint: semi_rf or semi_s_finger
    cross_pairs: bool = True
    compat_asin_bug: bool = False
    eval_every: int = 200
    log_every: int = 50
    threads: int = 2


CONFIGS: dict[str, TrainConfig] = {
    "full": TrainConfig(),
    "smoke": TrainConfig(
        out_dir="models/runs/smoke",
        n_train_rigs=6,
        n_val_rigs=2,
        clips_per_kind=1,
        clip_seconds=6.0,
        n_plans=2,
        real_rigs=False,
        real_poses=False,
        batch_size=16,
        steps=150,
        eval_every=50,
        log_every=10,
    ),
}


@dataclass
class RigTensors:
    """Per-rig quantities the differentiable losses need, offsets in σ units (the ASM is scale-free)."""

    offsets: torch.Tensor  # (N, 21, 3)
    R: torch.Tensor  # (N, 21, 3, 3)
    M: torch.Tensor  # (N, 20, 3, 3)
    static: torch.Tensor  # (N, 243)

    @classmethod
    def of(cls, rigs: list[mdata.Rig]) -> RigTensors:
        def f32(x: list[np.ndarray]) -> torch.Tensor:
            return torch.from_numpy(np.stack(x).astype(np.float32))

        return cls(
            offsets=f32([r.model.rest_offsets / r.model.sigma for r in rigs]),
            R=f32([r.model.R for r in rigs]),
            M=f32([r.model.M for r in rigs]),
            static=f32([r.static for r in rigs]),
        )


def losses(
    pred: torch.Tensor, asm_src: torch.Tensor, rigs: RigTensors, target: torch.Tensor, compat_asin_bug: bool
) -> dict[str, torch.Tensor]:
    """Semantic and anatomical terms of §6.2–§6.3 for predictions on the target rigs.

    pred (B, 90, T) raw network output; asm_src (B, 1740, T) source ASM; target (B,) rig indices.
    Returns per-term scalars: rf (weighted finger term, best ≈ −1.85), rp (palm term, best −1), ana, dist
    (proximity), sf (−S_finger off-diagonal, best −1).
    """
    Q = tk.rot6d_to_tbs(pred)  # (B, T, 5, 3, 3, 3)
    L = tk.local_from_tbs(Q, rigs.R[target, None], rigs.M[target, None])  # (B, T, 21, 3, 3)
    G, p = tk.forward_kinematics(rigs.offsets[target, None], L)  # (B, T, 21, 3, 3), (B, T, 21, 3)
    hat_F, hat_P = tk.asm(G, p, rigs.M[target, None])  # (B, T, 20, 20, 3), (B, T, 20, 9, 3)
    D_F, D_P = tk.asm_unflat(asm_src.transpose(1, 2).contiguous())  # (B, T, 1740) -> source ASM
    w = tk.semantic_weights(D_F)  # (B, T, 20, 20)
    cos_f = tk.cosine(D_F, hat_F)  # (B, T, 20, 20), the diagonal 0
    rf = -(w * cos_f).sum(-1).mean()  # weighted sum over m, mean over (B, T, k)
    sf = -cos_f.mean() * (400 / 380)  # −S_finger (off-diagonal, unweighted, §7.1): the metric itself
    rp = -tk.cosine(D_P, hat_P).mean()
    ana = tk.anatomical_loss(Q, compat_asin_bug)
    # proximity term (not in the paper): joints closer than CONTACT_NEAR σ in the source keep their distance
    d_src = torch.linalg.vector_norm(D_F, dim=-1)  # (B, T, 20, 20) = ‖p_m − p_k‖ / σ_A
    d_hat = torch.linalg.vector_norm(hat_F + (hat_F == 0) * 1e-12, dim=-1)  # safe at the zero diagonal
    near = (d_src < CONTACT_NEAR) & ~torch.eye(20, dtype=torch.bool)
    dist = ((d_hat - d_src) ** 2 * near).sum() / near.sum().clamp_min(1)
    return {"rf": rf, "rp": rp, "ana": ana, "dist": dist, "sf": sf}


CONTACT_NEAR = 0.1  # σ units: source joint pairs this close count as (near-)contacts for the proximity term


def gather_windows(split: mdata.Split, idx: np.ndarray, T: int = 8) -> tuple[torch.Tensor, torch.Tensor]:
    """Windows idx -> asm (B, 1740, T), q6d (B, 90, T)."""
    frames = split.win[idx, 0][:, None] + np.arange(T)[None]  # (B, T)
    asm = torch.from_numpy(split.asm[frames]).transpose(1, 2)  # (B, T, 1740) -> (B, 1740, T)
    q6d = torch.from_numpy(split.q6d[frames]).transpose(1, 2)  # (B, T, 90) -> (B, 90, T)
    return asm.contiguous(), q6d.contiguous()


def contact_targets(
    split: mdata.Split, idx: np.ndarray, target: np.ndarray, T: int = 8
) -> tuple[torch.Tensor, torch.Tensor]:
    """Cross-rig truth for contact windows: q6d (B, 90, T) of the same plan on the target rig, mask (B,)."""
    plan, t0 = split.win[idx, 2], split.win[idx, 3]
    mask = plan >= 0
    out = np.zeros((len(idx), T, 90), dtype=np.float32)
    if mask.any():
        frames = t0[mask][:, None] + np.arange(T)[None]  # (b, T)
        out[mask] = split.plan_q6d[plan[mask][:, None], target[mask][:, None], frames]
    return torch.from_numpy(out).transpose(1, 2).contiguous(), torch.from_numpy(mask)


def other_rig(rng: np.random.Generator, source: np.ndarray, n_rigs: int) -> np.ndarray:
    """A random rig ≠ source for every item."""
    off = rng.integers(1, n_rigs, size=len(source))
    return (source + off) % n_rigs


@torch.no_grad()
def evaluate_split(
    model: TBSRecon, split: mdata.Split, rigs: RigTensors, cfg: TrainConfig
) -> dict[str, float]:
    """Validation metrics; cross targets come from a fixed seed, so every evaluation sees the same pairs."""
    model.eval()
    rng = np.random.default_rng(0)
    sums: dict[str, float] = {}
    n = 0
    order = np.arange(len(split.win))
    for start in range(0, len(order), 128):
        idx = order[start : start + 128]
        asm, q6d = gather_windows(split, idx)
        src = split.win[idx, 1]
        tgt = other_rig(rng, src, len(split.rigs))
        pred_self = model(asm, rigs.static[src])
        pred_x = model(asm, rigs.static[tgt])
        ls = losses(pred_self, asm, rigs, torch.from_numpy(src), cfg.compat_asin_bug)
        lx = losses(pred_x, asm, rigs, torch.from_numpy(tgt), cfg.compat_asin_bug)
        # unweighted S_finger (code form, diagonal = 0) of the cross pairs, §7.1
        Q = tk.rot6d_to_tbs(pred_x)
        tt = torch.from_numpy(tgt)
        G, p = tk.forward_kinematics(
            rigs.offsets[tt, None], tk.local_from_tbs(Q, rigs.R[tt, None], rigs.M[tt, None])
        )
        hat_F, _ = tk.asm(G, p, rigs.M[tt, None])
        D_F, _ = tk.asm_unflat(asm.transpose(1, 2))
        vals = {
            "rec": float(torch.mean((pred_self - q6d) ** 2)),
            "rf": float(ls["rf"]),
            "semi_rf": float(lx["rf"]),
            "semi_rp": float(lx["rp"]),
            "semi_ana": float(lx["ana"]),
            "semi_dist": float(lx["dist"]),
            "semi_s_finger": float(tk.cosine(D_F, hat_F).mean()),
        }
        b = len(idx)
        for k, v in vals.items():
            sums[k] = sums.get(k, 0.0) + v * b
        n += b
    model.train()
    return {k: v / n for k, v in sums.items()}


def build_data(cfg: TrainConfig) -> tuple[mdata.Split, mdata.Split]:
    """Training rigs (procedural + REAL_TRAIN fixtures) and validation rigs (procedural, disjoint seeds)."""
    library = mdata.gesture_library(cfg.real_poses)
    rigs = mdata.procedural_rigs("train", cfg.n_train_rigs)
    if cfg.real_rigs:
        rigs += mdata.real_rigs(mdata.REAL_TRAIN)
    train = mdata.build_split(
        "train", rigs, cfg.clips_per_kind, cfg.clip_seconds, cfg.n_plans, seed=cfg.seed, library=library
    )
    val = mdata.build_split(
        "val",
        mdata.procedural_rigs("val", cfg.n_val_rigs),
        max(1, cfg.clips_per_kind // 2),
        cfg.clip_seconds,
        max(2, cfg.n_plans // 4),
        seed=cfg.seed + 1,
        library=library,
    )
    return train, val


def lr_at(step: int, cfg: TrainConfig) -> float:
    """Cosine decay from lr to lr · lr_min_ratio over the run (constant when the ratio is 1)."""
    c = 0.5 * (1 + math.cos(math.pi * min(step / max(cfg.steps, 1), 1.0)))
    return cfg.lr * (cfg.lr_min_ratio + (1 - cfg.lr_min_ratio) * c)


def train(cfg: TrainConfig) -> dict[str, Any]:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.time()

    train_split, val_split = build_data(cfg)
    t_data = time.time() - t_start
    print(
        f"data: {json.dumps(train_split.description['windows'])} train windows, "
        f"{val_split.description['windows']} val windows, built in {t_data:.0f} s",
        flush=True,
    )
    train_rigs, val_rigs = RigTensors.of(train_split.rigs), RigTensors.of(val_split.rigs)

    net_cfg = NetConfig()
    model = TBSRecon(net_cfg)
    if cfg.init_ckpt:
        model.load_state_dict(torch.load(cfg.init_ckpt, weights_only=False)["model"])
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, betas=(0.9, 0.999), eps=1e-8)
    print(f"TBSRecon: {param_count(model):,} parameters", flush=True)

    sign = -1.0 if cfg.select_by == "semi_s_finger" else 1.0  # lower is better after the sign
    best: dict[str, Any] = {cfg.select_by: sign * float("inf")}
    history: list[dict[str, float]] = []
    B = cfg.batch_size
    n_win, n_rigs = len(train_split.win), len(train_split.rigs)
    t_loop = time.time()
    for step in range(1, cfg.steps + 1):
        for g in opt.param_groups:
            g["lr"] = lr_at(step, cfg)
        idx = rng.integers(0, n_win, size=B)
        asm, q6d = gather_windows(train_split, idx)
        src = train_split.win[idx, 1]
        if cfg.cross_pairs:
            tgt = other_rig(rng, src, n_rigs)
            asm2 = torch.cat([asm, asm])  # (2B, 1740, T): self pairs then cross pairs
            rig_idx = np.concatenate([src, tgt])
        else:
            asm2, rig_idx = asm, src
        pred = model(asm2, train_rigs.static[rig_idx])  # (2B, 90, T)
        terms = losses(pred[:B], asm, train_rigs, torch.from_numpy(src), cfg.compat_asin_bug)
        rec = torch.mean((pred[:B] - q6d) ** 2)
        loss = rec + terms["rf"] + terms["rp"] + cfg.lambda_ana * terms["ana"]
        log = {
            "rec": rec.item(),
            "rf": terms["rf"].item(),
            "rp": terms["rp"].item(),
            "ana": terms["ana"].item(),
        }
        if cfg.cross_pairs:
            xt = losses(pred[B:], asm, train_rigs, torch.from_numpy(tgt), cfg.compat_asin_bug)
            loss = loss + xt["rf"] + xt["rp"] + cfg.lambda_ana * xt["ana"]
            log.update(semi_rf=xt["rf"].item(), semi_rp=xt["rp"].item(), semi_ana=xt["ana"].item())
            if cfg.lambda_dist > 0:
                loss = loss + cfg.lambda_dist * xt["dist"]
                log["semi_dist"] = xt["dist"].item()
            if cfg.lambda_sf > 0:
                loss = loss + cfg.lambda_sf * xt["sf"]
                log["semi_sf"] = xt["sf"].item()
            cq6d, mask = contact_targets(train_split, idx, tgt)
            if cfg.lambda_contact_rec > 0 and bool(mask.any()):
                crec = torch.mean((pred[B:][mask] - cq6d[mask]) ** 2)
                loss = loss + cfg.lambda_contact_rec * crec
                log["contact_rec"] = crec.item()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        log["loss"] = loss.item()
        if step % cfg.log_every == 0 or step == 1:
            rate = step / (time.time() - t_loop)
            print(
                f"step {step:5d}  "
                + "  ".join(f"{k} {v:.4f}" for k, v in log.items())
                + f"  lr {lr_at(step, cfg):.2e}  {rate:.2f} it/s",
                flush=True,
            )
            history.append({"step": step, **log})
        if step % cfg.eval_every == 0 or step == cfg.steps:
            val = evaluate_split(model, val_split, val_rigs, cfg)
            print(f"val  {step:5d}  " + "  ".join(f"{k} {v:.4f}" for k, v in val.items()), flush=True)
            history.append({"step": step, **{f"val_{k}": v for k, v in val.items()}})
            if sign * val[cfg.select_by] < sign * best[cfg.select_by]:
                best = {"step": step, **val}
                save_checkpoint(out / "best.pt", model, cfg, train_split, val_split, val_rigs, best, step)
    elapsed = time.time() - t_start
    summary = {"best": best, "seconds_total": elapsed, "seconds_data": t_data, "steps": cfg.steps}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "history.json").write_text(json.dumps(history) + "\n")
    # stamp the wall clock into the best checkpoint so the manifest can report it
    ckpt = torch.load(out / "best.pt", weights_only=False)
    ckpt["training"]["wall_clock_seconds"] = elapsed
    torch.save(ckpt, out / "best.pt")
    print(
        f"done in {elapsed / 60:.1f} min; "
        f"best val {cfg.select_by} {best[cfg.select_by]:.4f} at step {best['step']}"
    )
    return summary


def data_licence(cfg: TrainConfig) -> str:
    parts = ["procedural rigs (models.procedural) and generated motion (models.motion): our own"]
    if cfg.real_rigs:
        parts.append("fixture rigs godot-xr-hand (CC0-1.0) and webxr-generic-hand (MIT), right hands")
    if cfg.real_poses:
        n = len(mdata.GODOT_TRAIN_POSES)
        parts.append(f"godot-xr-hand-poses (CC0-1.0): {n} right-hand poses as gesture keyframes")
    return "; ".join(parts)


def save_checkpoint(
    path: Path,
    model: TBSRecon,
    cfg: TrainConfig,
    train_split: mdata.Split,
    val_split: mdata.Split,
    val_rigs: RigTensors,
    metrics: dict[str, Any],
    step: int,
) -> None:
    """A self-describing checkpoint (nanoGPT style): weights, model_args, config, data, metrics, real I/O."""
    idx = np.arange(min(2, len(val_split.win)))
    asm, _ = gather_windows(val_split, idx)
    real_io = {"asm": asm.numpy(), "static": val_rigs.static[val_split.win[idx, 1]].numpy()}
    ckpt = {
        "model": model.state_dict(),
        "model_args": model.cfg.to_dict(),
        "step": step,
        "training": {**asdict(cfg), "optimizer": "Adam(betas=(0.9, 0.999), eps=1e-8)", "step": step},
        "data": {
            "train": train_split.description,
            "val": val_split.description,
            "licence": data_licence(cfg),
        },
        "metrics": {"val": metrics},
        "real_io": real_io,
    }
    torch.save(ckpt, path)


def parse_config(argv: list[str] | None = None) -> TrainConfig:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", choices=sorted(CONFIGS), default="full")
    for f in dataclasses.fields(TrainConfig):
        kind = {"bool": lambda s: s.lower() in ("1", "true", "yes")}.get(str(f.type), None)
        ap.add_argument(f"--{f.name}", type=kind or {"int": int, "float": float, "str": str}[str(f.type)])
    args = ap.parse_args(argv)
    base = CONFIGS[args.config]
    over = {k: v for k, v in vars(args).items() if k != "config" and v is not None}
    return dataclasses.replace(base, **over)


def main() -> None:
    cfg = parse_config()
    print(json.dumps(asdict(cfg)), flush=True)
    train(cfg)


if __name__ == "__main__":
    main()
