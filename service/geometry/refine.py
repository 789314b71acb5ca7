"""Contact-preserving refinement of a retargeted hand (beyond the paper; method-spec §9 proposes an optional
optimisation pass initialised from the network's output).

The network keeps what a hand means on average: its semantic losses (§6.2) weigh every pair of joints. A
pinch, though, is one pair at a near-zero distance, and a few millimetres of error open it. This pass works on
the frames where such a pair exists and solves, per frame, by damped Gauss–Newton (Levenberg–Marquardt) on the
45 TBS Euler angles (§6.3), for the target pose whose contact distances (:mod:`service.geometry.contact`,
σ units of each hand) follow the source's:

* a pair nearer than ``near`` σ in the source is pulled to the source's distance (fully below ``near``/2,
  fading out towards ``near``, so a contact that starts or ends does not make the pose jump); pairs with the
  thumb may use another ``near_thumb``. A real pinch touches skin to skin, its joint centres a finger's
  thickness apart (0.13–0.19 σ in the godot-xr-hand fixture's Pinch and OK poses), and a start may hold such
  a pair far apart: ``near`` reaches well beyond that. The closer the pair, the more its error counts
  (∝ 1 / (d + 0.15 σ));
* a pair nearer in the result than in the source (up to ``near``) is pushed back out: no invented contacts;
* a weak prior (``prior``) keeps the other degrees of freedom at the starting pose;
* every angle stays inside the given bounds (:func:`service.geometry.metrics.limit_bounds`);
* the corrections are then smoothed over time (:func:`smooth_corrections`, 0.05 s), across frames of the
  same motion only: solved frame by frame, a contact that starts would make the fingers pop.

Frames without near pairs are returned unchanged; the frames that have one cost up to ``iterations`` damped
Gauss–Newton steps (each an FK pass and the involved pair distances), solved frame by frame in the compiled
kernel (:mod:`service.geometry.contact_solver`; CHANGELOG.md has the figures). Several hands (a
clip's two) can be refined together (:func:`refine_hands`): their frames share the batches, each posed on its
own hand. On motion faster than ``key_fps``, :func:`constrain_hands` solves key frames first and starts the
others from the keys' interpolated corrections (a warm start that keeps more contacts than the network's pose
does).

:func:`constrain_tbs` runs the decode-side steps in order: the choice of start (the network's pose or
another, by the ASM cost), the limit clamp, the semantic pass (:mod:`service.geometry.semantic`) and this
one; :func:`constrain_hands` does so for several hands.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from service.geometry.contact import CONTACT_PAIRS, posed_pair_distances
from service.geometry.contact_objective import ContactTerms
from service.geometry.contact_solver import LMSettings, solve_contacts
from service.geometry.conventions import BoolArray, FloatArray, IntArray, check_shape
from service.geometry.hand import HandModel
from service.geometry.kinematics import hands_of
from service.geometry.metrics import PLAUSIBLE_LIMITS, euler_to_tbs, limit_angles, limit_bounds
from service.geometry.semantic import (
    SemanticRefinement,
    asm_cost,
    interpolate_keys,
    key_frames,
    optimise_asm,
)

__all__ = [
    "ContactRefinement",
    "HandToConstrain",
    "best_starts",
    "constrain_hands",
    "constrain_tbs",
    "refine_contacts",
    "refine_hands",
    "smooth_corrections",
]


@dataclass(frozen=True)
class ContactRefinement:
    """Settings of :func:`refine_contacts`.

    Attributes:
        near: σ units; source pairs nearer than this are kept: well past the skin-contact threshold
            (:data:`~service.geometry.skin_contact.SKIN_CONTACT_THRESHOLD`), so that a result whose
            start holds the pair apart is still pulled in, and a near-contact is not closed.
        near_thumb: the same for the thumb's pairs with the other fingers (pinches, the OK ring).
        iterations: Levenberg–Marquardt iterations (the pull from ``near`` takes more than a few).
        key_fps: in :func:`constrain_hands`, key frames per second solved first (:func:`refine_hands`);
            clips at this rate or slower have every frame solved from the network's pose.
        prior: weight of ``Σ (θ − θ₀)²`` (radians²) against the squared distance errors (σ²).
        damping: initial LM damping (×10 after a rejected step, ÷3 after an accepted one).
        smooth_seconds: the corrections are smoothed over time with a Gaussian of this standard deviation
            (:func:`smooth_corrections`; per-frame solutions alone pop where a contact starts or ends).
        same_pose: radians of source motion between two frames at which they stop being smoothed together.
    """

    near: float = 0.6
    near_thumb: float = 0.6
    iterations: int = 32
    key_fps: float = 10.0
    prior: float = 1e-2
    damping: float = 1e-2
    smooth_seconds: float = 0.05
    same_pose: float = 0.2

    def pair_near(self) -> FloatArray:
        """``(115,)`` the ``near`` distance of every :data:`~service.geometry.contact.CONTACT_PAIRS` entry."""
        return np.where(_THUMB_PAIRS, self.near_thumb, self.near)


_THUMB_PAIRS = np.array(["thumb" in label and "anchor" not in label for label in CONTACT_PAIRS])
"""``(115,) bool``: the thumb's pairs with another finger (tip–tip or tip–phalanx)."""


