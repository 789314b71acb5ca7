"""Evaluate the shipped ONNX ASRN against Copy and TBS Copy on held-out rigs and motions -> models/REPORT.md.

Usage::

    python -m models.evaluate     # models/asrn.onnx -> models/REPORT.md, models/report/*.png, metrics.json

Protocol (method-spec §7, §11.4). Rigs: the procedural *test* split (seed range disjoint from train and val;
nothing here was used for training or model selection). Motions: fresh seeds — per source rig one clip of
each generator (random, synergy, gesture) plus contact plans solved by IK on every test rig. Each source
rig is retargeted onto ``targets_per_source`` other test rigs. Everything runs at 5 fps (the training rate,
§5.3); the "30 fps input" row feeds the native-rate ASM instead and scores the same frames.

Metrics, all on the target rig posed by each method (features by service.geometry):

* S_palm, S_finger (§7.1) — code form (diagonal counted as 0, ≤ 0.95) and off-diagonal mean;
* MSE (§7.2) on copy-paired clips: the ground truth is the source's local rotations copied onto the target
  (so Copy scores 0 by construction, as in the paper), positions in target hand-size units (÷ σ_B);
* contact precision / recall / F1 on the contact clips (service.geometry.contact, threshold 0.05 σ, pooled
  over all frames and the 115 pairs) and the mean contact-distance error |d_B − d_A| (σ units) over the
  source's contacts; also the joint error against the per-rig IK truth (σ_B units);
* anatomical violation rate (service.geometry.metrics.violation_rate: joints beyond the §6.3 code limits by
  more than 5°, correct asin);
* speed: network frames/s (onnxruntime, 1 thread and 2 threads) and whole-pipeline frames/s.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from models import data as mdata
from models import motion
from service.geometry import asm as gasm
from service.geometry import contact as gcontact
from service.geometry import metrics as gmetrics
from service.geometry import quat as gquat
from service.geometry import tbs as gtbs
from service.geometry.baselines import copy_retarget, tbs_copy
from service.geometry.canonical import canonical_frame
from service.inference.model import AsrnModel

MODELS_DIR = Path(__file__).resolve().parent
METHODS = ("Copy", "TBS Copy", "ASRN", "ASRN (30 fps input)")


@dataclass(frozen=True)
class EvalConfig:
    model: str = str(MODELS_DIR / "asrn.onnx")
    out: str = str(MODELS_DIR / "REPORT.md")
    n_test_rigs: int = 12
    targets_per_source: int = 3
    clip_seconds: float = 8.0
    n_plans: int = 6
    seed: int = 777  # motion seed, distinct from training (9923) and validation (9924)


def asrn_local(model: AsrnModel, asm_flat: np.ndarray, dst: mdata.Rig) -> tuple[np.ndarray, np.ndarray]:
    """Network on one clip: asm (T, 1740) -> (L_B (T, 21, 3, 3), Q (T, 5, 3, 3, 3))."""
    rot6d = model.run(asm_flat.T[None], dst.static[None])[0]  # (90, T)
    d6 = rot6d.T.reshape(-1, 5, 3, 6).astype(np.float64)  # (T, 90) -> (T, 5, 3, 6)
    Q = gquat.sixd_to_matrix(d6)  # (T, 5, 3, 3, 3)
    return gtbs.local_from_tbs(Q, dst.model.R, dst.model.M), Q


class Accumulator:
    """Frame-weighted sums of every metric for one method."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.weights: dict[str, float] = {}
        self.counts = {"tp": 0, "n_src": 0, "n_dst": 0}

    def add(self, key: str, value: float, weight: float) -> None:
        self.sums[key] = self.sums.get(key, 0.0) + value * weight
        self.weights[key] = self.weights.get(key, 0.0) + weight

    def result(self) -> dict[str, float]:
        out = {k: self.sums[k] / self.weights[k] for k in self.sums}
        tp, ns, nd = self.counts["tp"], self.counts["n_src"], self.counts["n_dst"]
        p = tp / nd if nd else 1.0
        r = tp / ns if ns else 1.0
        out.update(contact_precision=p, contact_recall=r, contact_f1=2 * p * r / (p + r) if p + r else 0.0)
        return out


