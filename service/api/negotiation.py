"""``Accept`` negotiation for results: JSON (default) or GLB; anything else is 406."""

from __future__ import annotations

from typing import Literal

from service.core.errors import NotAcceptable

GLB = "model/gltf-binary"
JSON = "application/json"

Representation = Literal["json", "glb"]

_OFFERS: list[tuple[str, Representation]] = [(JSON, "json"), (GLB, "glb")]


def _ranges(accept: str) -> list[tuple[str, float]]:
    out = []
    for item in accept.split(","):
        media, *params = (p.strip() for p in item.split(";"))
        q = 1.0
        for param in params:
            key, _, value = param.partition("=")
            if key.strip().lower() == "q":
                try:
                    q = float(value)
                except ValueError:
                    q = 0.0
        if media:
            out.append((media.lower(), q))
    return out


def _quality(offer: str, ranges: list[tuple[str, float]]) -> float:
    """q of the most specific range that matches ``offer`` (RFC 9110 §12.5.1), 0 if none."""
    kind = offer.split("/")[0] + "/*"
    for candidates in ((offer,), (kind,), ("*/*",)):
        qs = [q for media, q in ranges if media in candidates]
        if qs:
            return max(qs)
    return 0.0


def choose(accept: str | None) -> Representation:
    """Pick the representation for an ``Accept`` header (q-values honoured; ties and no header go to JSON)."""
    if not accept or not accept.strip():
        return "json"
    ranges = _ranges(accept)
    scored = [(_quality(offer, ranges), -i, rep) for i, (offer, rep) in enumerate(_OFFERS)]
    q, _, rep = max(scored)
    if q <= 0:
        raise NotAcceptable(f"results are available as {JSON} or {GLB}; the request accepts neither")
    return rep
