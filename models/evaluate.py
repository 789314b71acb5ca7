"""Evaluate the shipped ONNX ASRN, its decode and the baselines on held-out rigs and motions -> REPORT.md.

Usage::

    python -m models.evaluate     # models/asrn.onnx -> models/REPORT.md, models/report/*.png, metrics.json

Two protocols.

1. Generated motion on held-out rigs (method-spec §7, §11.4). Rigs: the procedural *test* split (seed range
   disjoint from train and val; nothing here was used for training or model selection) and three real
   fixture rigs never used in training. Motions: fresh seeds — per source rig one clip of each generator
   (random, synergy, gesture) plus contact plans solved by IK on every test rig. Each source rig is
   retargeted onto ``targets_per_source`` other test rigs. Everything runs at 5 fps (the training rate,
   §5.3); the "30 fps input" row feeds the native-rate ASM instead and scores the same frames. The decode
   rows call the service's own decode-side steps (``service.geometry.refine.constrain_hands``) exactly as
   the pipeline builds them (``service.retarget.pipeline._HandPair.to_constrain``): the network's output,
   TBS Copy and direction copy as the starts, the source's TBS angles widening the limits.
2. Real hand-authored motion the model never saw: the godot-xr-hand fixture poses (left and right) that the
   model's manifest does not list among its training or validation gestures, one clip per side (a pose per
   frame, 30 fps) from the godot hand onto the Quaternius, Rocketbox, Ultraleap (same side) and WebXR (same
   side) fixture rigs, through the service pipeline in process (``service.retarget.retarget`` on rigs
   registered by ``service.rigs.register.register_rig``; its rotations are on the registered tree, which is
   what the scores here pose). The poses the model did see are scored the same way, separately.
3. The same held-out poses as tracked landmarks: each frame's 21 MediaPipe landmarks are the godot hand's
   joint positions by its FK, made into a source rig and motion by
   ``service.retarget.landmarks.landmark_source`` (what ``source_landmarks`` on POST /v1/retarget does),
   retargeted onto the same targets and scored against the godot hand's own pose; and the jitter figure:
   each pose held 2 s at 30 fps with 2 mm of Gaussian noise on every landmark coordinate, the RMS
   frame-to-frame change of the default result's finger rotations.

Metrics, on the target rig posed by each method (features by service.geometry), the source posed on its own:

* S_palm, S_finger (§7.1) — code form (diagonal counted as 0, ≤ 0.95) and off-diagonal mean;
* skin contacts (service.geometry.skin_contact, as the service's scores): the 19 skin pairs per hand (10
  fingertip pairs, the thumb tip against each finger's nearest phalanx, each fingertip against the nearest
  palm anchor), in contact below 0.25 σ (each hand's own σ); precision, recall and F1 pooled over frames,
  pairs and clips; d_err the mean |d_target − d_source| (σ) over the source's contacts;
* keypoint error: the mean distance (σ, each hand in its own units) between the source's and the target's
  20 finger joints in each hand's canonical palm frame (§10.2, ``service.geometry.canonical``);
* anatomical violation rate (``service.geometry.metrics.violation_rate``): joints beyond the §6.3 limits
  with per-joint flexion maxima (MCP 100°, PIP 115°, DIP 90°) by more than 5°, judged in the Euler solution
  nearer the limits;
* protocol 1 only: MSE (§7.2) on copy-paired clips (the ground truth is the source's local rotations copied
  onto the target, so Copy scores 0 by construction, as in the paper; target hand-size units); on the
  contact clips the joint-centre contacts of §11.4 (service.geometry.contact, 0.05 σ, the 115 pairs) and the
  joint error against the per-rig IK truth (σ);
* which start the default decode takes at its key frames (``service.geometry.refine.best_starts``: the
  network, TBS Copy or direction copy, whichever lies nearest the source's ASM);
* speed: network frames/s (onnxruntime, 1 thread and 2 threads) and the default decode's frames/s.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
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
from service.geometry.baselines import copy_retarget, direction_copy, tbs_copy
from service.geometry.canonical import canonical_frame
from service.geometry.hand import HAND_PARENTS, HandModel
from service.geometry.semantic import SemanticRefinement, asm_cost
from service.geometry.skin_contact import SKIN_CONTACT_THRESHOLD, skin_distances
from service.inference.model import AsrnModel
from service.rigs.register import register_rig

MODELS_DIR = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Decode:
    """Mode ``asrn``'s three switches (docs/api.md): ``anatomical_clamp``, ``keep_contacts`` and
    ``semantic_refinement`` (the choice of start and the semantic pass)."""

    clamp: bool = True
    contacts: bool = True
    semantic: bool = True

    def options(self) -> dict[str, bool]:
        """The pipeline's keyword arguments (``service.retarget.retarget``)."""
        return {
            "anatomical_clamp": self.clamp,
            "keep_contacts": self.contacts,
            "semantic_refinement": self.semantic,
        }


COPY, TBS, DIRECTION = "copy", "TBS Copy", "direction copy"
TBS_CONTACTS = "TBS Copy + contacts"
SERVICE_DEFAULT = "asrn (default)"
FAST = 'asrn, "semantic_refinement": false'
NO_CLAMP = 'asrn, "anatomical_clamp": false'
NO_CONTACTS = 'asrn, "keep_contacts": false'
NETWORK = "network alone (all three off)"
NETWORK_30 = "network alone, 30 fps input"
DECODES = {
    SERVICE_DEFAULT: Decode(),
    FAST: Decode(semantic=False),
    NO_CLAMP: Decode(clamp=False),
    NO_CONTACTS: Decode(contacts=False),
    NETWORK: Decode(clamp=False, contacts=False, semantic=False),
}
"""Mode ``asrn`` with its default settings and with each switch off (the network alone: all three off)."""
BASELINE_MODES = {COPY: "copy", TBS: "tbs_copy", DIRECTION: "direction_copy"}
METHODS = (COPY, TBS, DIRECTION, TBS_CONTACTS, *DECODES, NETWORK_30)
"""Rows of the generated-motion tables. "TBS Copy + contacts" is TBS Copy through the clamp and the contact
pass (what the contact pass does without the network)."""
REAL_METHODS = (COPY, TBS, DIRECTION, *DECODES)
"""Rows of the real-pose tables."""
LANDMARK_TBS = "TBS Copy, landmark source"
LANDMARK_DIRECTION = "direction copy, landmark source"
LANDMARK_DEFAULT = "asrn (default), landmark source"
LANDMARK_METHODS = {LANDMARK_TBS: TBS, LANDMARK_DIRECTION: DIRECTION, LANDMARK_DEFAULT: SERVICE_DEFAULT}
LANDMARK_OWN = "asrn (default), landmark source, scored against its synthetic source"
"""Rows of the held-out real poses sent as MediaPipe landmarks: each -> the rotation-source row it runs."""
JITTER_M, JITTER_FRAMES = 0.002, 60
"""The jitter figure: Gaussian noise (standard deviation, metres: the godot rig's units) on every landmark
coordinate of a pose held for this many frames at 30 fps (2 s)."""
SOURCE = "source (its own violations)"
"""A row with the source pose's own violation rate: the decode may go as far beyond the limits as it."""
STARTS = ("network", "TBS Copy", "direction copy")
"""The default decode's candidate starts, in the order the pipeline passes them (``best_starts`` indices)."""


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