def score(
    acc: Accumulator,
    src: mdata.Rig,
    dst: mdata.Rig,
    L_src: np.ndarray,
    L_dst: np.ndarray,
    kind: str,
    truth_L: np.ndarray | None,
) -> None:
    """Add one retargeted clip's metrics (all at the same frames)."""
    T = len(L_src)
    G_a, p_a = src.model.fk(L_src)
    DF_a, DP_a = gasm.asm(G_a, p_a, src.model.M)
    G_b, p_b = dst.model.fk(L_dst)
    DF_b, DP_b = gasm.asm(G_b, p_b, dst.model.M)
    code, off = gmetrics.s_finger(DF_a, DF_b)
    acc.add("s_finger_code", code, T)
    acc.add("s_finger_offdiag", off, T)
    acc.add("s_palm", gmetrics.s_palm(DP_a, DP_b), T)
    Q_b = gtbs.tbs_from_local(L_dst, dst.model.R, dst.model.M)
    acc.add("violation_rate", gmetrics.violation_rate(Q_b), T)
    sb = dst.model.sigma
    if kind != "contact":  # copy-paired clips: the ground truth is the copied local rotations (§7.2)
        _, p_gt = dst.model.fk(copy_retarget(L_src))
        acc.add("mse_copy_paired", gmetrics.mse_positions(p_b / sb, p_gt / sb), T)
    else:
        s_set, d_set = gcontact.contact_set(p_a), gcontact.contact_set(p_b)
        acc.counts["tp"] += int(np.count_nonzero(s_set & d_set))
        acc.counts["n_src"] += int(np.count_nonzero(s_set))
        acc.counts["n_dst"] += int(np.count_nonzero(d_set))
        if s_set.any():
            d_a, d_b = gcontact.pair_distances(p_a), gcontact.pair_distances(p_b)
            err = np.abs(d_b - d_a)[s_set]
            acc.add("contact_distance_error", float(err.mean()), float(s_set.sum()))
        if truth_L is not None:
            _, p_t = dst.model.fk(truth_L)
            acc.add("contact_truth_joint_error", float(np.linalg.norm(p_b - p_t, axis=-1).mean() / sb), T)


def build_motions(
    cfg: EvalConfig, rigs: list[mdata.Rig]
) -> tuple[list[list[tuple[str, np.ndarray, int]]], list]:
    """Per source rig: [(kind, euler 30 fps (T, 5, 3, 3), plan or -1)] and the plans realised on every rig."""
    rng = np.random.default_rng(cfg.seed)
    solved = mdata.solve_rig_contacts(rigs)
    plans = [motion.contact_schedule(rng, cfg.clip_seconds) for _ in range(cfg.n_plans)]
    on_rig = [[motion.contact_clip(p, solved, r, rng) for r in range(len(rigs))] for p in plans]
    per_rig = []
    for r in range(len(rigs)):
        clips = [
            (k, mdata.GENERATORS[k](rng, cfg.clip_seconds), -1) for k in ("random", "synergy", "gesture")
        ]
        clips += [("contact", on_rig[p][r], p) for p in range(cfg.n_plans)]
        per_rig.append(clips)
    return per_rig, on_rig


