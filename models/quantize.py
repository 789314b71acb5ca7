"""Quantisation and graph-rewrite study of the shipped ASRN (issue 7), the numbers of models/QUANTIZATION.md.

Usage::

    python -m models.quantize                      # build every variant, time it, score it -> stdout + JSON
    python -m models.quantize --no-eval            # speed and max |Δ| only (no S_finger run)
    python -m models.quantize --variants tm-dyn-int8-pc static-int8-qdq-pc   # a subset (fp32 always)
    python -m models.quantize --variants static-int8-qdq-pc --build-only     # just write the file

Never touches ``models/asrn.onnx`` or its manifest: every variant is written to ``--out-dir`` (default
``models/runs/quant/<variant>/asrn.onnx``, git-ignored) with a copy of the manifest whose ``sha256``,
``bytes`` and ``file`` are the variant's (plus ``derived_from``), so
:class:`service.inference.model.AsrnModel` loads it unchanged. Variants:

* ``fp32``: the shipped file, the service's session settings (1 intra-op thread, sequential, arena off,
  default graph optimisation = ORT_ENABLE_ALL);
* ``fp32 · <option>``: the same file with one session option changed (graph optimisation level, memory
  arena, 2 intra-op threads with and without the pool's spin-wait);
* ``dyn-int8[-pc|-u8w]``: ``onnxruntime.quantization.quantize_dynamic`` of the Conv graph (QOperator:
  DynamicQuantizeLinear + ConvInteger), per-tensor or per-channel int8 weights, or uint8 weights;
* ``static-int8-qdq[-pc]`` / ``static-int8-qop``: ``quantize_static`` (QDQ, which ORT fuses into QLinearConv;
  or QOperator QLinearConv), uint8 activations / int8 weights, MinMax calibration on ASM of the *training*
  split (8 procedural train rigs × 3 generated clips, 5 and 30 fps) — never validation or test data;
* ``fp16``: ``onnxruntime.transformers.float16.convert_float_to_float16`` (float32 I/O kept);
* ``tm-fp32``: the same network rewritten time-major (:class:`TimeMajorASRN`): each block's k = 3 conv and
  1×1 skip become one MatMul over the taps plus shifted adds, and the static code is added once per clip
  instead of being concatenated to every frame (exact, max |Δ| ≈ 1e-6: the shifts reproduce the zero
  padding at the clip ends). Same inputs, outputs and weights;
* ``tm-dyn-int8[-pc]`` / ``tm-static-int8-qdq-pc``: the quantisers applied to ``tm-fp32``'s MatMuls (ORT
  fuses them into DynamicQuantizeMatMul / MatMulIntegerToFloat, resp. QLinearMatMul).

Speed: bare forward, inputs exactly as ``bench/suite.py`` row 1 (``asm (2, 1740, T)``, ``static (2, 243)``
of the Quaternius superhero → Rocketbox male clip); every repeat times each variant once, in a rotating order,
so all variants share the machine's load; the cell is the median. Multi-threaded sessions are timed in their
own group (with fp32 again as that group's reference), because their spinning thread pool slows whichever
session runs next. Accuracy: max |Δ| of ``rot6d`` against fp32 on real inputs (the bench clip at T ≤ 300 and
the ``real`` case of ``reference_io.npz``), and the "ASRN" row of ``python -m models.evaluate --split val``
(:func:`s_finger_val`: 12 procedural validation rigs, S_finger off-diagonal), every model in one process.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import onnx
import onnxruntime as ort
import torch
from torch import nn
from torch.nn import functional as F

from models.export import export_onnx
from models.net import NetConfig, ResBlock, StaticEncoder, TBSRecon
from service.inference.model import file_sha256

MODELS_DIR = Path(__file__).resolve().parent
ROOT = MODELS_DIR.parent
SHIPPED = MODELS_DIR / "asrn.onnx"
OUT_DIR = MODELS_DIR / "runs" / "quant"


# -- the time-major rewrite --------------------------------------------------------------------------------
def _shift_later(y: torch.Tensor) -> torch.Tensor:
    """(B, T, C): out[t] = y[t − 1], out[0] = 0 (the k = 0 tap of a padded conv)."""
    return F.pad(y[:, :-1], (0, 0, 1, 0))


def _shift_earlier(y: torch.Tensor) -> torch.Tensor:
    """(B, T, C): out[t] = y[t + 1], out[T − 1] = 0 (the k = 2 tap)."""
    return F.pad(y[:, 1:], (0, 0, 0, 1))


class TimeMajorBlock(nn.Module):
    """One :class:`models.net.ResBlock` on (B, T, C): x-taps as one Linear, static part as one per clip."""

    def __init__(self, conv1: nn.Conv1d, conv2: nn.Conv1d, skip: nn.Conv1d, c_x: int, slope: float) -> None:
        super().__init__()
        w1, w2, ws = conv1.weight.detach(), conv2.weight.detach(), skip.weight.detach()  # (O, I, k)
        assert conv1.bias is not None and conv2.bias is not None and skip.bias is not None
        c_out = w1.shape[0]
        taps_x = [w1[:, :c_x, 0], w1[:, :c_x, 1], w1[:, :c_x, 2], ws[:, :c_x, 0]]  # 4 × (O, c_x)
        taps_e = [w1[:, c_x:, 0], w1[:, c_x:, 1], w1[:, c_x:, 2], ws[:, c_x:, 0]]
        zero = torch.zeros(c_out)
        self.x = nn.Linear(c_x, 4 * c_out, bias=False)
        self.e = nn.Linear(w1.shape[1] - c_x, 4 * c_out)
        self.c2 = nn.Linear(c_out, 3 * c_out)
        with torch.no_grad():
            self.x.weight.copy_(torch.cat(taps_x, 0))
            self.e.weight.copy_(torch.cat(taps_e, 0))
            self.e.bias.copy_(torch.cat([zero, conv1.bias.detach(), zero, skip.bias.detach()]))
            self.c2.weight.copy_(torch.cat([w2[:, :, 0], w2[:, :, 1], w2[:, :, 2]], 0))
            self.c2.bias.copy_(torch.cat([zero, conv2.bias.detach(), zero]))
        self.act = nn.LeakyReLU(slope)

    def forward(self, x: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
        y0, y1, y2, ys = (self.x(x) + self.e(e)[:, None, :]).chunk(4, dim=-1)  # (B, T, O) each
        h = self.act(_shift_later(y0) + y1 + _shift_earlier(y2))
        z0, z1, z2 = self.c2(h).chunk(3, dim=-1)
        h = self.act(_shift_later(z0) + z1 + _shift_earlier(z2))
        out: torch.Tensor = self.act(h + ys)
        return out


class TimeMajorASRN(nn.Module):
    """:class:`models.net.TBSRecon` with the same I/O, computed on (B, T, C) with MatMuls (exact rewrite)."""

    def __init__(self, net: TBSRecon) -> None:
        super().__init__()
        cfg = net.cfg
        self.encoders = nn.ModuleList()
        for enc in net.static_encoders:
            assert isinstance(enc, StaticEncoder)
            fc1 = nn.Linear(cfg.c_static, cfg.static_hidden)
            fc2 = nn.Linear(cfg.static_hidden, cfg.static_hidden)
            with torch.no_grad():
                for lin, conv in ((fc1, enc.fc1), (fc2, enc.fc2)):
                    lin.weight.copy_(conv.weight[:, :, 0])
                    assert conv.bias is not None
                    lin.bias.copy_(conv.bias)
            self.encoders.append(nn.Sequential(fc1, nn.LeakyReLU(cfg.slope), fc2, nn.LeakyReLU(cfg.slope)))
        widths_in = [cfg.c_in] + [cfg.hidden] * (cfg.n_blocks - 1)
        self.blocks = nn.ModuleList(
            TimeMajorBlock(b.conv1, b.conv2, b.skip, c, cfg.slope)
            for b, c in zip(cast(list[ResBlock], list(net.blocks)), widths_in, strict=True)
        )

    def forward(self, asm: torch.Tensor, static: torch.Tensor) -> torch.Tensor:
        x = asm.transpose(1, 2)  # (B, T, C_in)
        for encode, block in zip(self.encoders, self.blocks, strict=True):
            x = block(x, encode(static))
        return x.transpose(1, 2)  # (B, 90, T)


def net_from_onnx(path: Path) -> TBSRecon:
    """TBSRecon with the ONNX file's initializers (names match the PyTorch state dict, as exported)."""
    proto = onnx.load(str(path))
    by_name = {i.name: onnx.numpy_helper.to_array(i) for i in proto.graph.initializer}
    net = TBSRecon(NetConfig()).eval()
    state = net.state_dict()
    missing = [k for k, v in state.items() if k not in by_name or by_name[k].shape != tuple(v.shape)]
    if missing:
        raise RuntimeError(f"{path.name}: initializers missing for {missing[:3]}…")
    net.load_state_dict({k: torch.from_numpy(by_name[k].copy()) for k in state})
    return net