def smooth_corrections(
    delta: ArrayLike, src_angles: ArrayLike, fps: float, seconds: float, same_pose: float
) -> FloatArray:
    """Temporal smoothing of per-frame angle corrections, across frames of the same motion only.

    A Gaussian of ``seconds`` (standard deviation) over time, each neighbour weighted down by how far the
    source pose moved between the two frames (``exp(−(max angle change / same_pose)²)``), so a clip of
    unrelated poses, one per frame, is not blended, while a contact that starts fades in instead of popping.

    Args:
        delta: ``(T, 5, 3, 3) float64`` corrections (radians; 0 where a frame was not refined).
        src_angles: ``(T, 5, 3, 3) float64`` the source's TBS Euler angles.
        fps: frames per second of the clip.
        seconds: the Gaussian's standard deviation in seconds (≤ half a frame: no smoothing).
        same_pose: radians of source motion between two frames at which their weight falls to 1/e.

    Returns:
        ``(T, 5, 3, 3) float64``.
    """
    d = check_shape(delta, "T 5 3 3", "delta")
    a = check_shape(src_angles, "T 5 3 3", "src_angles")
    width = seconds * fps
    if width < 0.5 or len(d) < 2:
        return d
    reach = int(np.ceil(3 * width))
    # only frames within reach of a correction get one (the others stay 0): the sums run over those alone
    corrected = np.any(d != 0.0, axis=(1, 2, 3)).astype(np.float64)
    frames = np.flatnonzero(np.convolve(corrected, np.ones(2 * reach + 1))[reach : reach + len(d)] > 0)
    k = np.arange(-reach, reach + 1)
    out = np.zeros_like(d)
    for start in range(0, len(frames), _SMOOTH_BLOCK):  # (frames × window) gathers of bounded size
        t = frames[start : start + _SMOOTH_BLOCK]
        src = t[:, None] + k  # (n, window)
        inside = (src >= 0) & (src < len(d))
        src = np.clip(src, 0, len(d) - 1)
        moved = np.abs(a[src] - a[t][:, None]).max(axis=(2, 3, 4))
        w = np.where(inside, np.exp(-0.5 * (k / width) ** 2 - (moved / same_pose) ** 2), 0.0)
        out[t] = np.einsum("nk,nkfjc->nfjc", w, d[src]) / w.sum(axis=1)[:, None, None, None]
    return out


_SMOOTH_BLOCK = 512  # frames smoothed at once