def evaluate(cfg: EvalConfig) -> dict[str, Any]:
    model = AsrnModel(cfg.model, intra_op_threads=2)
    rigs = mdata.procedural_rigs("test", cfg.n_test_rigs)
    per_rig, on_rig = build_motions(cfg, rigs)
    rng = np.random.default_rng(cfg.seed + 1)
    accs = {m: Accumulator() for m in METHODS}
    n_pairs = 0
    step = motion.FPS // 5
    for a, src in enumerate(rigs):
        others = [b for b in range(len(rigs)) if b != a]
        for b in rng.choice(others, size=cfg.targets_per_source, replace=False):
            dst = rigs[int(b)]
            n_pairs += 1
            for kind, euler30, plan in per_rig[a]:
                Q30 = motion.euler_to_matrix(euler30)
                L30 = gtbs.local_from_tbs(Q30, src.model.R, src.model.M)  # (T30, 21, 3, 3)
                L5 = L30[::step]
                asm30 = gasm.asm_flat(*gasm.asm(*src.model.fk(L30), src.model.M)).astype(np.float32)
                truth = None
                if plan >= 0:
                    tQ = motion.euler_to_matrix(on_rig[plan][int(b)][::step])
                    truth = gtbs.local_from_tbs(tQ, dst.model.R, dst.model.M)
                outs = {
                    "Copy": copy_retarget(L5),
                    "TBS Copy": tbs_copy(L5, src.model, dst.model),
                    "ASRN": asrn_local(model, asm30[::step], dst)[0],
                    "ASRN (30 fps input)": asrn_local(model, asm30, dst)[0][::step],
                }
                for m, L_dst in outs.items():
                    score(accs[m], src, dst, L5, L_dst, kind, truth)
    table = {m: accs[m].result() for m in METHODS}
    return {
        "config": asdict(cfg),
        "pairs": n_pairs,
        "rigs": [{"name": r.name, **r.meta} for r in rigs],
        "table": table,
        "speed": speed(model, rigs[0], rigs[1]),
        "model_sha256": model.sha256,
        "pictures": pictures(model, rigs, Path(cfg.out).parent / "report"),
    }


def speed(model: AsrnModel, src: mdata.Rig, dst: mdata.Rig, T: int = 600) -> dict[str, float]:
    """Frames/s of the network (1 and 2 threads) and of the whole pipeline for one hand at T frames."""
    rng = np.random.default_rng(0)
    euler = motion.random_clip(rng, T / motion.FPS)[:T]
    L = gtbs.local_from_tbs(motion.euler_to_matrix(euler), src.model.R, src.model.M)
    out: dict[str, float] = {}
    asm = gasm.asm_flat(*gasm.asm(*src.model.fk(L), src.model.M)).astype(np.float32)
    for threads in (1, 2):
        m = AsrnModel(model.path, intra_op_threads=threads)
        m.warmup()
        t = time.perf_counter()
        for _ in range(3):
            m.run(asm.T[None], dst.static[None])
        out[f"network_fps_{threads}thread"] = 3 * T / (time.perf_counter() - t)
    t = time.perf_counter()
    for _ in range(3):
        a = gasm.asm_flat(*gasm.asm(*src.model.fk(L), src.model.M)).astype(np.float32)
        L_b, _ = asrn_local(model, a, dst)
        dst.model.fk(L_b)
    out["pipeline_fps_2thread"] = 3 * T / (time.perf_counter() - t)
    out["frames"] = float(T)
    return out