@dataclass
class StartTally:
    """Which start :func:`service.geometry.refine.best_starts` picked at each key frame, and the candidates'
    ASM costs (the cost it minimises), optionally by a label per key frame (a pose name)."""

    wins: list[int] = field(default_factory=lambda: [0] * len(STARTS))
    cost_sums: list[float] = field(default_factory=lambda: [0.0] * len(STARTS))
    near: int = 0  # keys where the network's cost is within 10 % of the winner's
    keys: int = 0
    by_label: dict[str, list[int]] = field(default_factory=dict)
    labels: list[str] | None = None  # per frame of the clip being decoded

    def add(self, best: np.ndarray, costs: np.ndarray, keys: np.ndarray) -> None:
        for i in range(len(STARTS)):
            self.wins[i] += int(np.count_nonzero(best == i))
            self.cost_sums[i] += float(costs[i].sum())
        self.near += int(np.count_nonzero(costs[0] <= 1.1 * costs.min(axis=0)))
        self.keys += len(best)
        if self.labels is not None:
            for k, b in zip(keys, best, strict=True):
                self.by_label.setdefault(self.labels[int(k)], [0] * len(STARTS))[int(b)] += 1

    def result(self) -> dict[str, Any]:
        n = max(self.keys, 1)
        return {
            "keys": self.keys,
            "share": {s: w / n for s, w in zip(STARTS, self.wins, strict=True)},
            "mean_cost": {s: c / n for s, c in zip(STARTS, self.cost_sums, strict=True)},
            "network_within_10pct": self.near / n,
            "by_label": self.by_label,
        }


@contextmanager
def tally_starts(tally: StartTally | None) -> Iterator[None]:
    """Record every :func:`~service.geometry.refine.best_starts` call made inside (the decode looks it up in
    its module, so the pipeline's own calls are seen) into ``tally``; nothing is changed in what it picks."""
    if tally is None:
        yield
        return
    original = grefine.best_starts

    def recording(hand: grefine.HandToConstrain, candidates: Any, keys: np.ndarray) -> np.ndarray:
        best = original(hand, candidates, keys)
        src_asm = np.asarray(hand.source_asm, dtype=np.float64)[keys]
        costs = np.stack([asm_cost(hand.model, c, src_asm) for c in np.asarray(candidates)])
        tally.add(best, costs, keys)
        return best

    grefine.best_starts = recording  # type: ignore[assignment]
    try:
        yield
    finally:
        grefine.best_starts = original  # type: ignore[assignment]


class Accumulator:
    """Frame-weighted sums of every metric for one method, and pooled contact counts."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.weights: dict[str, float] = {}
        self.counts: dict[str, dict[str, int]] = {}

    def add(self, key: str, value: float, weight: float) -> None:
        self.sums[key] = self.sums.get(key, 0.0) + value * weight
        self.weights[key] = self.weights.get(key, 0.0) + weight

    def count(self, prefix: str, source: np.ndarray, result: np.ndarray) -> None:
        """Pool the contacts of one clip: ``source``, ``result`` boolean (T, pairs)."""
        c = self.counts.setdefault(prefix, {"tp": 0, "n_src": 0, "n_dst": 0})
        c["tp"] += int(np.count_nonzero(source & result))
        c["n_src"] += int(np.count_nonzero(source))
        c["n_dst"] += int(np.count_nonzero(result))

    def result(self) -> dict[str, float]:
        out = {k: self.sums[k] / self.weights[k] for k in self.sums}
        for prefix, c in self.counts.items():
            p = c["tp"] / c["n_dst"] if c["n_dst"] else 1.0
            r = c["tp"] / c["n_src"] if c["n_src"] else 1.0
            out[f"{prefix}_precision"], out[f"{prefix}_recall"] = p, r
            out[f"{prefix}_f1"] = 2 * p * r / (p + r) if p + r else 0.0
        return out


def pose_metrics(
    acc: Accumulator, src: HandModel, dst: HandModel, L_src: np.ndarray, L_dst: np.ndarray
) -> None:
    """S_palm, S_finger, skin contacts, keypoint error and violations of one clip (same frames, same side)."""
    if src.side != dst.side:
        raise ValueError("the evaluation compares hands of the same side")
    T = len(L_src)
    G_a, p_a = src.fk(L_src)
    G_b, p_b = dst.fk(L_dst)
    DF_a, DP_a = gasm.asm(G_a, p_a, src.M)
    DF_b, DP_b = gasm.asm(G_b, p_b, dst.M)
    code, off = gmetrics.s_finger(DF_a, DF_b)
    acc.add("s_finger_code", code, T)
    acc.add("s_finger_offdiag", off, T)
    acc.add("s_palm", gmetrics.s_palm(DP_a, DP_b), T)
    acc.add("violation_rate", gmetrics.violation_rate(gtbs.tbs_from_local(L_dst, dst.R, dst.M)), T)
    sk_a, sk_b = skin_distances(gcontact.pair_distances(p_a)), skin_distances(gcontact.pair_distances(p_b))
    in_a, in_b = sk_a < SKIN_CONTACT_THRESHOLD, sk_b < SKIN_CONTACT_THRESHOLD
    acc.count("skin", in_a, in_b)
    if in_a.any():
        acc.add("skin_distance_error", float(np.abs(sk_b - sk_a)[in_a].mean()), float(in_a.sum()))
    k_a = p_a[:, 1:] @ canonical_frame(src.rest_pos, src.side) / src.sigma  # (T, 20, 3)
    k_b = p_b[:, 1:] @ canonical_frame(dst.rest_pos, dst.side) / dst.sigma
    acc.add("keypoint_error", float(np.linalg.norm(k_a - k_b, axis=-1).mean()), T)


def score(
    acc: Accumulator,
    src: mdata.Rig,
    dst: mdata.Rig,
    L_src: np.ndarray,
    L_dst: np.ndarray,
    kind: str,
    truth_L: np.ndarray | None,
) -> None:
    """Add one retargeted generated clip's metrics (all at the same frames)."""
    pose_metrics(acc, src.model, dst.model, L_src, L_dst)
    T = len(L_src)
    _, p_a = src.model.fk(L_src)
    _, p_b = dst.model.fk(L_dst)
    sb = dst.model.sigma
    if kind != "contact":  # copy-paired clips: the ground truth is the copied local rotations (§7.2)
        _, p_gt = dst.model.fk(copy_retarget(L_src))
        acc.add("mse_copy_paired", gmetrics.mse_positions(p_b / sb, p_gt / sb), T)
    else:
        s_set, d_set = gcontact.contact_set(p_a), gcontact.contact_set(p_b)
        acc.count("contact", s_set, d_set)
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
    Q_src: np.ndarray  # (T, 5, 3, 3, 3) source TBS rotations (TBS Copy's, on the target)
    d_src: np.ndarray  # (T, 115) source contact distances
    asm_src: np.ndarray  # (T, 1740) float64 source ASM
    L_asrn: np.ndarray  # the network alone: L_B (T, 21, 3, 3) ...
    Q_asrn: np.ndarray  # ... and its TBS rotations (T, 5, 3, 3, 3)

    @property
    def L_direction(self) -> np.ndarray:
        """Direction copy's L_B (T, 21, 3, 3)."""
        return direction_copy(self.L5, self.src.model, self.dst.model)


