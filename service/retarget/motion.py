"""A motion clip as the API receives it: glTF node-local rotations per node, (x, y, z, w), at ``fps``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from service.retarget.errors import RetargetInputError

Array = NDArray[np.float64]

#: the highest frame rate a motion may have (1/s). The refinements' temporal windows are sized in frames,
#: ``seconds × fps`` (``service.geometry.refine.smooth_corrections``): unbounded, an absurd rate on a short
#: clip asks for gigabytes (fps 1e9 on 30 frames: 67 GiB) before a frame is solved. 1000 fps covers the
#: fastest motion capture in use; a 3000-frame clip at that rate smooths in gathers of ≈ 55 MB.
MAX_FPS = 1000.0


@dataclass(frozen=True)
class Motion:
    """``rotations``: node name → (T, 4) float64 unit quaternions, xyzw, glTF node-local; 0 < ``fps`` ≤
    :data:`MAX_FPS` (1/s).

    Nodes that are not listed stay at their rest rotation.
    """

    fps: float
    rotations: dict[str, Array]

    @property
    def frames(self) -> int:
        """T, the number of frames (1 for a clip that lists no node)."""
        return next(iter(self.rotations.values())).shape[0] if self.rotations else 1

    @classmethod
    def parse(cls, fps: float, rotations: Mapping[str, Sequence[Sequence[float]] | Array]) -> Motion:
        """Validate and normalise a motion; raises :class:`RetargetInputError` naming the problem.

        The tracks are checked and normalised as one ``(nodes, T, 4)`` block (a few numpy calls instead of
        ≈ 8 per node); only a motion that fails is checked node by node, to name the track at fault.
        """
        if not np.isfinite(fps) or fps <= 0:
            raise RetargetInputError(f"fps must be a finite number > 0, got {fps!r}")
        if fps > MAX_FPS:
            raise RetargetInputError(f"fps must be at most {MAX_FPS:g}, got {fps:g}")
        try:
            block = np.stack([np.asarray(q, dtype=np.float64) for q in rotations.values()])
        except (TypeError, ValueError):  # no tracks, ragged or not numeric: named below
            block = None
        if block is not None and block.ndim == 3 and block.shape[1] > 0 and block.shape[2] == 4:
            norms = np.sqrt(np.einsum("nti,nti->nt", block, block))  # not finite if any component is not
            if np.all(np.isfinite(norms)) and np.all(norms >= 1e-6):
                block /= norms[..., None]
                return cls(fps=float(fps), rotations=dict(zip(rotations, block, strict=True)))
        return cls._parse_by_node(fps, rotations)

    @classmethod
    def _parse_by_node(cls, fps: float, rotations: Mapping[str, Sequence[Sequence[float]] | Array]) -> Motion:
        parsed: dict[str, Array] = {}
        frames: int | None = None
        for name, values in rotations.items():
            try:
                q = np.asarray(values, dtype=np.float64)
            except (TypeError, ValueError):
                raise RetargetInputError(f"rotations[{name!r}] is not a numeric (T, 4) array") from None
            if q.ndim != 2 or q.shape[1] != 4 or q.shape[0] == 0:
                raise RetargetInputError(
                    f"rotations[{name!r}] must have shape (T, 4), T >= 1, (x, y, z, w); got {list(q.shape)}"
                )
            if frames is None:
                frames = q.shape[0]
            elif q.shape[0] != frames:
                raise RetargetInputError(
                    f"every node needs the same number of frames: rotations[{name!r}] has {q.shape[0]}, "
                    f"others have {frames}"
                )
            if not np.all(np.isfinite(q)):
                raise RetargetInputError(f"rotations[{name!r}] contains NaN or infinite values")
            norms = np.linalg.norm(q, axis=1)
            if np.any(norms < 1e-6):
                raise RetargetInputError(f"rotations[{name!r}] contains zero-length quaternions")
            parsed[name] = q / norms[:, None]
        return cls(fps=float(fps), rotations=parsed)