def export_time_major(src: Path, dst: Path) -> None:
    export_onnx(TimeMajorASRN(net_from_onnx(src)), dst)
    proto = onnx.load(str(dst))  # the exporter leaves the transposed output's channel dim symbolic
    proto.graph.output[0].type.tensor_type.shape.dim[1].dim_value = 90
    onnx.save(proto, str(dst))


# -- calibration data (training split only) ----------------------------------------------------------------
def calibration_inputs(
    n_rigs: int = 8, seconds: float = 8.0, seed: int = 4242
) -> list[dict[str, np.ndarray]]:
    """ASM of generated clips on procedural *train* rigs, each fed with another train rig's static input,
    at 5 fps (the training rate) and 30 fps (what the service also sees) -> ort feeds with B = 1."""
    from models import data as mdata
    from models import motion

    rigs = mdata.procedural_rigs("train", n_rigs)
    rng = np.random.default_rng(seed)
    feeds = []
    for i, rig in enumerate(rigs):
        dst = rigs[(i + 1 + int(rng.integers(n_rigs - 1))) % n_rigs]
        for kind, gen in mdata.GENERATORS.items():
            asm30, _, _ = mdata.clip_features(rig.model, gen(rng, seconds))
            clip = asm30 if kind == "random" else asm30[:: motion.FPS // 5]
            feeds.append({"asm": np.ascontiguousarray(clip.T[None]), "static": dst.static[None].copy()})
    return feeds


class _Reader:
    """onnxruntime.quantization.CalibrationDataReader over a list of feeds."""

    def __init__(self, feeds: list[dict[str, np.ndarray]]) -> None:
        self._it: Iterator[dict[str, np.ndarray]] = iter(feeds)

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._it, None)