def decoded(p: Pair, d: Decode, Q: np.ndarray | None = None, tally: StartTally | None = None) -> np.ndarray:
    """Mode ``asrn``'s decode-side steps with switches ``d`` from the TBS rotations ``Q`` (default: the
    network's) -> L_B, built as ``service.retarget.pipeline._HandPair.to_constrain`` builds them: with
    ``semantic_refinement`` the source's ASM and TBS Copy and direction copy as other starts."""
    Q = p.Q_asrn if Q is None else Q
    dst = p.dst.model
    starts = (p.Q_src, gtbs.tbs_from_local(p.L_direction, dst.R, dst.M)) if d.semantic else ()
    hand = grefine.HandToConstrain(Q, dst, p.Q_src, p.d_src, p.asm_src if d.semantic else None, starts)
    with tally_starts(tally):
        (Qc,) = grefine.constrain_hands(
            [hand],
            fps=5.0,
            clamp=d.clamp,
            contacts=grefine.ContactRefinement() if d.contacts else None,
            semantics=SemanticRefinement() if d.semantic else None,
        )
    return gtbs.local_from_tbs(Qc, dst.R, dst.M)


PAST_90, WITHIN_90 = "a long-finger bend past 90°", "every bend within 90°"


def flexion_labels(Q_src: np.ndarray) -> list[str]:
    """Per frame of the source's TBS rotations (T, 5, 3, 3, 3): whether a long finger flexes past 90° (the
    shipped model's training data never did)."""
    bend = gmetrics.limit_angles(Q_src, gmetrics.ANATOMICAL_LIMITS)[:, :4, :, 1]
    return [PAST_90 if b else WITHIN_90 for b in (bend > np.pi / 2).any(axis=(1, 2))]


def method_outputs(pair: Pair, tally: StartTally | None = None) -> dict[str, np.ndarray]:
    """Every :data:`METHODS` row's L_B (T, 21, 3, 3) for one pair; the default decode's starts into
    ``tally``."""
    p, step = pair, motion.FPS // 5
    out = {
        COPY: copy_retarget(p.L5),
        TBS: tbs_copy(p.L5, p.src.model, p.dst.model),
        DIRECTION: p.L_direction,
        TBS_CONTACTS: decoded(p, Decode(semantic=False), Q=p.Q_src),
    }
    if tally is not None:
        tally.labels = flexion_labels(p.Q_src)
    for name, d in DECODES.items():
        out[name] = decoded(p, d, tally=tally if name == SERVICE_DEFAULT else None)
    out[NETWORK_30] = asrn_local(p.model, p.asm30, p.dst)[0][::step]
    return out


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
        accs.setdefault(SOURCE, Accumulator()).add(
            "violation_rate", gmetrics.violation_rate(pair.Q_src), len(L5)
        )
    return {m: a.result() for m, a in accs.items()}


def evaluate(cfg: EvalConfig, threads: int = 2) -> dict[str, Any]:
    model = AsrnModel(cfg.model, intra_op_threads=threads)
    proc = mdata.procedural_rigs(cfg.split, cfg.n_test_rigs)
    real = mdata.real_rigs(mdata.REAL_TEST) if cfg.real_rigs and cfg.split == "test" else []
    rigs = proc + real
    per_rig, on_rig = build_motions(cfg, rigs)
    n = len(proc)
    proc_targets = procedural_targets(cfg, n)
    targets_real = real_targets(n, len(rigs)) if real else {}
    tables, starts = {}, {}
    for name, targets in (("procedural", proc_targets), ("real", targets_real)):
        if not targets:
            continue
        tally = StartTally()
        tables[name] = run_pairs(
            model, rigs, per_rig, on_rig, targets, lambda pair, t=tally: method_outputs(pair, t)
        )
        starts[name] = tally.result()
    manifest = json.loads(Path(cfg.model).with_name("manifest.json").read_text())
    return {
        "config": asdict(cfg),
        "pairs": {
            "procedural": sum(map(len, proc_targets.values())),
            "real": sum(map(len, targets_real.values())),
        },
        "rigs": [{"name": r.name, **r.meta} for r in rigs],
        "tables": tables,
        "starts": starts,
        "speed": speed(model, rigs[0], rigs[1]),
        "real_poses": real_poses(model, seen_poses(manifest)) if cfg.split == "test" else {},
        "model_sha256": model.sha256,
        "pictures": pictures(
            model, proc[:1] + real[:2] if len(real) >= 2 else proc[:3], Path(cfg.out).parent / "report"
        ),
    }


def speed(model: AsrnModel, src: mdata.Rig, dst: mdata.Rig, T: int = 600) -> dict[str, float]:
    """Frames/s of the network (1 and 2 threads), of network + decode + FK without the decode-side steps,
    and of the default decode-side steps, for one hand at T frames of 30 fps motion."""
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
        L_b, Q_b = asrn_local(model, a, dst)
        dst.model.fk(L_b)
    out["pipeline_fps_2thread"] = 3 * T / (time.perf_counter() - t)
    G_a, p_a = src.model.fk(L)
    Q_src = gtbs.tbs_from_local(L, src.model.R, src.model.M)
    dst_m = dst.model
    starts = (Q_src, gtbs.tbs_from_local(direction_copy(L, src.model, dst_m), dst_m.R, dst_m.M))
    hand = grefine.HandToConstrain(
        Q_b, dst_m, Q_src, gcontact.pair_distances(p_a), gasm.asm_features(G_a, p_a, src.model.M), starts
    )
    t = time.perf_counter()
    grefine.constrain_hands([hand], fps=float(motion.FPS), semantics=SemanticRefinement())
    out["default_decode_fps"] = T / (time.perf_counter() - t)
    out["frames"] = float(T)
    out["load_average_1min"] = os.getloadavg()[0]  # the machine is shared: other sessions' load
    return out


def short(rig: mdata.Rig) -> str:
    """A short label: ``quaternius`` for ``real-quaternius-superhero-male``, ``test-30000`` for procedural."""
    return rig.name.removeprefix("real-").split("-")[0] if rig.name.startswith("real-") else rig.name[5:]


GODOT = {"left": "godot-xr-hand/hand_l.gltf", "right": "godot-xr-hand/hand_r.gltf"}
REAL_POSE_TARGETS: dict[str, dict[str, str]] = {
    "Quaternius": dict.fromkeys(("left", "right"), "quaternius-superhero-male/Superhero_Male_FullBody.glb"),
    "Rocketbox": dict.fromkeys(("left", "right"), "rocketbox-male-adult-01/Male_Adult_01.assimp.glb"),
    "Ultraleap": {
        "left": "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Left.assimp.glb",
        "right": "ultraleap-lopoly-hand/LoPoly_Rigged_Hand_Right.assimp.glb",
    },
    "WebXR": {"left": "webxr-generic-hand/left.glb", "right": "webxr-generic-hand/right.glb"},
}
"""Target fixture rigs of the real-pose tables, per source side (a one-hand rig: the file of that side)."""