def refine_contacts(
    model: HandModel,
    angles: ArrayLike,
    src_distances: ArrayLike,
    bounds: tuple[ArrayLike, ArrayLike],
    settings: ContactRefinement = ContactRefinement(),
) -> FloatArray:
    """Move the target's fingers so that its contact distances follow the source's (module docstring).

    Args:
        model: the target hand.
        angles: ``(T, 5, 3, 3) float64`` the target's TBS Euler angles (twist, bend, splay; radians), e.g.
            :func:`service.geometry.metrics.limit_angles` of the network's output.
        src_distances: ``(T, 115) float64`` the source's :func:`service.geometry.contact.pair_distances`
            (σ_A units; mirror-invariant, so a mirrored source needs no conversion).
        bounds: ``(low, high)``, each ``(5, 3, 3)`` or ``(T, 5, 3, 3)`` radians; ``angles`` must lie inside.
        settings: :class:`ContactRefinement`.

    Returns:
        ``(T, 5, 3, 3) float64`` refined angles (unchanged in frames without near pairs).
    """
    return refine_hands([(model, angles, src_distances, bounds)], settings)[0]


def refine_hands(
    hands: Sequence[tuple[HandModel, ArrayLike, ArrayLike, tuple[ArrayLike, ArrayLike]]],
    settings: ContactRefinement = ContactRefinement(),
    keys: Sequence[IntArray] | None = None,
) -> list[FloatArray]:
    """:func:`refine_contacts` of several hands (``(model, angles, src_distances, bounds)`` each, e.g. a
    clip's two): their frames with near pairs are solved in batches of :data:`_CHUNK` frames, a hand's last
    partial batch shared with the next hand's (a short clip's two hands: one solver call, over the pairs
    either involves).

    With ``keys`` (per hand, e.g. :func:`~service.geometry.semantic.key_frames`), the key frames among them
    and the first and last of each run of such frames are solved first; the others then start from their
    given angles plus the keys' corrections interpolated (their prior stays at the given angles). On 30 fps
    validation clips this warm start kept more contacts than solving every frame from the given angles
    (CHANGELOG.md)."""
    near = settings.pair_near()
    problems = [_Problem.of(*hand, near=near) for hand in hands]
    active = [np.flatnonzero(np.any(p.involved, axis=1)) for p in problems]
    if keys is None:
        _solve_all(problems, active, settings)
        return [p.solved for p in problems]
    runs = [np.split(a, np.flatnonzero(np.diff(a) > 1) + 1) if a.size else [] for a in active]
    first = [
        np.union1d(np.intersect1d(a, k), [f for run in r for f in (run[0], run[-1])]).astype(np.int64)
        for a, k, r in zip(active, keys, runs, strict=True)
    ]
    _solve_all(problems, first, settings)
    for p, solved, r in zip(problems, first, runs, strict=True):
        for run in r:  # the keys' corrections, interpolated along each run, start the other frames
            is_key = np.isin(run, solved)
            if is_key.all():
                continue
            delta = interpolate_keys(
                np.flatnonzero(is_key), p.solved[run[is_key]] - p.angles[run[is_key]], len(run)
            )
            f = run[~is_key]
            p.solved[f] = np.clip(p.angles[f] + delta[~is_key], p.low[f], p.high[f])
    _solve_all(problems, [np.setdiff1d(a, f) for a, f in zip(active, first, strict=True)], settings)
    return [p.solved for p in problems]


def _solve_all(problems: list[_Problem], frames: list[IntArray], settings: ContactRefinement) -> None:
    """Solve ``frames[h]`` of every hand ``h`` in batches of :data:`_CHUNK` frames (a hand's last partial
    batch shared with the next hand's), from ``solved`` into ``solved``."""
    batches: list[list[tuple[int, IntArray]]] = []  # (hand, its frames) per batch
    for h, idx_h in enumerate(frames):
        for piece in _pieces(idx_h):
            part = (h, piece)
            if batches and sum(len(i) for _, i in batches[-1]) + len(part[1]) <= _CHUNK:
                batches[-1].append(part)
            else:
                batches.append([part])
    for batch in batches:
        solved = _solve_batch(problems, batch, settings)
        ends = np.cumsum([len(idx) for _, idx in batch])
        for (h, idx), end in zip(batch, ends, strict=True):
            problems[h].solved[idx] = solved[end - len(idx) : end]