# -- variants ----------------------------------------------------------------------------------------------
@dataclass
class Variant:
    name: str
    build: Callable[[Path, Path], None] | None  # (fp32 source, destination); None: the source itself
    base: str = "conv"  # "conv": the shipped graph, "tm": the time-major rewrite
    opt_level: str = "all"
    threads: int = 1
    arena: bool = False
    spin: bool = True  # session.intra_op.allow_spinning (onnxruntime's default: on)
    note: str = ""
    path: Path = field(default=SHIPPED)


def _dyn(per_channel: bool, weight_type: str = "int8") -> Callable[[Path, Path], None]:
    def build(src: Path, dst: Path) -> None:
        from onnxruntime.quantization import QuantType, quantize_dynamic

        quantize_dynamic(
            src,
            dst,
            per_channel=per_channel,
            weight_type=QuantType.QUInt8 if weight_type == "uint8" else QuantType.QInt8,
            op_types_to_quantize=["Conv", "MatMul"],
        )

    return build


_CALIB: list[dict[str, np.ndarray]] = []


def _static(fmt: str, per_channel: bool) -> Callable[[Path, Path], None]:
    def build(src: Path, dst: Path) -> None:
        from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static

        if not _CALIB:
            _CALIB.extend(calibration_inputs())
        with tempfile.TemporaryDirectory() as tmp:
            pre = Path(tmp) / "pre.onnx"
            from onnxruntime.quantization.shape_inference import quant_pre_process

            quant_pre_process(str(src), str(pre), skip_symbolic_shape=True)
            quantize_static(
                pre,
                dst,
                _Reader(_CALIB),
                quant_format=QuantFormat.QDQ if fmt == "qdq" else QuantFormat.QOperator,
                per_channel=per_channel,
                activation_type=QuantType.QUInt8,
                weight_type=QuantType.QInt8,
                op_types_to_quantize=["Conv", "MatMul"],
                calibrate_method=CalibrationMethod.MinMax,
                calibration_providers=["CPUExecutionProvider"],
            )

    return build


def _fp16(src: Path, dst: Path) -> None:
    from onnxruntime.transformers.float16 import convert_float_to_float16

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = convert_float_to_float16(onnx.load(str(src)), keep_io_types=True)
    onnx.save(model, str(dst))


