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
import os
import time
from collections.abc import Callable, Iterator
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
from service.geometry import refine as grefine
from service.geometry import tbs as gtbs
from service.geometry.baselines import copy_retarget, tbs_copy
from service.geometry.canonical import canonical_frame
from service.geometry.hand import HAND_PARENTS
from service.geometry.semantic import SemanticRefinement
from service.inference.model import AsrnModel
from service.rigs.register import register_rig

MODELS_DIR = Path(__file__).resolve().parent
METHODS = (
    "Copy",
    "TBS Copy",
    "TBS Copy + contacts",
    "ASRN",
    "ASRN (30 fps input)",
    "ASRN + limit clamp",
    "ASRN + clamp + contacts",
    "ASRN + clamp + semantic + contacts",
)
"""Rows. "ASRN" is the network alone; "+ limit clamp" and "+ contacts" are the service's decode-side steps
(service.geometry.refine.constrain_tbs, the default of mode ``asrn``); "TBS Copy + contacts" shows what the
contact refinement does without the network; "+ semantic" is the opt-in ``semantic_refinement``
(service.geometry.semantic)."""
SEMANTIC = "ASRN + clamp + semantic + contacts"
SERVICE_DEFAULT = "ASRN + clamp + contacts"
"""The row that is what the service's mode ``asrn`` computes with its default settings."""


@dataclass(frozen=True)
class EvalConfig:
    model: str = str(MODELS_DIR / "asrn.onnx")
    out: str = str(MODELS_DIR / "REPORT.md")
    n_test_rigs: int = 12
    targets_per_source: int = 3
    clip_seconds: float = 8.0
    n_plans: int = 6
    seed: int = 777  # motion seed, distinct from training (9923) and validation (9924)
    real_rigs: bool = True  # also score the REAL_TEST fixture rigs (models.data) as targets
    split: str = "test"  # "val" scores the validation rigs instead (for decisions; never tune on test)


def asrn_local(model: AsrnModel, asm_flat: np.ndarray, dst: mdata.Rig) -> tuple[np.ndarray, np.ndarray]:
    """Network on one clip: asm (T, 1740) -> (L_B (T, 21, 3, 3), Q (T, 5, 3, 3, 3))."""
    rot6d = model.run(asm_flat.T[None], dst.static[None])[0]  # (90, T)
    d6 = rot6d.T.reshape(-1, 5, 3, 6).astype(np.float64)  # (T, 90) -> (T, 5, 3, 6)
    Q = gquat.sixd_to_matrix(d6)  # (T, 5, 3, 3, 3)
    return gtbs.local_from_tbs(Q, dst.model.R, dst.model.M), Q


def constrained(
    Q: np.ndarray,
    dst: mdata.Rig,
    Q_src: np.ndarray,
    d_src: np.ndarray,
    contacts: bool,
    semantic_asm: np.ndarray | None = None,
) -> np.ndarray:
    """The service's decode-side steps on TBS rotations ``Q`` (T, 5, 3, 3, 3) -> L_B: the limit clamp
    widened by the source's own pose, optionally the semantic refinement towards the source's flat ASM
    ``semantic_asm`` (T, 1740), and optionally the contact refinement (service.geometry.refine)."""
    Qc = grefine.constrain_tbs(
        Q,
        dst.model,
        Q_src,
        d_src,
        fps=5.0,
        contacts=grefine.ContactRefinement() if contacts else None,
        semantics=None if semantic_asm is None else SemanticRefinement(),
        source_asm=semantic_asm,
    )
    return gtbs.local_from_tbs(Qc, dst.model.R, dst.model.M)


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
) -> tuple[list[list[tuple[str, np.ndarray, int]]], list[list[np.ndarray]]]:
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


Clip = tuple[mdata.Rig, mdata.Rig, str, np.ndarray, np.ndarray, np.ndarray | None]