def _pieces(idx: IntArray) -> list[IntArray]:
    """``idx`` in pieces of :data:`_CHUNK` frames, a last piece of less than half that joined to the one
    before (the batching of the numpy solver that came before the kernel, kept because a batch's frames
    watch the pairs involved anywhere in it, so that changing it would change results)."""
    starts = list(range(0, idx.size, _CHUNK))
    if len(starts) > 1 and idx.size - starts[-1] < _CHUNK // 2:
        starts.pop()
    return np.split(idx, starts[1:]) if idx.size else []


@dataclass(frozen=True)
class _Problem:
    """One hand's contact refinement: the start pose and prior ``angles (T, 5, 3, 3)``, ``solved`` (a copy of
    it, each frame's start and then its solution), the source's ``d_src (T, 115)``, the bounds
    ``low``/``high (T, 5, 3, 3)`` and the pairs ``involved (T, 115)`` in each frame (near in the source, or
    nearer in the start pose than in the source)."""

    model: HandModel
    angles: FloatArray
    solved: FloatArray
    d_src: FloatArray
    low: FloatArray
    high: FloatArray
    involved: BoolArray

    @classmethod
    def of(
        cls,
        model: HandModel,
        angles: ArrayLike,
        src_distances: ArrayLike,
        bounds: tuple[ArrayLike, ArrayLike],
        near: FloatArray,
    ) -> _Problem:
        ang = check_shape(angles, "T 5 3 3", "angles")
        d = check_shape(src_distances, f"{len(ang)} 115", "src_distances")
        low, high = (np.broadcast_to(np.asarray(b, dtype=np.float64), ang.shape) for b in bounds)
        d0 = posed_pair_distances(model, ang)
        return cls(model, ang, ang.copy(), d, low, high, (d < near) | (d0 < np.minimum(d, near)))


_CHUNK = 256  # frames solved together (with the union of their involved pairs)


def _solve_batch(
    problems: list[_Problem], batch: list[tuple[int, IntArray]], settings: ContactRefinement
) -> FloatArray:
    """Levenberg–Marquardt on the frames ``idx`` of each ``(hand, idx)`` in ``batch``, in that order
    (:func:`~service.geometry.contact_solver.solve_contacts`): from ``solved``, the prior towards ``angles``,
    over the pairs involved anywhere in the batch. Each frame has its own damping and leaves once an accepted
    step gains less than :data:`_CONVERGED` (σ²) or :data:`_RELATIVE` of its cost."""

    def rows(name: str) -> Any:
        return np.concatenate([getattr(problems[h], name)[idx] for h, idx in batch])

    pairs = np.flatnonzero(np.any(rows("involved"), axis=0))  # only these can have residuals here
    return solve_contacts(
        [p.model for p in problems],
        np.concatenate([np.full(len(i), h) for h, i in batch]),
        rows("solved"),
        rows("angles"),
        (rows("low"), rows("high")),
        rows("d_src")[:, pairs],
        pairs,
        settings.pair_near()[pairs],
        LMSettings(settings.iterations, settings.prior, settings.damping, _CONVERGED, _RELATIVE),
    )


_CONVERGED = 1e-7
_RELATIVE = 0.01  # ... or less than this fraction of its cost


@dataclass(frozen=True)
class HandToConstrain:
    """One retargeted hand for :func:`constrain_hands`: the per-hand arguments of :func:`constrain_tbs`."""

    Q: ArrayLike
    model: HandModel
    source_tbs: ArrayLike
    source_distances: ArrayLike
    source_asm: ArrayLike | None = None
    starts: tuple[ArrayLike, ...] = ()  # other (T, 5, 3, 3, 3) candidates for Q, chosen per frame by ASM cost


