"""Retarget the fingers of one motion from a source rig onto a target rig (spec §12).

Per mapped pair of hands (source side → target side):

1. node-local source rotations → hand-local ``L_A`` (:mod:`service.retarget.nodes`, wrist forced to I);
2. by mode: ``copy`` (§7.3, ``L_B = L_A``), ``tbs_copy`` (§7.3, copy Q_tbs), or ``asrn`` (§5, §12): source
   ASM + target static vector → network → 6D → Q_tbs → ``L_B`` (§2.7). The network is a right-hand network;
   left hands go through the exact mirror map of §10.3;
3. ``L_B`` → target node-local rotations (and translations for flat hands);
4. scores between source and result: S_palm, S_finger (both forms, §7.1) and the skin contacts kept.

Each pair (hand) goes through the chain — features, one network call over all its frames, decoding, the
decode-side steps (mode ``asrn``), node-local output and scores. Clips of at least
:data:`PARALLEL_MIN_FRAMES` frames run their (usually two) pairs' whole chains in :data:`PAIR_THREADS`
threads (numpy's array loops and onnxruntime release the GIL, so a worker's second core is used); shorter
ones run their pairs' network inputs through one network call, then take the decode-side steps of both hands
together, so that their contact refinement is one solve (:func:`service.geometry.refine.constrain_hands`),
and finish the pairs in turn; CHANGELOG.md has the measurements.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, Literal, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from service.geometry import native
from service.geometry.asm import ASM_CHANNELS, hand_features
from service.geometry.baselines import copy_retarget, direction_copy, tbs_copy
from service.geometry.canonical import CANONICAL_MIRROR, canonical_frame
from service.geometry.contact import pair_distances
from service.geometry.hand import FINGERS, N_FINGER_JOINTS, HandModel
from service.geometry.mirror import mirror_asm_flat, mirror_tbs
from service.geometry.quat import sixd_to_matrix
from service.geometry.refine import ContactRefinement, HandToConstrain, constrain_hands
from service.geometry.semantic import SemanticRefinement
from service.geometry.skin_contact import skin_contact_report, skin_distances
from service.geometry.tbs import local_from_tbs, tbs_from_local
from service.retarget import live as live_decode
from service.retarget.errors import RetargetInputError
from service.retarget.hints import check_motion
from service.retarget.live import LiveState
from service.retarget.motion import Motion
from service.retarget.nodes import (
    NodeTree,
    hand_local_rotations,
    node_rotations,
    node_translations,
)
from service.retarget.partial import palm_cosine_sum, present_joints, without_absent
from service.retarget.resample import (
    FRAME_POLICIES,
    NETWORK_FPS,
    FramePolicy,
    network_times,
    rotations_to_frames,
    to_times,
)
from service.retarget.rig import Rig, RigHand, absent_fingers, absent_warnings, as_posed, rig_from_record

if TYPE_CHECKING:
    from service.rigs.register import RigRecord

Array = NDArray[np.float64]
FINGER_PAIRS = N_FINGER_JOINTS**2
"""D^F entries (§4.2): every finger joint's vector to every finger joint, 400 (the diagonal 0)."""
PALM_PAIRS = N_FINGER_JOINTS * 9
"""D^P entries: every finger joint's vector to each of the 9 palm anchors (§4.1), 180."""
Mode = Literal["asrn", "tbs_copy", "copy", "direction_copy"]
MODES: tuple[Mode, ...] = ("asrn", "tbs_copy", "copy", "direction_copy")


class Network(Protocol):
    """The ASRN contract: ``asm (B, 1740, T)``, ``static (B, 243)`` → ``(B, 90, T)``.

    All arrays float32.
    """

    def run(self, asm: NDArray[np.float32], static: NDArray[np.float32]) -> NDArray[np.float32]: ...