def clips(
    rigs: list[mdata.Rig],
    per_rig: list[list[tuple[str, np.ndarray, int]]],
    on_rig: list[list[np.ndarray]],
    targets: dict[int, list[int]],
) -> Iterator[Clip]:
    """Every (source clip, target rig) of the protocol: ``(src, dst, kind, L5 (T, 21, 3, 3) at 5 fps,
    asm30 (T30, 1740) float32 at 30 fps, IK truth L_B at 5 fps or None)``."""
    step = motion.FPS // 5
    for a, dsts in targets.items():
        src = rigs[a]
        for kind, euler30, plan in per_rig[a]:
            L30 = gtbs.local_from_tbs(motion.euler_to_matrix(euler30), src.model.R, src.model.M)
            asm30 = gasm.asm_flat(*gasm.asm(*src.model.fk(L30), src.model.M)).astype(np.float32)
            for b in dsts:
                dst = rigs[b]
                truth = None
                if plan >= 0:
                    tQ = motion.euler_to_matrix(on_rig[plan][b][::step])
                    truth = gtbs.local_from_tbs(tQ, dst.model.R, dst.model.M)
                yield src, dst, kind, L30[::step], asm30, truth


def procedural_targets(cfg: EvalConfig, n: int) -> dict[int, list[int]]:
    """Each of the ``n`` procedural rigs → ``cfg.targets_per_source`` other ones (seeded by ``cfg.seed``)."""
    rng = np.random.default_rng(cfg.seed + 1)
    k = cfg.targets_per_source
    return {
        a: [int(b) for b in rng.choice([b for b in range(n) if b != a], k, replace=False)] for a in range(n)
    }


def real_targets(n: int, n_all: int) -> dict[int, list[int]]:
    """Every real rig (indices ``n .. n_all − 1``) → the target of 4 procedural sources and of the other real
    rigs: source index → its target indices."""
    out: dict[int, list[int]] = {}
    for b in range(n, n_all):
        for a in [*range(min(4, n)), *(r for r in range(n, n_all) if r != b)]:
            out.setdefault(a, []).append(b)
    return out


@dataclass(frozen=True)
class Pair:
    """One source clip and one target rig, with what every method starts from (all at 5 fps)."""

    model: AsrnModel
    src: mdata.Rig
    dst: mdata.Rig
    L5: np.ndarray  # (T, 21, 3, 3) source hand-local rotations
    asm30: np.ndarray  # (T30, 1740) float32 source ASM at 30 fps
    Q_src: np.ndarray  # (T, 5, 3, 3, 3) source TBS rotations
    d_src: np.ndarray  # (T, 115) source contact distances
    asm_src: np.ndarray  # (T, 1740) float64 source ASM
    L_asrn: np.ndarray  # the network alone: L_B (T, 21, 3, 3) ...
    Q_asrn: np.ndarray  # ... and its TBS rotations (T, 5, 3, 3, 3)


def method_outputs(pair: Pair) -> dict[str, np.ndarray]:
    """Every :data:`METHODS` row's L_B (T, 21, 3, 3) for one pair."""
    p, step = pair, motion.FPS // 5
    return {
        "Copy": copy_retarget(p.L5),
        "TBS Copy": tbs_copy(p.L5, p.src.model, p.dst.model),
        "TBS Copy + contacts": constrained(p.Q_src, p.dst, p.Q_src, p.d_src, contacts=True),
        "ASRN": p.L_asrn,
        "ASRN (30 fps input)": asrn_local(p.model, p.asm30, p.dst)[0][::step],
        "ASRN + limit clamp": constrained(p.Q_asrn, p.dst, p.Q_src, p.d_src, contacts=False),
        "ASRN + clamp + contacts": constrained(p.Q_asrn, p.dst, p.Q_src, p.d_src, contacts=True),
        SEMANTIC: constrained(p.Q_asrn, p.dst, p.Q_src, p.d_src, contacts=True, semantic_asm=p.asm_src),
    }