def constrain_tbs(
    Q: ArrayLike,
    model: HandModel,
    source_tbs: ArrayLike,
    source_distances: ArrayLike,
    *,
    fps: float,
    clamp: bool = True,
    contacts: ContactRefinement | None = ContactRefinement(),
    semantics: SemanticRefinement | None = None,
    source_asm: ArrayLike | None = None,
) -> FloatArray:
    """The decode-side steps on a retargeted hand, in the target's own TBS space, in this order: the limit
    clamp, the semantic refinement, the contact refinement.

    Args:
        Q: ``(T, 5, 3, 3, 3) float64`` the target's TBS rotations (e.g. the network's decoded output).
        model: the target hand.
        source_tbs: ``(T, 5, 3, 3, 3) float64`` the source's TBS rotations on the target's side (mirrored
            for a mirrored pair).
        source_distances: ``(T, 115) float64`` the source's contact distances (σ_A units).
        fps: the clip's frame rate (1/s), for the temporal smoothing of the corrections.
        clamp: keep every angle inside :data:`~service.geometry.metrics.PLAUSIBLE_LIMITS`, widened where the
            source leaves them (:func:`~service.geometry.metrics.limit_bounds`).
        contacts: the contact refinement's settings (``None``: off).
        semantics: the semantic refinement's settings (:mod:`service.geometry.semantic`; ``None``: off).
        source_asm: ``(T, 1740)`` the source's flat ASM on the target's side; needed by ``semantics``.

    Returns:
        ``(T, 5, 3, 3, 3) float64`` (``Q`` itself when all are off).
    """
    hand = HandToConstrain(Q, model, source_tbs, source_distances, source_asm)
    return constrain_hands([hand], fps=fps, clamp=clamp, contacts=contacts, semantics=semantics)[0]


def constrain_hands(
    hands: Sequence[HandToConstrain],
    *,
    fps: float,
    clamp: bool = True,
    contacts: ContactRefinement | None = ContactRefinement(),
    semantics: SemanticRefinement | None = None,
) -> list[FloatArray]:
    """:func:`constrain_tbs` of a clip's hands; the semantic and the contact refinement each solve the frames
    of all hands together (one solver loop for a short clip's two hands instead of two)."""
    qs = [check_shape(h.Q, "T 5 3 3 3", "Q") for h in hands]
    if not clamp and contacts is None and semantics is None and not any(h.starts for h in hands):
        return qs
    # the frame-by-frame steps on every hand's frames at once (a short clip's two hands: half the calls)
    split = np.cumsum([len(q) for q in qs])[:-1]
    src = limit_angles(_joined([np.asarray(h.source_tbs, dtype=np.float64) for h in hands]))
    src_angles = np.split(src, split)
    # the semantic pass's key frames, where the start is chosen too (every frame without the pass)
    key_fps, same_pose = (semantics.key_fps, semantics.same_pose) if semantics else (np.inf, np.inf)
    keys = [key_frames(a, fps, key_fps, same_pose) for a in src_angles]
    start = _joined([_start_angles(h, q, k) for h, q, k in zip(hands, qs, keys, strict=True)])
    low, high = limit_bounds(PLAUSIBLE_LIMITS, allow_angles=src)  # the limits, widened where the source goes
    if clamp:
        start = np.clip(start, low, high)
    else:  # ... and wherever the start goes: the solves never make a joint worse
        low, high = np.minimum(low, start), np.maximum(high, start)
    bounds = list(zip(np.split(low, split), np.split(high, split), strict=True))
    angles = np.split(start, split)
    if semantics is not None or contacts is not None:

        def smoothed(
            solved: list[FloatArray], step: SemanticRefinement | ContactRefinement
        ) -> list[FloatArray]:
            return [
                _smoothed(angles[i], solved[i], src_angles[i], bounds[i], fps, step)
                for i in range(len(hands))
            ]

        if semantics is not None:
            near = None if contacts is None else contacts.pair_near()
            solved = _optimise_hands(hands, angles, bounds, keys, semantics, near)
            angles = smoothed(solved, semantics)
        if contacts is not None:
            problems = [
                (h.model, a, h.source_distances, b) for h, a, b in zip(hands, angles, bounds, strict=True)
            ]
            keys = [key_frames(a, fps, contacts.key_fps, contacts.same_pose) for a in src_angles]
            angles = smoothed(refine_hands(problems, contacts, keys), contacts)
    final = _joined(angles)
    return np.split(euler_to_tbs(final[..., 0], final[..., 1], final[..., 2]), split)