def all_variants() -> list[Variant]:
    return [
        Variant("fp32", None, note="shipped file, service settings"),
        Variant("fp32 · opt=basic", None, opt_level="basic"),
        Variant("fp32 · opt=extended", None, opt_level="extended"),
        Variant("fp32 · arena on", None, arena=True),
        Variant("fp32 · 2 threads", None, threads=2),
        Variant("fp32 · 2 threads, no spin", None, threads=2, spin=False),
        Variant("dyn-int8", _dyn(False)),
        Variant("dyn-int8-pc", _dyn(True)),
        Variant("dyn-int8-u8w", _dyn(False, "uint8")),
        Variant("static-int8-qdq", _static("qdq", False)),
        Variant("static-int8-qdq-pc", _static("qdq", True)),
        Variant("static-int8-qop", _static("qop", False)),
        Variant("fp16", _fp16),
        Variant("tm-fp32", None, base="tm", note="exact rewrite"),
        Variant("tm-fp32 · 2 threads", None, base="tm", threads=2),
        Variant("tm-dyn-int8", _dyn(False), base="tm"),
        Variant("tm-dyn-int8-pc", _dyn(True), base="tm"),
        Variant("tm-static-int8-qdq-pc", _static("qdq", True), base="tm"),
    ]


def _slug(name: str) -> str:
    return name.replace(" · ", "_").replace("=", "-").replace(" ", "-")