def seen_poses(manifest: dict[str, Any]) -> set[str]:
    """The godot-xr-hand pose names among the model's training or validation gestures (its manifest)."""
    data = manifest.get("data", {})
    names = {g for split in ("train", "val") for g in data.get(split, {}).get("gestures", [])}
    return {g.removeprefix("godot:") for g in names if g.startswith("godot:")}


def real_poses(model: AsrnModel, seen: set[str]) -> dict[str, Any]:
    """The godot-xr-hand fixture poses, held out (not in ``seen``) and seen, each side as one clip (a pose per
    frame, 30 fps) from the godot hand onto every :data:`REAL_POSE_TARGETS` rig through the service pipeline
    in process: pooled metrics per method (``tables``), per target (``by_target``) and the default decode's
    starts (``starts``, by pose)."""
    from service.retarget import Motion, retarget
    from service.retarget.landmarks import LAYOUTS, landmark_source
    from service.retarget.nodes import hand_local_rotations
    from service.retarget.rig import Rig, rig_from_record

    records: dict[str, Any] = {}

    def record(rel: str) -> Any:
        if rel not in records:
            records[rel] = register_rig((mdata.FIXTURES / "rigs" / rel).read_bytes(), Path(rel).name)
        return records[rel]

    def hand_local(rec: Any, side: str, rotations: dict[str, np.ndarray], frames: int) -> tuple[Any, Any]:
        rig = rec if isinstance(rec, Rig) else rig_from_record(rec)
        hand = rig.hands[side]
        index = rig.node_index
        L = hand_local_rotations(rig.tree, hand.nodes, {index[n]: q for n, q in rotations.items()}, frames)
        return hand.model, L

    poses = json.loads((mdata.FIXTURES / "motions" / "godot-xr-hand-poses" / "poses.json").read_text())[
        "poses"
    ]
    out: dict[str, Any] = {"seen": sorted(seen), "held_out": {}, "tables": {}, "by_target": {}, "starts": {}}
    rng = np.random.default_rng(21)  # the jitter figure's noise
    jitter: dict[str, list[Any]] = {"result": [], "source": [], "source_unfiltered": []}

    def mediapipe(hand: HandModel, L: np.ndarray) -> np.ndarray:
        """The hand posed by ``L (T, 21, 3, 3)`` as MediaPipe-21 landmarks (T, 21, 3), rig units."""
        points = np.zeros((len(L), 21, 3))
        points[:, LAYOUTS["mediapipe-21"]] = hand.fk(L)[1]
        return points

    for group in ("held_out", "seen"):
        accs: dict[str, Accumulator] = {}
        by_target: dict[str, dict[str, Accumulator]] = {}
        tally = StartTally()
        for side, rel in GODOT.items():
            names = [n for n in poses[side] if (n in seen) == (group == "seen")]
            out.setdefault(f"{group}_poses", {})[side] = names
            if not names:
                continue
            tracks: dict[str, list[Any]] = {}
            for name in names:
                for node, q in poses[side][name].items():
                    tracks.setdefault(node, []).append(q)
            lengths = {len(v) for v in tracks.values()}
            if lengths != {len(names)}:
                raise ValueError("every godot pose must list the same nodes")
            clip = Motion.parse(30.0, tracks)
            src = record(rel)
            src_model, L_src = hand_local(src, side, clip.rotations, clip.frames)
            Q_src = gtbs.tbs_from_local(L_src, src_model.R, src_model.M)
            accs.setdefault(SOURCE, Accumulator()).add(
                "violation_rate", gmetrics.violation_rate(Q_src), clip.frames * len(REAL_POSE_TARGETS)
            )
            methods: tuple[str, ...] = REAL_METHODS
            if group == "held_out":  # the same poses as tracked landmarks (the service's default filter)
                landmarks = landmark_source("mediapipe-21", side, clip.fps, mediapipe(src_model, L_src))
                methods += tuple(LANDMARK_METHODS)
                held = [record(files[side]) for files in REAL_POSE_TARGETS.values()]
                jitter["hand_mm"] = [1000 * src_model.sigma]  # wrist to middle knuckle (§4.2)
                for name, L_pose in zip(names, L_src, strict=True):
                    x = mediapipe(src_model, np.repeat(L_pose[None], JITTER_FRAMES, axis=0))
                    noisy = x + rng.normal(scale=JITTER_M, size=x.shape)
                    lm = landmark_source("mediapipe-21", side, 30.0, noisy)
                    raw = landmark_source("mediapipe-21", side, 30.0, noisy, smoothing=False)
                    jitter["source"].append([side, name, rms_step_deg(lm.motion.rotations)])
                    jitter["source_unfiltered"].append([side, name, rms_step_deg(raw.motion.rotations)])
                    for target, dst in zip(REAL_POSE_TARGETS, held, strict=True):
                        moved = retarget(lm.rig, dst, lm.motion, hands={side: side}, model=model, mode="asrn")
                        jitter["result"].append([side, name, target, rms_step_deg(moved.rotations)])
            for target, files in REAL_POSE_TARGETS.items():
                dst = record(files[side])
                for method in methods:
                    run = LANDMARK_METHODS.get(method, method)
                    if run in BASELINE_MODES:
                        kwargs: dict[str, Any] = {"mode": BASELINE_MODES[run]}
                    else:
                        kwargs = {"mode": "asrn", "model": model, **DECODES[run].options()}
                    tally.labels = names
                    if method in LANDMARK_METHODS:
                        result = retarget(landmarks.rig, dst, landmarks.motion, hands={side: side}, **kwargs)
                    else:
                        with tally_starts(tally if method == SERVICE_DEFAULT else None):
                            result = retarget(src, dst, clip, hands={side: side}, **kwargs)
                    dst_model, L_dst = hand_local(dst, side, result.rotations, clip.frames)
                    # (row, the source hand it is scored against, whether the pipeline's scores are that)
                    rows = [(method, src_model, L_src, method not in LANDMARK_METHODS)]
                    if method == LANDMARK_DEFAULT:
                        own = hand_local(landmarks.rig, side, landmarks.motion.rotations, clip.frames)
                        rows.append((LANDMARK_OWN, *own, True))
                    for row, hand, L_hand, pipeline in rows:
                        pose_metrics(accs.setdefault(row, Accumulator()), hand, dst_model, L_hand, L_dst)
                        acc = by_target.setdefault(target, {}).setdefault(row, Accumulator())
                        pose_metrics(acc, hand, dst_model, L_hand, L_dst)
                        if not pipeline:
                            continue
                        # the pipeline's own scores pose the same registered tree: they must agree
                        mine = Accumulator()
                        pose_metrics(mine, hand, dst_model, L_hand, L_dst)
                        theirs = result.scores[side]
                        for key in ("s_finger_offdiag", "s_palm"):
                            if abs(mine.result()[key] - theirs[key]) > 1e-6:
                                raise AssertionError(
                                    f"{row} onto {target}: {key} disagrees with the pipeline"
                                )
                        if abs(mine.result()["skin_f1"] - theirs["contact_f1"]) > 1e-9:
                            raise AssertionError(
                                f"{row} onto {target}: contact F1 disagrees with the pipeline"
                            )
        out["tables"][group] = {m: a.result() for m, a in accs.items()}
        out["by_target"][group] = {t: {m: a.result() for m, a in row.items()} for t, row in by_target.items()}
        out["starts"][group] = tally.result()
    out["jitter"] = jitter
    return out