def _start_angles(hand: HandToConstrain, Q: FloatArray, keys: IntArray) -> FloatArray:
    """The decode-side steps' starting angles ``(T, 5, 3, 3)``: at each key frame, whichever of ``Q`` and
    ``hand.starts`` lies nearest the source's ASM (:func:`best_starts`); between keys, ``Q`` plus the keys'
    differences from it interpolated, so that a clip never jumps from one start to another."""
    angles = limit_angles(Q)
    if not hand.starts:
        return angles
    candidates = np.stack([Q[keys], *(check_shape(q, "T 5 3 3 3", "start")[keys] for q in hand.starts)])
    best = best_starts(hand, candidates, keys)
    chosen = limit_angles(candidates[best, np.arange(len(keys))])
    delta = np.remainder(chosen - angles[keys] + np.pi, 2 * np.pi) - np.pi  # the shorter way round
    out: FloatArray = angles + interpolate_keys(keys, delta, len(angles))
    return out


def best_starts(hand: HandToConstrain, candidates: ArrayLike, keys: IntArray) -> IntArray:
    """Which of the candidate starts ``(S, K, 5, 3, 3, 3)`` (TBS rotations at the key frames ``keys (K,)``)
    lies nearest the source's ASM at each key (the cost the semantic pass minimises,
    :func:`~service.geometry.semantic.asm_cost`): ``(K,)`` indices into the candidates."""
    if hand.source_asm is None:
        raise ValueError("choosing a start needs source_asm")
    src_asm = np.asarray(hand.source_asm, dtype=np.float64)[keys]
    costs = np.stack([asm_cost(hand.model, c, src_asm) for c in np.asarray(candidates)])
    out: IntArray = np.argmin(costs, axis=0)
    return out


def _joined(arrays: Sequence[FloatArray]) -> FloatArray:
    """The arrays concatenated on their first axis (one array as it is)."""
    return arrays[0] if len(arrays) == 1 else np.concatenate(arrays)


def _optimise_hands(
    hands: Sequence[HandToConstrain],
    angles: list[FloatArray],
    bounds: list[tuple[FloatArray, FloatArray]],
    keys: list[IntArray],
    settings: SemanticRefinement,
    near: FloatArray | None,
) -> list[FloatArray]:
    """:func:`~service.geometry.semantic.optimise_asm` of several hands' key frames ``keys``
    (:func:`~service.geometry.semantic.key_frames`) in one solve, the corrections interpolated in between."""
    if any(h.source_asm is None for h in hands):
        raise ValueError("the semantic refinement needs source_asm")
    model = hands_of([h.model for h in hands], np.repeat(np.arange(len(hands)), [len(k) for k in keys]))
    low, high = (np.concatenate([b[j][k] for b, k in zip(bounds, keys, strict=True)]) for j in (0, 1))
    start = np.concatenate([a[k] for a, k in zip(angles, keys, strict=True)])
    src = np.concatenate(
        [np.asarray(h.source_asm, dtype=np.float64)[k] for h, k in zip(hands, keys, strict=True)]
    )
    terms = None
    if near is not None and settings.contact_weight > 0:
        d_src = np.concatenate([np.asarray(h.source_distances)[k] for h, k in zip(hands, keys, strict=True)])
        terms = ContactTerms(d_src, near, settings.contact_weight)
    solved = optimise_asm(model, start, src, (low, high), settings.iterations, contacts=terms)[0]
    deltas = np.split(solved - start, np.cumsum([len(k) for k in keys])[:-1])
    return [a + interpolate_keys(k, d, len(a)) for a, k, d in zip(angles, keys, deltas, strict=True)]


def _smoothed(
    ang: FloatArray,
    solved: FloatArray,
    src_angles: FloatArray,
    bounds: tuple[FloatArray, FloatArray],
    fps: float,
    step: SemanticRefinement | ContactRefinement,
) -> FloatArray:
    """``ang`` plus the temporally smoothed corrections ``solved − ang`` (:func:`smooth_corrections`), inside
    the bounds."""
    delta = smooth_corrections(solved - ang, src_angles, fps, step.smooth_seconds, step.same_pose)
    out: FloatArray = np.clip(ang + delta, *bounds)
    return out