def pictures(model: AsrnModel, rigs: list[mdata.Rig], out_dir: Path) -> list[str]:
    """Source vs targets for the same contact pose (pinch_tight, ok) on three rigs -> PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    trio = rigs[:3]
    solved = mdata.solve_rig_contacts(trio)
    bones = (
        [(h, p) for h, p in enumerate(gtbs.HAND_PARENTS) if p >= 0] if hasattr(gtbs, "HAND_PARENTS") else []
    )
    if not bones:
        from service.geometry.hand import HAND_PARENTS

        bones = [(h, int(p)) for h, p in enumerate(HAND_PARENTS) if p >= 0]
    files = []
    for gesture in ("pinch_tight", "ok"):
        src = trio[0]
        e = np.repeat(solved[gesture][0][None], 8, axis=0)  # hold the pose for one 8-frame window
        L_src = gtbs.local_from_tbs(motion.euler_to_matrix(e), src.model.R, src.model.M)
        asm = gasm.asm_flat(*gasm.asm(*src.model.fk(L_src), src.model.M)).astype(np.float32)
        panels: list[tuple[str, mdata.Rig, np.ndarray]] = [("source", src, L_src)]
        for i, dst in enumerate(trio[1:], start=1):
            truth = gtbs.local_from_tbs(
                motion.euler_to_matrix(np.repeat(solved[gesture][i][None], 8, 0)), dst.model.R, dst.model.M
            )
            panels += [
                (f"rig {i}: TBS Copy", dst, tbs_copy(L_src, src.model, dst.model)),
                (f"rig {i}: ASRN", dst, asrn_local(model, asm, dst)[0]),
                (f"rig {i}: IK truth", dst, truth),
            ]
        fig = plt.figure(figsize=(3.2 * len(panels), 3.6))
        for j, (title, rig, L) in enumerate(panels):
            _, p = rig.model.fk(L[4])
            C = canonical_frame(rig.model.rest_pos, rig.model.side)
            q = p @ C / rig.model.sigma  # canonical frame: x forward, y dorsal, z lateral
            ax = fig.add_subplot(1, len(panels), j + 1, projection="3d")
            for h, par in bones:
                ax.plot(*zip(q[par], q[h], strict=True), color="tab:blue" if h < 17 else "tab:red", lw=2)
            ax.scatter(*q[[4, 8, 12, 16, 20]].T, color="k", s=8)
            d = gcontact.contact_distances(p).tip_tip[4, 3]
            ax.set_title(f"{title}\nthumb–index {d:.3f} σ", fontsize=9)
            ax.set_xlim(-0.3, 2.0), ax.set_ylim(-1.0, 1.0), ax.set_zlim(-1.0, 1.0)
            ax.view_init(elev=25, azim=-60)
            ax.set_xticks([]), ax.set_yticks([]), ax.set_zticks([])
        fig.suptitle(f"{gesture}: source rig and two other held-out rigs (canonical frame, σ units)")
        fig.tight_layout()
        path = out_dir / f"{gesture}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        files.append(str(path.relative_to(out_dir.parent)))
    return files


def fmt(v: float, key: str) -> str:
    if key.startswith("mse") or key == "violation_rate":
        return f"{v:.4f}"
    return f"{v:.3f}"


COLUMNS = [
    ("s_palm", "S_palm ↑"),
    ("s_finger_code", "S_finger (code) ↑"),
    ("s_finger_offdiag", "S_finger (off-diag) ↑"),
    ("mse_copy_paired", "MSE copy-paired (σ²) ↓"),
    ("contact_f1", "contact F1 ↑"),
    ("contact_precision", "contact P"),
    ("contact_recall", "contact R"),
    ("contact_distance_error", "contact dist. err (σ) ↓"),
    ("contact_truth_joint_error", "joint err vs IK truth (σ) ↓"),
    ("violation_rate", "anat. violations ↓"),
]


def report(result: dict[str, Any], manifest: dict[str, Any]) -> str:
    t = result["table"]
    lines = [
        "# ASRN evaluation report",
        "",
        "Generated by `make evaluate` (`python -m models.evaluate`) from the committed `models/asrn.onnx` "
        f"(sha256 `{result['model_sha256'][:16]}…`). Do not edit by hand.",
        "",
        "## Setup",
        "",
        f"* Held-out rigs: {len(result['rigs'])} procedural right hands from the *test* seed range "
        "(disjoint from the training and validation rigs; styles "
        + ", ".join(sorted({str(r.get("style")) for r in result["rigs"]}))
        + "), each a source for "
        f"{result['config']['targets_per_source']} other test rigs: {result['pairs']} ordered rig pairs.",
        f"* Held-out motions (seed {result['config']['seed']}): per source rig one random, one synergy and "
        f"one gesture clip of {result['config']['clip_seconds']:.0f} s, plus "
        f"{result['config']['n_plans']} contact plans (pinches, OK, tripod, key pinch, tips to palm) solved "
        "by IK on every rig; all scored at 5 fps.",
        "* Real fixture rigs: **not evaluated** — the rig-registration layer (`service.rigs.register`) was "
        "not available when this model was trained; training and evaluation use procedural rigs only.",
        "* Metric definitions: see the docstring of `models/evaluate.py` (S_* as spec §7.1, MSE as §7.2 in "
        "target hand-size units with the Copy ground truth, contacts via `service.geometry.contact` at "
        "0.05 σ, violations via `service.geometry.metrics.violation_rate`, 5° tolerance).",
        "",
        "## Table (held-out procedural rigs, held-out motions)",
        "",
        "| method | " + " | ".join(h for _, h in COLUMNS) + " |",
        "|---|" + "---|" * len(COLUMNS),
    ]
    for m in METHODS:
        lines.append(f"| {m} | " + " | ".join(fmt(t[m].get(k, float("nan")), k) for k, _ in COLUMNS) + " |")
    s = result["speed"]
    lines += [
        "",
        f"Speed (T = {int(s['frames'])} frames, this 2-core CPU): network "
        f"{s['network_fps_1thread']:.0f} frames/s on 1 thread, {s['network_fps_2thread']:.0f} frames/s on "
        f"2 threads; whole pipeline (ASM + network + decode + §2.7 + FK) {s['pipeline_fps_2thread']:.0f} "
        "frames/s. Copy and TBS Copy are pure numpy and not the bottleneck.",
        "",
        "## Targets",
        "",
    ]
    base_f1 = max(t["Copy"]["contact_f1"], t["TBS Copy"]["contact_f1"])
    checks = [
        (
            "S_finger (off-diag) ≥ TBS Copy + 0.03",
            t["ASRN"]["s_finger_offdiag"],
            t["TBS Copy"]["s_finger_offdiag"] + 0.03,
            True,
        ),
        ("contact F1 ≥ best baseline + 0.10", t["ASRN"]["contact_f1"], base_f1 + 0.10, True),
        (
            "anatomical violations ≤ TBS Copy",
            t["ASRN"]["violation_rate"],
            t["TBS Copy"]["violation_rate"],
            False,
        ),
    ]
    for name, got, bound, higher in checks:
        ok = got >= bound if higher else got <= bound
        lines.append(f"* {'PASS' if ok else 'FAIL'} — {name}: ASRN {got:.4f} vs bound {bound:.4f}")
    tr = manifest.get("training", {})
    lines += [
        "",
        "## Training (from models/manifest.json)",
        "",
        f"* Steps {tr.get('steps')}, batch {tr.get('batch_size')} self + {tr.get('batch_size')} cross pairs, "
        f"Adam lr {tr.get('lr')} (cosine to ×{tr.get('lr_min_ratio')}), clip {tr.get('grad_clip')}, "
        f"λ_ana {tr.get('lambda_ana')}, λ_contact_rec {tr.get('lambda_contact_rec')}, seed {tr.get('seed')}; "
        f"best checkpoint at step {tr.get('step')} by validation semi_rf.",
        f"* Wall clock: {float(tr.get('wall_clock_seconds', float('nan'))) / 60:.1f} min on this 2-core CPU "
        "(`make train` reproduces this configuration).",
        "",
        "## Pictures",
        "",
    ]
    lines += [f"![{Path(p).stem}]({p})" for p in result["pictures"]]
    lines += ["", "## Notes", "", *NOTES, ""]
    return "\n".join(lines)


NOTES = [
    "* Copy's MSE is 0 by construction (its output *is* the copy-paired ground truth), exactly the paper's "
    "MX2MX bias (§7.2, §11.3.6); the column is reported, not optimised for.",
    "* The contact clips' semantic truth is the IK solution of the same plan on the target rig (§11.3.4); "
    "the training rigs had their own plans and IK solutions, the test rigs and plans were never seen.",
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=EvalConfig.model)
    ap.add_argument("--out", default=EvalConfig.out)
    ap.add_argument("--n_test_rigs", type=int, default=EvalConfig.n_test_rigs)
    args = ap.parse_args()
    cfg = EvalConfig(model=args.model, out=args.out, n_test_rigs=args.n_test_rigs)
    t0 = time.time()
    result = evaluate(cfg)
    result["seconds"] = time.time() - t0
    out = Path(cfg.out)
    manifest_path = Path(cfg.model).with_name("manifest.json")
    manifest = json.loads(manifest_path.read_text())
    (out.parent / "report").mkdir(parents=True, exist_ok=True)
    (out.parent / "report" / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    out.write_text(report(result, manifest))
    print(json.dumps(result["table"], indent=2))
    print(f"wrote {out} in {result['seconds']:.0f} s")


if __name__ == "__main__":
    main()