def rms_step_deg(rotations: dict[str, np.ndarray]) -> float:
    """Root mean square over nodes and frames of each rotation's (T, 4) change from one frame to the next
    (degrees)."""
    steps = [
        2.0 * np.degrees(np.arccos(np.clip(abs(np.sum(q[1:] * q[:-1], -1)), 0, 1)))
        for q in rotations.values()
    ]
    return float(np.sqrt(np.mean(np.square(steps))))


def pictures(model: AsrnModel, rigs: list[mdata.Rig], out_dir: Path) -> list[str]:
    """Source vs targets for the same contact pose (pinch_tight, ok) on three rigs -> PNGs: TBS Copy, the
    network alone, the service's default decode and the IK truth."""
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
        G_src, p_src = src.model.fk(L_src)
        Q_src = gtbs.tbs_from_local(L_src, src.model.R, src.model.M)
        d_src = gcontact.pair_distances(p_src)
        asm_src = gasm.asm_features(G_src, p_src, src.model.M)
        panels: list[tuple[str, mdata.Rig, np.ndarray]] = [(f"source: {short(src)}", src, L_src)]
        for i, dst in enumerate(trio[1:], start=1):
            truth = gtbs.local_from_tbs(
                motion.euler_to_matrix(np.repeat(solved[gesture][i][None], 8, 0)), dst.model.R, dst.model.M
            )
            L_net, Q_net = asrn_local(model, asm, dst)
            pair = Pair(model, src, dst, L_src, asm, Q_src, d_src, asm_src, L_net, Q_net)
            panels += [
                (f"{short(dst)}: TBS Copy", dst, tbs_copy(L_src, src.model, dst.model)),
                (f"{short(dst)}: network alone", dst, L_net),
                (f"{short(dst)}: asrn (default)", dst, decoded(pair, Decode())),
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
    if v != v:  # NaN: not measured for this row
        return "—"
    if key.startswith("mse") or key == "violation_rate":
        return f"{v:.4f}"
    return f"{v:.3f}"


POSE_COLUMNS = [
    ("skin_f1", "contact F1 ↑"),
    ("skin_precision", "P"),
    ("skin_recall", "R"),
    ("skin_distance_error", "d_err (σ) ↓"),
    ("s_palm", "S_palm ↑"),
    ("s_finger_offdiag", "S_finger off-diag ↑"),
    ("keypoint_error", "keypoint err (σ) ↓"),
    ("violation_rate", "violations ↓"),
]
"""The columns every table has (module docstring: skin contacts at 0.25 σ, §7.1 scores, keypoints)."""
PROTOCOL_COLUMNS = [
    ("s_finger_code", "S_finger (code) ↑"),
    ("mse_copy_paired", "MSE copy-paired (σ²) ↓"),
    ("contact_f1", "F1 @ 0.05 σ ↑"),
    ("contact_precision", "P"),
    ("contact_recall", "R"),
    ("contact_distance_error", "dist. err (σ) ↓"),
    ("contact_truth_joint_error", "joint err vs IK truth (σ) ↓"),
]
"""The generated-motion protocol's own columns (§7.2 MSE; §11.4 joint-centre contacts, contact clips)."""

DEFINITIONS = [
    "Metric definitions (the project's own code, `models/evaluate.py`, after the independent referee's "
    "definitions; each hand in its own hand-size units σ, method-spec §4.2):",
    "",
    "* **contact F1 / P / R**: skin contacts (`service.geometry.skin_contact`, the service's scores): 19 "
    "pairs per hand (the 10 fingertip pairs, the thumb tip against each other finger's nearest phalanx, each "
    f"fingertip against the nearest palm anchor), in contact below {SKIN_CONTACT_THRESHOLD} σ; precision = "
    "share of the result's contacts the source has, recall = share of the source's contacts the result "
    "keeps, pooled over frames, pairs and clips;",
    "* **d_err**: mean |d_target − d_source| (σ) over the source's contacts;",
    "* **S_palm, S_finger off-diag**: §7.1, mean cosine of the ASM vectors, S_finger over the 380 "
    "off-diagonal pairs (1.0 = the same semantics);",
    "* **keypoint err**: mean distance (σ) between the source's and the target's 20 finger joints, each in "
    "its hand's canonical palm frame (§10.2);",
    "* **violations**: share of joints beyond the §6.3 limits with per-joint flexion maxima (MCP 100°, PIP "
    "115°, DIP 90°, thumb 90°; `service.geometry.metrics.ANATOMICAL_LIMITS`) by more than 5°, each joint "
    "judged in the Euler solution nearer the limits (a fist is a flexion, not a twist).",
]


def per_target_lines(by_target: dict[str, dict[str, Any]], methods: Sequence[str]) -> list[str]:
    """The per-target table of real-pose ``methods``: S_finger off-diag / contact F1 / keypoint err."""
    lines = [
        "",
        "Per target: S_finger off-diag / contact F1 / keypoint err (σ).",
        "",
        "| method | " + " | ".join(REAL_POSE_TARGETS) + " |",
        "|---|" + "---:|" * len(REAL_POSE_TARGETS),
    ]
    for m in methods:
        cells = (
            f"{r['s_finger_offdiag']:.3f} / {r['skin_f1']:.2f} / {r['keypoint_error']:.3f}"
            for r in (by_target[x][m] for x in REAL_POSE_TARGETS)
        )
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return lines


def table_lines(
    t: dict[str, dict[str, float]], methods: tuple[str, ...], columns: list[tuple[str, str]]
) -> list[str]:
    lines = ["| method | " + " | ".join(h for _, h in columns) + " |", "|---|" + "---:|" * len(columns)]
    for m in methods:
        if m in t:
            cells = (fmt(t[m].get(k, float("nan")), k) for k, _ in columns)
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return lines


def target_lines(t: dict[str, dict[str, float]], method: str) -> list[str]:
    """The issue's acceptance targets, PASS / FAIL (contact F1 at the §11.4 0.05 σ)."""
    base_f1 = max(t[COPY]["contact_f1"], t[TBS]["contact_f1"])
    a, tc = t[method], t[TBS]
    checks = [
        ("S_finger (off-diag) ≥ TBS Copy + 0.03", a["s_finger_offdiag"], tc["s_finger_offdiag"] + 0.03, True),
        ("contact F1 @ 0.05 σ ≥ best of Copy, TBS Copy + 0.10", a["contact_f1"], base_f1 + 0.10, True),
        ("anatomical violations ≤ TBS Copy", a["violation_rate"], tc["violation_rate"], False),
    ]
    out = []
    for name, got, bound, higher in checks:
        ok = got >= bound if higher else got <= bound
        out.append(f"* {'PASS' if ok else 'FAIL'} — {name}: {method} {got:.4f} vs bound {bound:.4f}")
    return out


def start_lines(starts: dict[str, dict[str, Any]], titles: dict[str, str]) -> list[str]:
    lines = [
        "| motion | key frames | "
        + " | ".join(f"{s} wins" for s in STARTS)
        + " | "
        + " | ".join(f"mean cost, {s}" for s in STARTS)
        + " | network within 10 % of the winner |",
        "|---|---:|" + "---:|" * (2 * len(STARTS) + 1),
    ]
    for key, title in titles.items():
        if key not in starts:
            continue
        st = starts[key]
        lines.append(
            f"| {title} | {st['keys']} | "
            + " | ".join(f"{100 * st['share'][s]:.0f} %" for s in STARTS)
            + " | "
            + " | ".join(f"{st['mean_cost'][s]:.1f}" for s in STARTS)
            + f" | {100 * st['network_within_10pct']:.0f} % |"
        )
        for label in (PAST_90, WITHIN_90):
            wins = st.get("by_label", {}).get(label)
            if wins and key in ("procedural", "real"):
                n = sum(wins)
                shares = " | ".join(f"{100 * w / n:.0f} %" for w in wins)
                lines.append(f"| … frames with {label} | {n} | {shares} |" + " |" * (len(STARTS) + 1))
    return lines


def pose_start_lines(by_label: dict[str, list[int]]) -> list[str]:
    """Per godot pose (left and right, every target): how often each start won."""
    lines = ["| pose | " + " | ".join(STARTS) + " |", "|---|" + "---:|" * len(STARTS)]
    for pose in sorted(by_label):
        lines.append(f"| {pose} | " + " | ".join(str(w) for w in by_label[pose]) + " |")
    return lines


def real_pose_sections(rp: dict[str, Any]) -> list[str]:
    seen = ", ".join(rp["seen"]) or "none"
    lines: list[str] = []
    for group, title in (("held_out", "held-out motions"), ("seen", "poses seen in training (not held out)")):
        t = rp["tables"].get(group)
        if not t:
            continue
        names = rp[f"{group}_poses"]
        n = sum(len(v) for v in names.values())
        lines += [
            "",
            f"## Real hand-authored poses, {title}",
            "",
            f"The godot-xr-hand fixture poses {'the model never saw' if group == 'held_out' else 'it saw'} "
            f"({n} pose instances: left {', '.join(names['left'])}; right {', '.join(names['right'])}), each "
            "side as one clip (a pose per frame, 30 fps) from the godot hand onto "
            + ", ".join(REAL_POSE_TARGETS)
            + " (same side; Ultraleap and WebXR by their file of that side), through `service.retarget."
            "retarget` in process with the registered fixture rigs. Poses in the model's training or "
            f"validation gestures (its manifest): {seen}. The godot hand and the WebXR hand are training "
            "rigs (their right hands), the other targets are not; the decode's settings were chosen on all "
            "of these poses (Notes).",
            "",
            *table_lines(t, (*REAL_METHODS, SOURCE), POSE_COLUMNS),
            *per_target_lines(rp["by_target"][group], REAL_METHODS),
        ]
    return lines


def landmark_lines(rp: dict[str, Any]) -> list[str]:
    """The held-out godot poses as tracked landmarks beside the same poses as rotations, the issue's bounds,
    and the jitter figure (nothing when ``rp`` has no landmark rows)."""
    t, bt, jitter = rp["tables"].get("held_out", {}), rp["by_target"].get("held_out", {}), rp.get("jitter")
    if LANDMARK_DEFAULT not in t or not jitter:
        return []
    rows = (*(m for pair in LANDMARK_METHODS.items() for m in pair[::-1]), LANDMARK_OWN)
    lines = [
        "",
        "## Tracked landmarks as the source",
        "",
        "The held-out poses of the first table (the same clips, targets and metrics, scored against the "
        "godot hand posed by its rotations) sent as tracked landmarks instead: each frame's 21 MediaPipe "
        "landmarks are the godot hand's joint positions by its FK (`mediapipe-21`, "
        "`service.retarget.landmarks.LAYOUTS`), made into a source rig and motion by "
        "`service.retarget.landmarks.landmark_source` as `source_landmarks` on POST /v1/retarget does (its "
        "jitter filter on, the default; docs/geometry.md), then retargeted by `service.retarget.retarget`. "
        'The rows without "landmark source" are the rotation-source rows of that table; the landmark rows '
        "are scored against the same godot hand, except the last, scored against the synthetic source hand "
        "posed by its motion (what the service's own `scores` report for a landmark request).",
        "",
        *table_lines(t, rows, POSE_COLUMNS),
        *per_target_lines(bt, rows),
    ]
    tbs = (t[LANDMARK_TBS]["s_finger_offdiag"], t[TBS]["s_finger_offdiag"])
    lines += [
        "",
        "Direction copy needs only the bones' directions, which the landmarks carry. TBS Copy reads each "
        "joint's twist, bend and splay about the source hand's axes, which for landmarks are the synthetic "
        "hand's (from the landmarks' geometry), not the godot rig's registered ones: S_finger off-diag "
        f"{tbs[0]:.3f} from landmarks against {tbs[1]:.3f} from rotations; on these poses the default decode "
        "mostly starts from TBS Copy (the start table below). The issue's bounds, the default mode from "
        "landmarks against the same poses as rotations (`tests/api/test_landmarks.py` checks them with the "
        "service's scores on all 12 left poses, the seen ones included, each held 4 frames, onto "
        "Quaternius):",
        "",
    ]
    b = t[SERVICE_DEFAULT]
    for row, against in ((LANDMARK_DEFAULT, "the godot hand"), (LANDMARK_OWN, "its synthetic source")):
        for key, name, bound in (
            ("skin_f1", "contact F1", 0.05),
            ("s_finger_offdiag", "S_finger off-diag", 0.01),
        ):
            a, verdict = t[row][key], "PASS" if t[row][key] >= b[key] - bound else "FAIL"
            lines.append(
                f"* {verdict} — {name} ≥ the rotation source's − {bound:.2f}, scored against {against}: "
                f"{a:.4f} vs {b[key]:.4f}"
            )

    def rms(rows: list[list[Any]]) -> float:
        return float(np.sqrt(np.mean(np.square([r[-1] for r in rows]))))

    def worst(rows: list[list[Any]]) -> str:
        w = max(rows, key=lambda r: r[-1])
        return f"{w[-1]:.2f}°, {w[0]} {w[1]}" + (f" onto {w[2]}" if len(w) > 3 else "")

    res, src = jitter["result"], jitter["source"]
    beyond = sum(r[-1] >= 2.0 for r in res)
    within = "every clip within it" if not beyond else f"{beyond} of the {len(res)} clips beyond it"
    per_target = ", ".join(
        f"{x} {rms([r for r in res if r[2] == x]):.2f}° (worst {max(r[-1] for r in res if r[2] == x):.2f}°)"
        for x in REAL_POSE_TARGETS
    )
    lines += [
        "",
        f"**Jitter.** Each held-out pose ({len(src)}, left and right) held {JITTER_FRAMES / 30:.0f} s at 30 "
        f"fps as MediaPipe landmarks with Gaussian noise of {1000 * JITTER_M:.0f} mm (standard deviation) on "
        f"every coordinate of every landmark (the godot hand is {jitter['hand_mm'][0]:.1f} mm from the wrist "
        "to the middle knuckle), retargeted in the default mode onto each target: the result's finger "
        f"rotations change by {rms(res):.2f}° RMS from frame to frame over all {len(res)} clips (worst "
        f"{worst(res)}); the issue's bound is 2° ({within}). "
        f"By target: {per_target}. The synthetic source's own rotations: {rms(src):.2f}° RMS with the filter "
        f'(worst {worst(src)}), {rms(jitter["source_unfiltered"]):.1f}° without (`"smoothing": false`). '
        "`tests/retarget/test_landmarks.py` checks the bound on four left poses onto Quaternius, each with "
        "its own noise.",
    ]
    return lines


def report(result: dict[str, Any], manifest: dict[str, Any]) -> str:
    cfg, pairs = result["config"], result["pairs"]
    proc = [r for r in result["rigs"] if r.get("style") != "real"]
    real = [r for r in result["rigs"] if r.get("style") == "real"]
    styles = ", ".join(sorted({str(r.get("style")) for r in proc}))
    rp = result.get("real_poses") or {}
    lines = [
        "# ASRN evaluation report",
        "",
        "Generated by `make evaluate` (`python -m models.evaluate`) from the committed `models/asrn.onnx` "
        f"(sha256 `{result['model_sha256'][:16]}…`). Do not edit by hand.",
        "",
        *PREDATES,
        "",
        "## How the rows decode",
        "",
        "`copy`, `TBS Copy`, `direction copy`: the service's baseline modes. `asrn (default)`: mode `asrn` "
        "as the service runs it — the network, then at the key frames the best of the network, TBS Copy and "
        "direction copy as the start (by the ASM cost), the semantic pass, the contact pass, all inside the "
        "§6.3 limits widened to the source's own angles (docs/api.md). The other `asrn` rows turn one switch "
        'off: `"semantic_refinement": false` (no choice of start, no semantic pass: the faster setting), '
        '`"anatomical_clamp": false`, `"keep_contacts": false`; the network alone has all three off.',
        "",
        *DEFINITIONS,
    ]
    if rp:
        lines += real_pose_sections(rp)
        lines += landmark_lines(rp)
    titles = {
        "procedural": "generated, held-out procedural rigs",
        "real": "generated, held-out real rigs as targets",
    }
    if rp:
        titles |= {"real_held_out": "godot poses, held out", "real_seen": "godot poses, seen"}
    starts = dict(result.get("starts", {}))
    for group, st in (rp.get("starts") or {}).items():
        starts[f"real_{group}"] = st
    lines += [
        "",
        "## Which start the default decode takes",
        "",
        "At each key frame `service.geometry.refine.best_starts` takes whichever candidate (the network's "
        "output, TBS Copy, direction copy; before the clamp) has the lowest ASM cost (Σ ‖û_B − û_A‖² over "
        "the 380 finger and 180 palm vectors, the semantic pass's objective; 2 (1 − cos) per vector).",
        "",
        *start_lines(starts, titles),
    ]
    if rp and rp["starts"].get("held_out", {}).get("by_label"):
        lines += [
            "",
            "By held-out godot pose (key frames won, left and right, all targets):",
            "",
            *pose_start_lines(rp["starts"]["held_out"]["by_label"]),
        ]
    lines += ["", *start_notes(result)]
    lines += [
        "",
        "## Generated motion: setup",
        "",
        f"* Held-out procedural rigs: {len(proc)} right hands from the *test* seed range (disjoint from the "
        f"training and validation rigs; styles {styles}), each a source for {cfg['targets_per_source']} "
        f"other test rigs: {pairs['procedural']} ordered pairs.",
        "* Held-out real rigs (fixtures registered by `service.rigs.register`, right hands, never used in "
        "training or model selection): " + ", ".join(r["name"] for r in real) + ". Each is the target of 4 "
        f"procedural test sources and of the other real test rigs: {pairs['real']} ordered pairs.",
        f"* Motions (seed {cfg['seed']}), from `models.motion` as of this report (flexion up to MCP 100°, "
        f"PIP 110°, DIP 90°, tight fists): per source rig one random, one synergy and one gesture clip of "
        f"{cfg['clip_seconds']:.0f} s, plus {cfg['n_plans']} contact plans (pinches, OK, tripod, key pinch, "
        "tips to palm) solved by IK on every rig; all scored at 5 fps. The contact and keypoint columns pool "
        "every clip; the second table's joint-centre contacts (§11.4: 0.05 σ over the 115 contact distances "
        "of `service.geometry.contact`) and IK-truth error are on the contact clips, the MSE (§7.2, against "
        "the copied local rotations, target σ²) on the others.",
    ]
    for name, title in (
        ("procedural", "held-out procedural rigs"),
        ("real", "held-out real rigs as targets"),
    ):
        if name not in result["tables"]:
            continue
        t = result["tables"][name]
        lines += [
            "",
            f"## Generated motion, {title}",
            "",
            *table_lines(t, (*METHODS, SOURCE), POSE_COLUMNS),
            "",
            *table_lines(t, METHODS, PROTOCOL_COLUMNS),
            "",
            "The issue's targets for the network alone, the faster setting and the default:",
            "",
            *target_lines(t, NETWORK),
            *target_lines(t, FAST),
            *target_lines(t, SERVICE_DEFAULT),
        ]
    s = result["speed"]
    lines += [
        "",
        "## Speed",
        "",
        f"T = {int(s['frames'])} frames of 30 fps motion, one hand, this 2-core CPU: network "
        f"{s['network_fps_1thread']:.0f} frames/s on 1 thread, {s['network_fps_2thread']:.0f} frames/s on 2 "
        f"threads; ASM + network + 6D decode + §2.7 + FK {s['pipeline_fps_2thread']:.0f} frames/s; the "
        f"default decode-side steps (start, semantic and contact passes) {s['default_decode_fps']:.0f} "
        "frames/s on top. Copy and TBS Copy are pure numpy. Measured while other sessions loaded the machine "
        f"(1-minute load average {s.get('load_average_1min', float('nan')):.1f}), so thread scaling is not "
        "representative; docs/performance.md has the service's own benchmarks.",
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
        "2-core CPU, data generation included. `make train` now runs the training code described in "
        "models/README.md (no flexion wall), not the code that produced this model.",
        "",
        "## Pictures",
        "",
    ]
    lines += [f"![{Path(p).stem}]({p})" for p in result["pictures"]]
    lines += ["", "## Notes", "", *NOTES, ""]
    return "\n".join(lines)


PREDATES = [
    "**The shipped model predates the training code's flexion fix** (models/README.md, \"Since the shipped "
    'run"): it was trained on generated motion with every bend capped at 90°, an anatomical loss that read '
    "a bend past 90° as a twist, and 4 godot poses (OK, Pinch Flat, Pistol, Straight; the 7 curled ones "
    "were dropped). The metrics here already use the fixed definitions (nearest Euler solution, per-joint "
    "flexion maxima), and the generated test motion reaches MCP 100°, PIP 110°, DIP 90°, which this "
    "model's training data never did. Godot poses: held out pose by pose — the tables below score only the "
    "poses this model's manifest does not list, and the next `make train` uses "
    "`models.data.GODOT_TRAIN_POSES` (Grip, OK, Pinch Flat, Pistol, Ring, Straight), leaving Default pose, "
    "Middle, Peace, Pinch Tight, Sign_Point and Thumb held out.",
]


def start_notes(result: dict[str, Any]) -> list[str]:
    """The reading of the start table: its figures from ``result``, the explanation about the committed
    model."""
    st = result.get("starts", {})
    rp = (result.get("real_poses") or {}).get("starts", {})
    if "procedural" not in st or "held_out" not in rp:
        return []

    def share(d: dict[str, Any], label: str | None = None) -> str:
        if label is None:
            return f"{100 * d['share']['network']:.0f} %"
        wins = d["by_label"].get(label, [0, 0, 0])
        return f"{100 * wins[0] / max(sum(wins), 1):.0f} %"

    proc, real, held, seen = st["procedural"], st.get("real", st["procedural"]), rp["held_out"], rp["seen"]
    won = {pose: w for pose, w in held["by_label"].items() if w[0]}
    cost = held["mean_cost"]
    return [
        "**The network is the best start on generated motion, not on the real curled poses.** On generated "
        f"motion it is the start at {share(proc)} of the key frames on the procedural rigs and {share(real)} "
        f"on the real ones ({share(proc, PAST_90)} of the procedural key frames where a long finger flexes "
        f"past 90°, {share(proc, WITHIN_90)} of the others), and at {share(seen)} on the four godot poses it "
        f"was trained on. On the held-out godot poses it wins {share(held)} "
        f"({sum(w[0] for w in won.values())} of {held['keys']} key frames, on "
        + ", ".join(sorted(won))
        + "): on every curled pose another start lies nearer the source's ASM, mostly TBS Copy, and over the "
        f"held-out key frames the network's mean cost is {cost['network'] / cost['TBS Copy']:.1f}× TBS "
        f"Copy's ({cost['network']:.1f} against {cost['TBS Copy']:.1f}). The network alone scores below TBS "
        "Copy on "
        "these poses (S_finger and S_palm, table above). Why: the shipped model was trained on motion with "
        "every bend capped at 90°, with a loss that read flexion past 90° as twist, and without the curled "
        "godot poses (dropped for that apparent twist); the held-out curled poses flex MCPs up to 106° and "
        "DIPs to 113–120°, about axes up to about 15° off the godot rig's registered hinge axes, unlike any "
        "training frame. "
        "So on real fists the default decode owes its result to the choice of start and the semantic pass "
        "(TBS Copy, refined), not to the network. The training code no longer has the flexion wall "
        "(models/README.md); whether a model trained with it wins these frames is untested until the next "
        "`make train`.",
    ]


NOTES = [
    "* **Copy's MSE is 0 by construction** (its output *is* the copy-paired ground truth), exactly the "
    "paper's MX2MX bias (§7.2, §11.3.6); the column is reported, not optimised for.",
    "* The contact clips' semantic truth is the IK solution of the same plan on the target rig (§11.3.4); "
    "the training rigs had their own plans and IK solutions; the test rigs and plans were never seen.",
    "* **Anatomical violations.** TBS Copy of in-range source poses is in range by construction; the service "
    "keeps every decode inside the §6.3 plausible limits (flexion up to 90°), widened per frame and joint "
    "to wherever the source joint goes, so it never has more violations than the pose it copies. The "
    "network alone leaves some (its rows; λ_ana = 0.1, code-faithful, §6.3).",
    "* **The generated test motion moved.** The generators now reach the anatomical flexion maxima, so these "
    "tables are not comparable digit for digit with reports before the flexion fix (which capped every "
    "bend at 90° in the test motion too).",
    "* **Violations on the godot poses measure the source.** Their joints bend about axes tilted from the "
    "godot rig's registered hinge axes, and near and past 90° of flexion Euler XYZ turns a small tilt into "
    "large twist and splay that cancel; so most of the source's own joints exceed the §6.3 limits (the "
    "`source` row), TBS Copy copies that, and the decodes stay at or under it (the limits are widened to "
    'the source\'s own angles). The default reads higher than `"semantic_refinement": false` because it '
    "mostly starts from TBS Copy there.",
    "* **The contact pass and S_finger.** On the generated motion the contact pass (which pulls every source "
    "pair nearer than 0.6 σ to its distance, fingertips to the palm included) raises contact F1 and lowers "
    'S_finger (off-diag) below the network alone\'s (compare `"keep_contacts": false`); on the godot '
    "poses it costs nothing. Its reach and iterations were chosen on the godot poses (below) before this "
    "test motion reached deep fists; whether the fists are what costs S_finger here is not measured.",
    "* **Held out from training, not from the decode's design.** The default decode's settings (the choice "
    "of start, 3 semantic iterations, the contact pass's 0.6 σ reach and 32 iterations) were chosen "
    "against the independent referee's public run, which scores all 23 godot poses (commit 625bdaa). The "
    "godot tables hold those poses out of the network's training and model selection only.",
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
    ap.add_argument(
        "--render_only", action="store_true", help="rewrite the report from its report/metrics.json, no run"
    )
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
    out = Path(cfg.out)
    metrics_path = out.parent / "report" / "metrics.json"
    manifest_path = Path(cfg.model).with_name("manifest.json")
    manifest = json.loads(manifest_path.read_text())
    if args.render_only:
        out.write_text(report(json.loads(metrics_path.read_text()), manifest))
        print(f"rewrote {out} from {metrics_path}")
        return
    t0 = time.time()
    result = evaluate(cfg, threads=args.threads)
    result["seconds"] = time.time() - t0
    metrics_path.parent.mkdir(parents=True, exist_ok=True)
    metrics_path.write_text(json.dumps(result, indent=2) + "\n")
    out.write_text(report(result, manifest))
    if cfg.split == "test" and out.resolve() == manifest_path.with_name("REPORT.md").resolve():
        # headline test metrics into the shipped model's manifest (the sha256 covers the ONNX file only)
        keys = ("s_palm", "s_finger_offdiag", "skin_f1", "keypoint_error", "contact_f1", "violation_rate")
        rows = (COPY, TBS, DIRECTION, NETWORK, FAST, SERVICE_DEFAULT)
        tables = {**result["tables"]}
        if result.get("real_poses"):
            tables["godot_poses_held_out"] = result["real_poses"]["tables"]["held_out"]
        manifest.setdefault("metrics", {})["test"] = {
            split: {m: {k: round(t[m][k], 4) for k in keys if k in t[m]} for m in rows if m in t}
            for split, t in tables.items()
        }
        manifest["metrics"]["test_report"] = "REPORT.md"
        manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    print(json.dumps(result["tables"], indent=2))
    print(f"wrote {out} in {result['seconds']:.0f} s")


if __name__ == "__main__":
    main()