@dataclass
class RetargetResult:
    """Target node-local rotations ((T, 4) float64 xyzw) by node name, translations ((T, 3), flat hands only,
    target rig units) and scores by target side; ``times (T,)`` seconds when the frames are not ``k / fps``
    (laid on a stored animation's key times: :mod:`service.retarget.timeline`)."""

    mode: str
    fps: float
    frames: int
    rotations: dict[str, Array] = field(default_factory=dict)
    translations: dict[str, Array] = field(default_factory=dict)
    scores: dict[str, dict[str, Any]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    times: Array | None = None
    live: LiveState | None = None  # a live frame's state for the next (``retarget(live=True)``)


def hand_pairs(source: Rig, target: Rig, hands: dict[str, str] | None) -> list[tuple[str, str]]:
    """(source side, target side) pairs. Default: same side where both rigs have it; a one-hand rig maps onto
    the other rig's single hand (mirrored when the sides differ)."""
    return side_pairs(sorted(source.hands), sorted(target.hands), hands)


def side_pairs(
    src_sides: Sequence[str], dst_sides: Sequence[str], hands: dict[str, str] | None
) -> list[tuple[str, str]]:
    """:func:`hand_pairs` from the sides each rig has (sorted): what a stream checks before it has a
    source rig (a landmark stream's hand is built from its first frame)."""
    src_sides, dst_sides = list(src_sides), list(dst_sides)
    if not src_sides:
        raise RetargetInputError("the source rig has no registered hand")
    if not dst_sides:
        raise RetargetInputError("the target rig has no registered hand")
    if hands is not None:
        pairs = []
        for s, d in hands.items():
            if s not in src_sides:
                raise RetargetInputError(f"hands: the source rig has no {s} hand (it has {src_sides})")
            if d not in dst_sides:
                raise RetargetInputError(f"hands: the target rig has no {d} hand (it has {dst_sides})")
            pairs.append((s, d))
        if len({d for _, d in pairs}) != len(pairs):
            raise RetargetInputError("hands: two source hands map onto the same target hand")
        return pairs
    common = [s for s in src_sides if s in dst_sides]
    if common:
        return [(s, s) for s in common]
    if len(src_sides) == 1 and len(dst_sides) == 1:
        return [(src_sides[0], dst_sides[0])]
    raise RetargetInputError(f"cannot map hands {src_sides} onto {dst_sides}: pass 'hands' explicitly")


def _node_rotations(tree: NodeTree, motion: Motion) -> dict[int, Array]:
    index = {name: i for i, name in enumerate(tree.names)}
    unknown = sorted(name for name in motion.rotations if name not in index)
    if unknown:
        shown = ", ".join(repr(n) for n in unknown[:10])
        raise RetargetInputError(f"rotations name nodes the source rig does not have: {shown}")
    return {index[name]: q for name, q in motion.rotations.items()}


def _mirror_world(L: Array, src: HandModel, dst: HandModel) -> Array:
    """Hand-local rotations of a mirrored hand through the canonical frames (§10.2–§10.3): (T, 21, 3, 3)."""
    c_src = canonical_frame(src.rest_pos, src.side)
    c_dst = canonical_frame(dst.rest_pos, dst.side)
    to_dst = c_dst @ CANONICAL_MIRROR @ c_src.T  # maps source world directions to mirrored target world
    return to_dst @ L @ to_dst.T


@dataclass
class _Features:
    """One hand's posed features, computed once and shared by the network input and the scores."""

    pos: Array  # (T, 21, 3) hand FK positions (wrist-relative, rig units)
    flat: Array  # (T, 1740) flat ASM (§5.1) of this hand, unmirrored

    @cached_property
    def contacts(self) -> Array:
        """(T, 115) contact distances (σ units), for the contact refinement and the scores."""
        return pair_distances(self.pos)

    @cached_property
    def mirrored_flat(self) -> Array:
        """(T, 1740) the flat ASM mirrored (§10.3), as a target hand on the other side sees it (semantic
        refinement and scores)."""
        return mirror_asm_flat(self.flat)

    @classmethod
    def of(cls, model: HandModel, L: Array) -> _Features:
        return cls(*hand_features(L, model))


_BLOCK = 256


def _transpose_into(out: NDArray[np.float32], flat: Array) -> None:
    """``out[:] = flat.T`` (float64 (T, C) → float32 (C, T)) in blocks of frames that stay in cache (≈ 4×
    faster than one strided copy at T = 3000)."""
    for start in range(0, flat.shape[0], _BLOCK):
        out[:, start : start + _BLOCK] = flat[start : start + _BLOCK].T


@dataclass(frozen=True)
class _NetworkCall:
    """One pair's network input: ``asm (1, 1740, steps)``, ``static (1, 243)`` float32, and the network
    times when the clip is resampled (:mod:`service.retarget.resample`)."""

    asm: NDArray[np.float32]
    static: NDArray[np.float32]
    times: Array | None

    @classmethod
    def of(
        cls, src: RigHand, dst: RigHand, feat: _Features, fps: float, frame_policy: FramePolicy
    ) -> _NetworkCall:
        frames = feat.flat.shape[0]
        times = network_times(frames, fps) if frame_policy == "resample" and fps > NETWORK_FPS else None
        steps = frames if times is None else len(times)
        asm_in = np.zeros((1, ASM_CHANNELS, steps), dtype=np.float32)  # written once, in the network's layout
        _transpose_into(asm_in[0], feat.flat if times is None else to_times(feat.flat, fps, times))
        if src.model.side == "left":  # §10.3 as mirror_asm_flat: negate every channel with c = 1 (exact)
            np.negative(asm_in[0, 1::3], out=asm_in[0, 1::3])
        return cls(asm_in, dst.static[None], times)

    def run(self, network: Network) -> NDArray[np.float32]:
        """The network's ``(1, 90, steps)`` output."""
        return network.run(self.asm, self.static)

    def decoded(self, rot6d: NDArray[np.float32], dst: RigHand, frames: int, fps: float) -> Array:
        """The output decoded: the target's TBS rotations ``(T, 5, 3, 3, 3)`` on its own side."""
        d6 = rot6d[0].astype(np.float64).T.reshape(-1, 5, 3, 6)  # (T, 5, 3, 6), channel (f·3 + j)·6 + d
        q = sixd_to_matrix(d6)  # (T, 5, 3, 3, 3)
        if self.times is not None:
            q = rotations_to_frames(q, self.times, frames, fps)
        return mirror_tbs(q) if dst.model.side == "left" else q


def _run_together(network: Network, calls: Sequence[_NetworkCall]) -> list[NDArray[np.float32]]:
    """Each call's ``(1, 90, steps)`` output, from one network call over their inputs stacked on the batch
    axis (the weights are read once for all of them: faster on a short clip's two hands than two calls, in
    turn or in two threads; CHANGELOG.md)."""
    out = network.run(np.concatenate([c.asm for c in calls]), np.concatenate([c.static for c in calls]))
    return [out[i : i + 1] for i in range(len(calls))]


@dataclass
class _HandPair:
    """One hand pair between the pipeline's phases."""

    src: RigHand
    dst: RigHand
    L_src: Array  # (T, 21, 3, 3) the source's hand-local rotations
    feat: _Features | None  # the source's features (mode asrn, or scores)
    out: Array  # the result: (T, 21, 3, 3) L_B

    @property
    def features(self) -> _Features:
        assert self.feat is not None, "this mode computes no features"
        return self.feat

    def to_constrain(self, Q: Array, *, semantics: bool, starts: bool) -> HandToConstrain:
        """The decode-side steps' inputs: the decoded ``Q (T, 5, 3, 3, 3)``, and the source's TBS rotations,
        contact distances and (for the semantic pass and the choice of start) flat ASM as the target's side
        sees them; with ``starts``, TBS Copy and direction copy as other starts."""
        src, dst, feat = self.src.model, self.dst.model, self.features
        mirrored = src.side != dst.side
        q_src = tbs_from_local(self.L_src, src.R, src.M)
        q_copy = mirror_tbs(q_src) if mirrored else q_src
        others = (
            (q_copy, tbs_from_local(direction_copy(self.L_src, src, dst), dst.R, dst.M)) if starts else ()
        )
        return HandToConstrain(
            Q,
            dst,
            q_copy,
            feat.contacts,
            (feat.mirrored_flat if mirrored else feat.flat) if semantics or starts else None,
            others,
        )


def _cosine_sums(a: Array, b: Array) -> tuple[Array, float]:
    """The cosines of every ASM vector pair of two flat ASMs ``(T, 1740)``, summed over the frames: the 400
    D^F entries as ``(20, 20)`` and the 180 D^P entries as one sum. The formula of
    :func:`service.geometry.metrics.cosine_similarity` (``x/max(|x|, ε) · y/max(|y|, ε)``, a zero vector
    giving 0), frame by frame in the compiled kernel (:func:`service.geometry.native.cosine_sums`; equal to
    the metrics to 1e-12, tested)."""
    by_pair, palm = native.cosine_sums(a, b)
    return by_pair.reshape(N_FINGER_JOINTS, N_FINGER_JOINTS), palm


def _scores(
    src: HandModel, feat_a: _Features, dst: HandModel, feat_b: _Features, absent: tuple[int, ...] = ()
) -> dict[str, Any]:
    """S_palm, S_finger (both forms, and per finger; the same values as
    :func:`service.geometry.metrics.s_finger` / ``s_palm`` on the two ASMs, §7.1) and the skin contacts
    (:mod:`service.geometry.skin_contact`) of the result (``feat_b``, posed on ``dst``) against the source;
    over the fingers both hands have (``absent``: the others, their per-finger score None; partial.py)."""
    flat_a = feat_a.flat if src.side == dst.side else feat_a.mirrored_flat
    frames = flat_a.shape[0]
    c_f, palm = _cosine_sums(flat_a, feat_b.flat)
    keep = present_joints(absent)
    n = int(keep.sum())  # 20 on five-fingered hands
    if absent:
        c_f, palm = c_f * np.outer(keep, keep), palm_cosine_sum(flat_a, feat_b.flat, keep)
    total = float(np.sum(c_f))
    diagonal = float(np.trace(c_f))
    skin = skin_contact_report(
        without_absent(skin_distances(feat_a.contacts), absent),
        without_absent(skin_distances(feat_b.contacts), absent),
    )
    # per finger: the off-diagonal mean over the rows k of its 4 joints (its relations to every other joint)
    rows = c_f.sum(axis=1) - np.diag(c_f)  # (20,)
    by_finger = rows.reshape(5, 4).sum(axis=1) / (frames * 4 * (n - 1))
    return {
        "s_palm": palm / (frames * n * 9),
        "s_finger": total / (frames * n * n),
        "s_finger_offdiag": (total - diagonal) / (frames * n * (n - 1)),
        **{
            f"s_finger_{name}": None if f in absent else float(v)
            for f, (name, v) in enumerate(zip(FINGERS, by_finger, strict=True))
        },
        "contact_precision": skin.precision,
        "contact_recall": skin.recall,
        "contact_f1": skin.f1,
        "contact_threshold": skin.threshold,
        "contacts": [dataclasses.asdict(c) for c in skin.contacts],
    }


#: threads the hand pairs of one call run in (1 = one after the other) ...
PAIR_THREADS = 2
#: ... for clips of at least this many frames (shorter ones: thread hand-off costs more than it saves)
PARALLEL_MIN_FRAMES = 256
_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()
_T = TypeVar("_T")
_R = TypeVar("_R")


def _in_threads(pairs: int, frames: int) -> bool:
    """Whether the hand pairs of a clip run in :data:`PAIR_THREADS` threads."""
    return PAIR_THREADS >= 2 and pairs >= 2 and frames >= PARALLEL_MIN_FRAMES


def _map_pairs(fn: Callable[[_T], _R], items: Sequence[_T]) -> list[_R]:
    """``[fn(x) for x in items]`` in :data:`PAIR_THREADS` threads."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=PAIR_THREADS, thread_name_prefix="s2h-pair")
        pool = _POOL
    return list(pool.map(fn, items))


def retarget(
    source: Rig | RigRecord,
    target: Rig | RigRecord,
    motion: Motion,
    *,
    mode: Mode = "asrn",
    hands: dict[str, str] | None = None,
    model: Network | None = None,
    frame_policy: FramePolicy = "native",
    scores: bool = True,
    anatomical_clamp: bool = True,
    keep_contacts: bool = True,
    semantic_refinement: bool = True,
    live: bool = False,
    live_state: LiveState | None = None,
) -> RetargetResult:
    """Retarget ``motion`` (source node-local rotations) onto ``target``'s fingers.

    ``source``/``target``: a :class:`Rig` or a stored rig record (converted, never re-annotated).

    ``frame_policy`` (mode ``asrn`` only): run the network on the clip's own frames, or at the training
    rate and back (:mod:`service.retarget.resample`). ``scores=False`` skips the scores (``result.scores``
    stays empty): a caller that only writes an animation saves the target's FK + ASM and the metrics.
    Mode ``asrn`` only, both on by default: ``anatomical_clamp`` clamps the network's TBS Euler angles into
    :data:`~service.geometry.metrics.PLAUSIBLE_LIMITS` (§6.3), widened per frame to wherever the source joint
    itself goes (so never more violations than the source); ``keep_contacts`` refines the frames where the
    source has fingertip contacts (:mod:`service.geometry.refine`). ``semantic_refinement`` (off by default)
    first moves the fingers towards the source's ASM directions (:mod:`service.geometry.semantic`).
    ``live`` (mode ``asrn``, a one-frame motion): the causal decode of a stream's frame
    (:mod:`service.retarget.live`), from the state ``live_state`` the previous frame's result left in
    ``result.live`` (None for a stream's first frame). Raises
    :class:`RetargetInputError` for unknown nodes, impossible hand mappings or an unknown mode or policy.
    """
    if frame_policy not in FRAME_POLICIES:
        raise RetargetInputError(f"frame_policy must be one of {list(FRAME_POLICIES)}, got {frame_policy!r}")
    if mode not in MODES:
        raise RetargetInputError(f"mode must be one of {list(MODES)}, got {mode!r}")
    if mode == "asrn" and model is None:  # the worker task says so first, naming why (ModelUnavailable)
        raise ValueError("mode 'asrn' needs the ASRN model")
    source = source if isinstance(source, Rig) else rig_from_record(source)
    target = target if isinstance(target, Rig) else rig_from_record(target)
    pairs = hand_pairs(source, target, hands)
    idle = check_motion(source, motion.rotations, pairs)  # unknown nodes, fingers not moved (hints.py)
    if live and (mode != "asrn" or motion.frames != 1):
        raise ValueError("live=True decodes one frame of mode 'asrn'")
    if mode == "asrn" and live:
        assert model is not None
        contacts = ContactRefinement() if keep_contacts else None
        strategy: _Strategy = _Live(model, anatomical_clamp, contacts, semantic_refinement, live_state)
    elif mode == "asrn":
        assert model is not None
        decode_side = ContactRefinement() if keep_contacts else None
        strategy = _Network(
            model,
            frame_policy,
            clamp=anatomical_clamp,
            contacts=decode_side,
            semantics=SemanticRefinement() if semantic_refinement else None,
            starts=semantic_refinement,
        )
    else:
        strategy = _Baseline(_BASELINES[mode])
    run = _Run(source, target, motion, strategy, scores)
    if _in_threads(len(pairs), motion.frames):  # a long clip: each pair's whole chain in a thread of its own
        outputs = _map_pairs(run.chain, pairs)
    else:  # the pairs together: one network call, one decode-side solve
        outputs = run.together(pairs)
    result = RetargetResult(mode=mode, fps=motion.fps, frames=motion.frames)
    names = target.tree.names
    for (s, d), (rotations, translations, pair_scores) in zip(pairs, outputs, strict=True):
        for node, q in rotations.items():
            result.rotations[names[node]] = q
        for node, t in translations.items():
            result.translations[names[node]] = t
        if pair_scores is not None:
            result.scores[d] = pair_scores
        if s != d:
            result.warnings.append(f"the source's {s} hand was mirrored onto the target's {d} hand")
        result.warnings.extend(absent_warnings(source.hands[s], target.hands[d], (s, d)))
    result.warnings.extend(idle)
    if isinstance(strategy, _Live):
        result.live = strategy.state
    return result


_Output = tuple[dict[int, Array], dict[int, Array], dict[str, Any] | None]
"""One pair's result: target node rotations ``(T, 4)`` and translations ``(T, 3)`` by node, and scores."""


class _Strategy(Protocol):
    """How a mode turns a pair's source rotations into the target's hand-local rotations ``L_B``."""

    @property
    def needs_features(self) -> bool:
        """Whether it reads the source's ASM and contact distances (the scores do anyway)."""

    def decode(self, run: _Run, pairs: Sequence[_HandPair]) -> None:
        """Set each pair's ``out`` to its ``L_B (T, 21, 3, 3)``."""


def _copy(hp: _HandPair) -> Array:
    src, dst = hp.src.model, hp.dst.model
    return copy_retarget(hp.L_src if src.side == dst.side else _mirror_world(hp.L_src, src, dst))


def _tbs_copy(hp: _HandPair) -> Array:
    return tbs_copy(hp.L_src, hp.src.model, hp.dst.model)


def _direction_copy(hp: _HandPair) -> Array:
    return direction_copy(hp.L_src, hp.src.model, hp.dst.model)


_BASELINES: dict[str, Callable[[_HandPair], Array]] = {
    "copy": _copy,
    "tbs_copy": _tbs_copy,
    "direction_copy": _direction_copy,
}


@dataclass(frozen=True)
class _Baseline:
    """Modes ``copy``, ``tbs_copy`` and ``direction_copy``: a closed form per pair."""

    method: Callable[[_HandPair], Array]
    needs_features: bool = False

    def decode(self, run: _Run, pairs: Sequence[_HandPair]) -> None:
        for hp in pairs:
            hp.out = self.method(hp)


@dataclass(frozen=True)
class _Network:
    """Mode ``asrn``: the network (both hands of a short clip in one call), then the decode-side steps of
    all pairs together (:func:`~service.geometry.refine.constrain_hands`)."""

    model: Network
    frame_policy: FramePolicy
    clamp: bool
    contacts: ContactRefinement | None
    semantics: SemanticRefinement | None
    starts: bool = False
    needs_features: bool = True

    def decode(self, run: _Run, pairs: Sequence[_HandPair]) -> None:
        fps = run.motion.fps
        decoded = _network_tbs(self.model, run, pairs, self.frame_policy)
        constrained = constrain_hands(
            [
                hp.to_constrain(q, semantics=self.semantics is not None, starts=self.starts)
                for hp, q in zip(pairs, decoded, strict=True)
            ],
            fps=fps,
            clamp=self.clamp,
            contacts=self.contacts,
            semantics=self.semantics,
        )
        for hp, q in zip(pairs, constrained, strict=True):
            hp.out = local_from_tbs(q, hp.dst.model.R, hp.dst.model.M)


def _network_tbs(model: Network, run: _Run, pairs: Sequence[_HandPair], policy: FramePolicy) -> list[Array]:
    """Each pair's network output decoded: the target's TBS rotations ``(T, 5, 3, 3, 3)`` (both hands of a
    short clip in one network call)."""
    fps, frames = run.motion.fps, run.motion.frames
    calls = [_NetworkCall.of(hp.src, hp.dst, hp.features, fps, policy) for hp in pairs]
    outputs = _run_together(model, calls) if len(calls) >= 2 else [calls[0].run(model)]
    return [c.decoded(o, hp.dst, frames, fps) for c, o, hp in zip(calls, outputs, pairs, strict=True)]


@dataclass
class _Live:
    """Mode ``asrn`` on one frame of a live stream (:mod:`service.retarget.live`): with ``semantics``, the
    whole decode at key frames and the last key's correction between them; without, the fast decode.
    ``state`` is the stream's state, replaced by the frame's after :meth:`decode`."""

    model: Network
    clamp: bool
    contacts: ContactRefinement | None
    semantics: bool
    state: LiveState | None
    needs_features: bool = True

    def decode(self, run: _Run, pairs: Sequence[_HandPair]) -> None:
        fps = run.motion.fps
        decoded = _network_tbs(self.model, run, pairs, "native")
        plain = [
            hp.to_constrain(q, semantics=False, starts=False) for hp, q in zip(pairs, decoded, strict=True)
        ]
        if not self.semantics:
            constrained = constrain_hands(plain, fps=fps, clamp=self.clamp, contacts=self.contacts)
        else:
            angles = live_decode.source_angles(plain)
            steps = live_decode.LiveSteps(fps, self.clamp, self.contacts)
            if live_decode.is_key(self.state, angles, fps):
                hands = [
                    hp.to_constrain(q, semantics=True, starts=True)
                    for hp, q in zip(pairs, decoded, strict=True)
                ]
                _, self.state = live_decode.decode_key(hands, angles, steps)
                # the key answers as the frames after it will (its correction, then the clamp and the
                # contact pass again), so that a held pose is answered the same on every frame
                constrained, _ = live_decode.decode_between(plain, self.state, steps)
            else:
                assert self.state is not None
                constrained, self.state = live_decode.decode_between(plain, self.state, steps)
        for hp, q in zip(pairs, constrained, strict=True):
            hp.out = local_from_tbs(q, hp.dst.model.R, hp.dst.model.M)


@dataclass(frozen=True)
class _Run:
    """One retarget call: its rigs, motion and mode; a pair's chain is features → decode → finish."""

    source: Rig
    target: Rig
    motion: Motion
    strategy: _Strategy
    scores: bool

    @cached_property
    def node_rotations(self) -> dict[int, Array]:
        return _node_rotations(self.source.tree, self.motion)

    def prepared(self, sides: tuple[str, str]) -> _HandPair:
        """The pair with the source's hand-local rotations and (if needed) features."""
        src, dst = self.source.hands[sides[0]], self.target.hands[sides[1]]
        L_src = hand_local_rotations(self.source.tree, src.nodes, self.node_rotations, self.motion.frames)
        needed = self.strategy.needs_features or self.scores
        return _HandPair(src, dst, L_src, _Features.of(src.model, L_src) if needed else None, L_src)

    def finish(self, hp: _HandPair) -> _Output:
        """Target node rotations, translations (flat hands) and scores of a decoded pair."""
        L_dst, tree = as_posed(hp.dst, hp.out, hp.src), self.target.tree  # fingers the source lacks at rest
        rotations = node_rotations(tree, hp.dst.nodes, L_dst)
        posed = _Features.of(hp.dst.model, L_dst) if hp.feat is not None and self.scores else None
        translations: dict[int, Array] = {}
        if hp.dst.nodes.flat:  # the result's positions: from the scores' FK when there is one
            pos = hp.dst.model.fk(L_dst)[1] if posed is None else posed.pos
            translations = node_translations(tree, hp.dst.nodes, pos)
        if hp.feat is None or posed is None:
            return rotations, translations, None
        absent = absent_fingers(hp.src, hp.dst)
        return rotations, translations, _scores(hp.src.model, hp.feat, hp.dst.model, posed, absent)

    def chain(self, sides: tuple[str, str]) -> _Output:
        hp = self.prepared(sides)
        self.strategy.decode(self, [hp])
        return self.finish(hp)

    def together(self, pairs: Sequence[tuple[str, str]]) -> list[_Output]:
        prepared = [self.prepared(sides) for sides in pairs]
        self.strategy.decode(self, prepared)
        return [self.finish(hp) for hp in prepared]
