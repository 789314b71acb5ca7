"""A motion clip as the API receives it: glTF node-local rotations per node, (x, y, z, w), at ``fps``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from service.retarget.errors import RetargetInputError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Motion:
    """``rotations``: node name → (T, 4) float64 unit quaternions, xyzw, glTF node-local; ``fps`` > 0 (1/s).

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
        """Validate and normalise a motion; raises :class:`RetargetInputError` naming the problem."""
        if not np.isfinite(fps) or fps <= 0:
            raise RetargetInputError(f"fps must be a finite number > 0, got {fps!r}")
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