def write_with_manifest(path: Path) -> None:
    """manifest.json beside ``path``: the shipped one with this file's sha256 and size (for AsrnModel)."""
    manifest = json.loads((MODELS_DIR / "manifest.json").read_text())
    manifest.update(sha256=file_sha256(path), bytes=path.stat().st_size, file=path.name)
    manifest["derived_from"] = {"file": "models/asrn.onnx", "sha256": file_sha256(SHIPPED), "by": __name__}
    (path.parent / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")


def build_all(variants: list[Variant], out_dir: Path) -> None:
    tm_path = out_dir / "tm-fp32" / "asrn.onnx"
    if any(v.base == "tm" for v in variants):
        tm_path.parent.mkdir(parents=True, exist_ok=True)
        export_time_major(SHIPPED, tm_path)
        write_with_manifest(tm_path)
    for v in variants:
        src = tm_path if v.base == "tm" else SHIPPED
        if v.build is None:
            v.path = src
            continue
        v.path = out_dir / _slug(v.name) / "asrn.onnx"
        v.path.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        try:
            v.build(src, v.path)
        except Exception as exc:  # a quantiser that cannot handle the graph is a result, not a crash
            v.note = f"build failed: {type(exc).__name__}: {str(exc)[:120]}"
            v.path = Path()
            print(f"  {v.name}: {v.note}", flush=True)
            continue
        write_with_manifest(v.path)
        print(f"  built {v.name} ({v.path.stat().st_size / 1e6:.1f} MB, {time.perf_counter() - t0:.0f} s)")


# -- sessions, speed, accuracy -----------------------------------------------------------------------------
_OPT = {
    "disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
    "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
    "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
}


def session(v: Variant) -> ort.InferenceSession:
    """The worker's settings (service.inference.model.AsrnModel) unless the variant changes one."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = v.threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.log_severity_level = 3
    so.enable_cpu_mem_arena = v.arena
    so.graph_optimization_level = _OPT[v.opt_level]
    if not v.spin:
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(str(v.path), so, providers=["CPUExecutionProvider"])


def bench_inputs(frames: list[int]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """asm (2, 1740, T), static (2, 243) of bench/suite.py row 1 for each T."""
    sys.path.insert(0, str(ROOT / "bench"))
    import suite  # bench/suite.py

    from service.retarget import Motion, rig_from_record
    from service.rigs.register import register_rig

    src_rec = register_rig(suite.SOURCE.read_bytes(), suite.SOURCE.name)
    dst_rec = register_rig(suite.TARGET.read_bytes(), suite.TARGET.name)
    src, dst = rig_from_record(src_rec), rig_from_record(dst_rec)
    out = {}
    for T in frames:
        motion = Motion.parse(suite.FPS, suite.generated_motion(src, T))
        out[T] = suite.asm_tensors(src, dst, motion)
    return out


def time_interleaved(
    sessions: dict[str, ort.InferenceSession], inputs: dict[int, tuple[np.ndarray, np.ndarray]], repeats: int
) -> dict[str, dict[int, float]]:
    """Median seconds per (variant, T); each repeat runs every variant once, the order rotating."""
    names = list(sessions)
    times: dict[str, dict[int, list[float]]] = {n: {T: [] for T in inputs} for n in names}
    for T, (a, s) in inputs.items():
        feed = {"asm": a, "static": s}
        for n in names:  # warm-up
            sessions[n].run(["rot6d"], feed)
        for r in range(repeats):
            for n in names[r % len(names) :] + names[: r % len(names)]:
                t0 = time.perf_counter()
                sessions[n].run(["rot6d"], feed)
                times[n][T].append(time.perf_counter() - t0)
        print(f"  T={T}: " + ", ".join(f"{n} {T / statistics.median(times[n][T]):.0f}" for n in names))
    return {n: {T: statistics.median(ts) for T, ts in d.items()} for n, d in times.items()}


def max_abs_diff(
    sess: ort.InferenceSession, ref: ort.InferenceSession, inputs: list[tuple[np.ndarray, np.ndarray]]
) -> float:
    d = 0.0
    for a, s in inputs:
        feed = {"asm": a, "static": s}
        d = max(d, float(np.abs(sess.run(["rot6d"], feed)[0] - ref.run(["rot6d"], feed)[0]).max()))
    return d


def s_finger_val(paths: dict[str, Path], threads: int = 2, cfg: Any = None) -> dict[str, dict[str, float]]:
    """The "ASRN" row of ``python -m models.evaluate --split val`` (same rigs, motions, pairs and metrics:
    models.evaluate's build_motions, asrn_local and score), for several models in one pass, so every model
    is scored by the same code in the same process -> {name: {s_finger_offdiag, s_finger_code, s_palm,
    contact_f1, violation_rate}}."""
    from models import data as mdata
    from models import evaluate as ev
    from models import motion
    from service.inference.model import AsrnModel

    cfg = cfg or ev.EvalConfig(split="val", seed=ev.EvalConfig.seed + 100, real_rigs=False)  # as main()
    rigs = mdata.procedural_rigs(cfg.split, cfg.n_test_rigs)
    per_rig, on_rig = ev.build_motions(cfg, rigs)
    targets = ev.procedural_targets(cfg, len(rigs))
    models = {name: AsrnModel(path, intra_op_threads=threads) for name, path in paths.items()}
    accs = {name: ev.Accumulator() for name in models}
    step = motion.FPS // 5
    for src, dst, kind, L5, asm30, truth in ev.clips(rigs, per_rig, on_rig, targets):
        for name, model in models.items():
            L_asrn, _ = ev.asrn_local(model, asm30[::step], dst)
            ev.score(accs[name], src, dst, L5, L_asrn, kind, truth)
    keys = ("s_finger_offdiag", "s_finger_code", "s_palm", "contact_f1", "violation_rate")
    return {name: {k: acc.result()[k] for k in keys} for name, acc in accs.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out-dir", type=Path, default=OUT_DIR)
    ap.add_argument("--frames", type=int, nargs="+", default=[30, 300, 3000])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--variants", nargs="+", help="names (default: all); fp32 is always included")
    ap.add_argument("--no-eval", action="store_true", help="skip the S_finger (validation split) runs")
    ap.add_argument("--eval", nargs="+", metavar="NAME", help="score only these variants (fp32 always)")
    ap.add_argument("--no-time", action="store_true", help="skip the speed runs")
    ap.add_argument("--build-only", action="store_true", help="write the variants' files and stop")
    ap.add_argument("--json", type=Path, help="write the results here (default: <out-dir>/results.json)")
    args = ap.parse_args()
    torch.set_num_threads(1)

    variants = all_variants()
    if args.variants:
        unknown = set(args.variants) - {v.name for v in variants}
        if unknown:
            ap.error(f"unknown variants {sorted(unknown)}; known: {[v.name for v in variants]}")
        variants = [v for v in variants if v.name == "fp32" or v.name in args.variants]
    args.out_dir.mkdir(parents=True, exist_ok=True)  # each variant's file is overwritten, nothing else
    print("building variants", flush=True)
    build_all(variants, args.out_dir)
    if args.build_only:
        for v in variants:
            print(f"{v.name}: {v.path if v.path != Path() else v.note}")
        return

    sessions: dict[str, ort.InferenceSession] = {}
    for v in variants:
        if v.path == Path():
            continue
        try:
            sessions[v.name] = session(v)
        except Exception as exc:
            v.note = f"session failed: {type(exc).__name__}: {str(exc)[:120]}"
            print(f"  {v.name}: {v.note}", flush=True)

    print("inputs (bench/suite.py row 1)", flush=True)
    inputs = bench_inputs(args.frames)
    ref = sessions["fp32"]
    real = [inputs[T] for T in args.frames if T <= 300]
    npz = np.load(MODELS_DIR / "reference_io.npz")
    real.append((npz["real.asm"], npz["real.static"]))
    deltas = {n: max_abs_diff(s, ref, real) for n, s in sessions.items()}
    print("max |Δ| vs fp32: " + ", ".join(f"{n} {d:.2e}" for n, d in deltas.items()), flush=True)

    if not args.no_time:
        print(f"timing (interleaved, median of {args.repeats})", flush=True)
    load0 = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    secs: dict[str, dict[int, float]] = {}
    ref_of: dict[str, str] = {}  # the fp32 timing of the same interleaved group
    if not args.no_time:  # a multi-threaded session's spinning pool would slow whichever session runs next
        threads = {v.name: v.threads for v in variants}
        for group in sorted({threads[n] for n in sessions}):
            members = {n: s for n, s in sessions.items() if threads[n] == group or n == "fp32"}
            print(f" {group} intra-op thread(s), with fp32 (1 thread) as the reference", flush=True)
            ref = "fp32" if "fp32" not in secs else f"fp32 (in the {group}-thread group)"
            for n, d in time_interleaved(members, inputs, args.repeats).items():
                secs[ref if n == "fp32" else n] = d
                ref_of.setdefault(n, ref)
    load1 = " / ".join(f"{x:.2f}" for x in os.getloadavg())

    scores: dict[str, dict[str, float]] = {}
    if not args.no_eval:
        by_path: dict[Path, str] = {}  # session-option variants share their file's graph and score
        for v in variants:
            if v.name in sessions and (not args.eval or v.name == "fp32" or v.name in args.eval):
                by_path.setdefault(v.path, v.name)
        print(f"S_finger (val) of {sorted(by_path.values())} …", flush=True)
        t0 = time.perf_counter()
        per_file = s_finger_val({name: path for path, name in by_path.items()})
        print(f"  {time.perf_counter() - t0:.0f} s", flush=True)
        for v in variants:
            if v.path in by_path:
                scores[v.name] = per_file[by_path[v.path]]

    result: dict[str, Any] = {
        "machine_load_start_end": [load0, load1],
        "onnxruntime": ort.__version__,
        "repeats": args.repeats,
        "variants": {
            v.name: {
                "file": str(v.path) if v.path != Path() else None,
                "bytes": v.path.stat().st_size if v.path != Path() else None,
                "options": {"opt_level": v.opt_level, "threads": v.threads, "arena": v.arena, "spin": v.spin},
                "note": v.note,
                "frames_per_s": {T: T / t for T, t in secs.get(v.name, {}).items()},
                "ratio_to_fp32": {T: secs[ref_of[v.name]][T] / t for T, t in secs.get(v.name, {}).items()},
                "fp32_reference": ref_of.get(v.name),
                "max_abs_diff_vs_fp32": deltas.get(v.name),
                "val": scores.get(v.name),
            }
            for v in variants
        },
        "fp32_references": {r: {T: T / t for T, t in secs[r].items()} for r in set(ref_of.values())},
    }
    path = args.json or args.out_dir / "results.json"
    path.write_text(json.dumps(result, indent=2) + "\n")
    base = scores.get("fp32", {}).get("s_finger_offdiag")
    print(
        f"\n{'variant':<24}"
        + "".join(f"{'T=' + str(T):>10}" for T in args.frames)
        + "   ×fp32@max  max|Δ|  S_f val  drop"
    )
    for name, r in result["variants"].items():
        fps = r["frames_per_s"]
        sf = (r["val"] or {}).get("s_finger_offdiag")
        drop = f"{base - sf:+.4f}" if sf is not None and base is not None else "–"
        print(
            f"{name:<24}"
            + "".join(f"{fps.get(T, float('nan')):10.0f}" for T in args.frames)
            + f"   {r['ratio_to_fp32'].get(args.frames[-1], float('nan')):6.2f}"
            + f"  {r['max_abs_diff_vs_fp32'] if r['max_abs_diff_vs_fp32'] is not None else float('nan'):.1e}"
            + (f"  {sf:.4f}  {drop}" if sf is not None else "")
            + (f"  [{r['note']}]" if r["note"] else "")
        )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