def run_pairs(
    model: AsrnModel,
    rigs: list[mdata.Rig],
    per_rig: list[list[tuple[str, np.ndarray, int]]],
    on_rig: list[list[np.ndarray]],
    targets: dict[int, list[int]],
    outputs: Callable[[Pair], dict[str, np.ndarray]] = method_outputs,
) -> dict[str, dict[str, float]]:
    """Retarget every source clip of rig a onto each rig in targets[a] with every method of ``outputs``;
    pooled metrics per method."""
    accs: dict[str, Accumulator] = {}
    step = motion.FPS // 5
    for src, dst, kind, L5, asm30, truth in clips(rigs, per_rig, on_rig, targets):
        G_a, p_a = src.model.fk(L5)
        pair = Pair(
            model,
            src,
            dst,
            L5,
            asm30,
            gtbs.tbs_from_local(L5, src.model.R, src.model.M),
            gcontact.pair_distances(p_a),
            gasm.asm_features(G_a, p_a, src.model.M),
            *asrn_local(model, asm30[::step], dst),
        )
        for m, L_dst in outputs(pair).items():
            score(accs.setdefault(m, Accumulator()), src, dst, L5, L_dst, kind, truth)
    return {m: a.result() for m, a in accs.items()}


def evaluate(cfg: EvalConfig, threads: int = 2) -> dict[str, Any]:
    model = AsrnModel(cfg.model, intra_op_threads=threads)
    proc = mdata.procedural_rigs(cfg.split, cfg.n_test_rigs)
    real = mdata.real_rigs(mdata.REAL_TEST) if cfg.real_rigs and cfg.split == "test" else []
    rigs = proc + real
    per_rig, on_rig = build_motions(cfg, rigs)
    n = len(proc)
    proc_targets = procedural_targets(cfg, n)
    tables = {"procedural": run_pairs(model, rigs, per_rig, on_rig, proc_targets)}
    targets_real = real_targets(n, len(rigs)) if real else {}
    if real:
        tables["real"] = run_pairs(model, rigs, per_rig, on_rig, targets_real)
    return {
        "config": asdict(cfg),
        "pairs": {
            "procedural": sum(map(len, proc_targets.values())),
            "real": sum(map(len, targets_real.values())),
        },
        "rigs": [{"name": r.name, **r.meta} for r in rigs],
        "tables": tables,
        "speed": speed(model, rigs[0], rigs[1]),
        "real_poses": real_poses(model) if cfg.split == "test" else {},
        "model_sha256": model.sha256,
        "pictures": pictures(
            model, proc[:1] + real[:2] if len(real) >= 2 else proc[:3], Path(cfg.out).parent / "report"
        ),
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
    out["load_average_1min"] = os.getloadavg()[0]  # the machine is shared: other sessions' load
    return out


def short(rig: mdata.Rig) -> str:
    """A short label: ``quaternius`` for ``real-quaternius-superhero-male``, ``test-30000`` for procedural."""
    return rig.name.removeprefix("real-").split("-")[0] if rig.name.startswith("real-") else rig.name[5:]


REAL_POSE_TARGETS = {
    "Quaternius": "quaternius-superhero-male/Superhero_Male_FullBody.glb",
    "Rocketbox": "rocketbox-male-adult-01/Male_Adult_01.assimp.glb",
    "Ultraleap (right)": "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb",
    "WebXR": "webxr-generic-hand/left.glb",
}
POSE_METHODS: dict[str, dict[str, Any]] = {
    "TBS Copy": {"mode": "tbs_copy"},
    "ASRN": {"mode": "asrn", "anatomical_clamp": False, "keep_contacts": False},
    "ASRN + limit clamp": {"mode": "asrn", "keep_contacts": False},
    SERVICE_DEFAULT: {"mode": "asrn"},
    SEMANTIC: {"mode": "asrn", "semantic_refinement": True},
}


def real_poses(model: AsrnModel) -> dict[str, dict[str, float]]:
    """The godot-xr-hand fixture's left-hand poses, one pose per request, through the service pipeline
    (``service.retarget.retarget``) onto real fixture rigs: mean S_finger (off-diagonal) per method and
    target.

    Not held out: 4 of the right-hand versions of these poses are training keyframes (models.data)."""
    from service.retarget import Motion, retarget

    def record(rel: str) -> Any:
        return register_rig((mdata.FIXTURES / "rigs" / rel).read_bytes(), Path(rel).name)

    poses = json.loads((mdata.FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json").read_text())
    motions = [
        Motion.parse(30.0, {n: [q] for n, q in pose.items()}) for pose in poses["poses"]["left"].values()
    ]
    src = record("godot-xr-hand/hand_l.gltf")
    out: dict[str, dict[str, float]] = {m: {} for m in POSE_METHODS}
    for target, rel in REAL_POSE_TARGETS.items():
        dst = record(rel)
        for method, kwargs in POSE_METHODS.items():
            scores = [
                next(iter(retarget(src, dst, m, model=model, **kwargs).scores.values()))["s_finger_offdiag"]
                for m in motions
            ]
            out[method][target] = float(np.mean(scores))
    out["poses"] = {"count": float(len(motions))}
    return out


def pictures(model: AsrnModel, rigs: list[mdata.Rig], out_dir: Path) -> list[str]:
    """Source vs targets for the same contact pose (pinch_tight, ok) on three rigs -> PNGs: TBS Copy, the
    network alone, the service's default (network + clamp + contacts) and the IK truth."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    trio = rigs[:3]
    solved = mdata.solve_rig_contacts(trio)
    bones = [(h, int(p)) for h, p in enumerate(HAND_PARENTS) if p >= 0]
    files = []
    for gesture in ("pinch_tight", "ok"):
        src = trio[0]
        e = np.repeat(solved[gesture][0][None], 8, axis=0)  # hold the pose for one 8-frame window
        L_src = gtbs.local_from_tbs(motion.euler_to_matrix(e), src.model.R, src.model.M)
        asm = gasm.asm_flat(*gasm.asm(*src.model.fk(L_src), src.model.M)).astype(np.float32)
        Q_src = gtbs.tbs_from_local(L_src, src.model.R, src.model.M)
        d_src = gcontact.pair_distances(src.model.fk(L_src)[1])
        panels: list[tuple[str, mdata.Rig, np.ndarray]] = [(f"source: {short(src)}", src, L_src)]
        for i, dst in enumerate(trio[1:], start=1):
            truth = gtbs.local_from_tbs(
                motion.euler_to_matrix(np.repeat(solved[gesture][i][None], 8, 0)), dst.model.R, dst.model.M
            )
            L_net, Q_net = asrn_local(model, asm, dst)
            panels += [
                (f"{short(dst)}: TBS Copy", dst, tbs_copy(L_src, src.model, dst.model)),
                (f"{short(dst)}: ASRN (network)", dst, L_net),
                (f"{short(dst)}: ASRN (service)", dst, constrained(Q_net, dst, Q_src, d_src, contacts=True)),
                (f"{short(dst)}: IK truth", dst, truth),
            ]
        fig = plt.figure(figsize=(3.2 * len(panels), 4.0))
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
        fig.suptitle(f"{gesture}: source {trio[0].name} → held-out targets (canonical frame, σ units)")
        fig.subplots_adjust(left=0.01, right=0.99, bottom=0.02, top=0.78, wspace=0.05)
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


def table_lines(t: dict[str, dict[str, float]]) -> list[str]:
    lines = ["| method | " + " | ".join(h for _, h in COLUMNS) + " |", "|---|" + "---|" * len(COLUMNS)]
    for m in METHODS:
        lines.append(f"| {m} | " + " | ".join(fmt(t[m].get(k, float("nan")), k) for k, _ in COLUMNS) + " |")
    return lines


def target_lines(t: dict[str, dict[str, float]], method: str = "ASRN") -> list[str]:
    """The issue's acceptance targets, PASS / FAIL."""
    base_f1 = max(t["Copy"]["contact_f1"], t["TBS Copy"]["contact_f1"])
    a, tc = t[method], t["TBS Copy"]
    checks = [
        ("S_finger (off-diag) ≥ TBS Copy + 0.03", a["s_finger_offdiag"], tc["s_finger_offdiag"] + 0.03, True),
        ("contact F1 ≥ best baseline + 0.10", a["contact_f1"], base_f1 + 0.10, True),
        ("anatomical violations ≤ TBS Copy", a["violation_rate"], tc["violation_rate"], False),
    ]
    out = []
    for name, got, bound, higher in checks:
        ok = got >= bound if higher else got <= bound
        out.append(f"* {'PASS' if ok else 'FAIL'} — {name}: {method} {got:.4f} vs bound {bound:.4f}")
    return out


def report(result: dict[str, Any], manifest: dict[str, Any]) -> str:
    cfg, pairs = result["config"], result["pairs"]
    proc = [r for r in result["rigs"] if r.get("style") != "real"]
    real = [r for r in result["rigs"] if r.get("style") == "real"]
    styles = ", ".join(sorted({str(r.get("style")) for r in proc}))
    lines = [
        "# ASRN evaluation report",
        "",
        "Generated by `make evaluate` (`python -m models.evaluate`) from the committed `models/asrn.onnx` "
        f"(sha256 `{result['model_sha256'][:16]}…`). Do not edit by hand.",
        "",
        "## Setup",
        "",
        f"* Held-out procedural rigs: {len(proc)} right hands from the *test* seed range (disjoint from the "
        f"training and validation rigs; styles {styles}), each a source for {cfg['targets_per_source']} "
        f"other test rigs: {pairs['procedural']} ordered pairs.",
        "* Held-out real rigs (fixtures registered by `service.rigs.register`, right hands, never used in "
        "training or model selection): " + ", ".join(r["name"] for r in real) + ". Each is the target of 4 "
        f"procedural test sources and of the other real test rigs: {pairs['real']} ordered pairs.",
        f"* Held-out motions (seed {cfg['seed']}): per source rig one random, one synergy and one gesture "
        f"clip of {cfg['clip_seconds']:.0f} s, plus {cfg['n_plans']} contact plans (pinches, OK, tripod, "
        "key pinch, tips to palm) solved by IK on every rig; all scored at 5 fps.",
        "* Metric definitions: see the docstring of `models/evaluate.py` (S_* as spec §7.1, MSE as §7.2 in "
        "target hand-size units with the Copy ground truth, contacts via `service.geometry.contact` at "
        "0.05 σ, violations via `service.geometry.metrics.violation_rate`, 5° tolerance).",
    ]
    for name, title in (
        ("procedural", "held-out procedural rigs"),
        ("real", "held-out real rigs as targets"),
    ):
        if name not in result["tables"]:
            continue
        t = result["tables"][name]
        lines += ["", f"## Table: {title}, held-out motions", "", *table_lines(t), ""]
        lines += [
            "Targets: the network alone, what the service computes by default (clamp + contacts), and with "
            "the opt-in `semantic_refinement`:",
            "",
            *target_lines(t),
            *target_lines(t, SERVICE_DEFAULT),
            *target_lines(t, SEMANTIC),
        ]
    rp = result.get("real_poses") or {}
    if rp:
        targets = list(REAL_POSE_TARGETS)
        lines += [
            "",
            "## Real hand-authored poses (not held out)",
            "",
            f"The {int(rp['poses']['count'])} left-hand poses of the godot-xr-hand fixture, one pose per "
            "request through the service pipeline, from the godot left hand onto real rigs: mean S_finger "
            "(off-diagonal). Four of these poses (right-hand versions, clipped to the limits) are training "
            "keyframes, so this is a check on real authored poses, not a held-out result.",
            "",
            "| method | " + " | ".join(targets) + " |",
            "|---|" + "---:|" * len(targets),
            *(f"| {m} | " + " | ".join(f"{rp[m][t]:.3f}" for t in targets) + " |" for m in POSE_METHODS),
        ]
    s = result["speed"]
    lines += [
        "",
        "## Speed",
        "",
        f"T = {int(s['frames'])} frames on this 2-core CPU: network {s['network_fps_1thread']:.0f} frames/s "
        f"on 1 thread, {s['network_fps_2thread']:.0f} frames/s on 2 threads; whole pipeline (ASM + network "
        f"+ decode + §2.7 + FK) {s['pipeline_fps_2thread']:.0f} frames/s. Copy and TBS Copy are pure numpy. "
        f"Measured while other sessions loaded the machine (1-minute load average "
        f"{s.get('load_average_1min', float('nan')):.1f}), so thread scaling is not representative.",
    ]
    tr = manifest.get("training", {})
    lines += [
        "",
        "## Training (from models/manifest.json)",
        "",
        f"* Steps {tr.get('steps')}, batch {tr.get('batch_size')} self + {tr.get('batch_size')} cross "
        f"pairs, Adam lr {tr.get('lr')} (cosine to ×{tr.get('lr_min_ratio')}), clip {tr.get('grad_clip')}, "
        f"λ_ana {tr.get('lambda_ana')}, λ_contact_rec {tr.get('lambda_contact_rec')}, seed "
        f"{tr.get('seed')}; best checkpoint at step {tr.get('step')} by validation semi_rf (procedural "
        "validation rigs).",
        f"* Wall clock: {float(tr.get('wall_clock_seconds', float('nan'))) / 60:.1f} min on this shared "
        "2-core CPU, data generation included (`make train` reproduces this configuration).",
        "",
        "## Pictures",
        "",
    ]
    lines += [f"![{Path(p).stem}]({p})" for p in result["pictures"]]
    lines += ["", "## Notes", "", *NOTES, ""]
    return "\n".join(lines)


NOTES = [
    "* **Copy's MSE is 0 by construction** (its output *is* the copy-paired ground truth), exactly the "
    "paper's MX2MX bias (§7.2, §11.3.6); the column is reported, not optimised for.",
    "* The contact clips' semantic truth is the IK solution of the same plan on the target rig (§11.3.4); "
    "the training rigs had their own plans and IK solutions; the test rigs and plans were never seen.",
    "* **Anatomical violations.** TBS Copy of in-range source poses is in range by construction, so the "
    "target asks for zero violations. The network's violations are almost all *twist* beyond 5° at the "
    "MCPs / thumb CMC (bend limits are essentially never broken; measured on the validation rigs): with "
    "λ_ana = 0.1 (code-faithful, §6.3) the semantic terms win over the small twist penalty. The service "
    "clamps the decoded Euler angles to the §6.3 limits (`service.geometry.metrics.clamp_to_limits`), "
    "widened per frame to wherever the source joint goes, so it never has more violations than the pose "
    "it copies; it is not part of the ONNX model.",
    "* **Contacts.** The 0.05 σ threshold between joint centres is strict (a contact survives only if both "
    "joints land within ~0.03 σ of the IK truth), so the network alone keeps few of them, and on the real "
    "rigs fewer than TBS Copy. The service's contact refinement (`service.geometry.refine`, on by default "
    "in mode `asrn`) solves, in the frames where the source has pairs nearer than 0.1 σ (0.25 σ for the "
    "thumb's pairs with other fingers: real pinches touch skin to skin), for the target angles whose "
    "contact distances equal the source's. Its settings (prior 0.01, closeness scale 0.15 σ, 16 "
    "iterations) were chosen on the validation rigs and the godot-xr Pinch / OK poses, never on this "
    'test split. The "TBS Copy + contacts" row shows that most of the contact gain is the '
    "refinement's, not the network's.",
    "* **S_finger.** The network gains +0.02 (off-diagonal) over TBS Copy on held-out rigs, short of the "
    "+0.03 target; the paper's margin (+0.04) came from 100 epochs on real mocap. On the validation rigs "
    "it gains +0.033 (0.955 against TBS Copy's 0.922, `--split val`): the margin grows with how far the "
    "rigs' proportions differ, and the test rigs happen to be closer to each other. How high any method "
    "could go: [CEILING.md](CEILING.md) (`make ceiling-study`) maximises S_finger itself, frame by frame, "
    "inside the same limits, on these test pairs.",
    "* A fine-tune of the shipped checkpoint with an extra unweighted finger-cosine loss (models/train.py "
    "`--lambda_sf 5`, 800 steps) was tried and not shipped: on the validation rigs it raised the network's "
    "S_finger from 0.955 to 0.960 and its violations from 8.9 % to 20.9 %; after the clamp and the contact "
    "refinement the gain was +0.003.",
    "* An extra proximity loss (λ = 10 on source pairs closer than 0.1 σ) was tried and abandoned: at 600 "
    "steps its validation semi_rf was −1.722 against −1.752 without it (validation rigs only).",
    "* Ablation (validation rigs only, not shipped): λ_ana = 1.0 instead of the code's 0.1, in a 1200-step "
    "run, cut the validation violation rate from 4.6 % to 0.2 % at a small semantic cost (val semi_rf "
    "−1.755 and S_finger 0.901, against −1.770 and 0.909 for the shipped 2400-step run). A full-length "
    "λ_ana = 1.0 run is the obvious next step if the violation target matters more than code fidelity.",
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=EvalConfig.model)
    ap.add_argument("--out", default=EvalConfig.out)
    ap.add_argument("--n_test_rigs", type=int, default=EvalConfig.n_test_rigs)
    ap.add_argument("--targets_per_source", type=int, default=EvalConfig.targets_per_source)
    ap.add_argument("--n_plans", type=int, default=EvalConfig.n_plans)
    ap.add_argument("--threads", type=int, default=2, help="onnxruntime intra-op threads")
    ap.add_argument("--split", choices=["test", "val"], default="test")
    args = ap.parse_args()
    cfg = EvalConfig(
        model=args.model,
        out=args.out,
        n_test_rigs=args.n_test_rigs,
        targets_per_source=args.targets_per_source,
        n_plans=args.n_plans,
        split=args.split,
        seed=EvalConfig.seed if args.split == "test" else EvalConfig.seed + 100,
    )
    t0 = time.time()
    result = evaluate(cfg, threads=args.threads)
    result["seconds"] = time.time() - t0
    out = Path(cfg.out)
    manifest_path = Path(cfg.model).with_name("manifest.json")
    manifest = json.loads(manifest_path.read_text())
    (out.parent / "report").mkdir(parents=True, exist_ok=True)
    (out.parent / "report" / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    out.write_text(report(result, manifest))
    if cfg.split == "test" and out.resolve() == manifest_path.with_name("REPORT.md").resolve():
        # headline test metrics into the shipped model's manifest (the sha256 covers the ONNX file only)
        keys = ("s_palm", "s_finger_code", "s_finger_offdiag", "contact_f1", "violation_rate")
        rows = ("Copy", "TBS Copy", "ASRN", SERVICE_DEFAULT)
        manifest.setdefault("metrics", {})["test"] = {
            split: {m: {k: round(t[m][k], 4) for k in keys} for m in rows}
            for split, t in result["tables"].items()
        }
        manifest["metrics"]["test_report"] = "REPORT.md"
        manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    print(json.dumps(result["tables"], indent=2))
    print(f"wrote {out} in {result['seconds']:.0f} s")


if __name__ == "__main__":
    main()
