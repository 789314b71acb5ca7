"""Stored rows → wire dicts (``Rig``, ``Job``). The record layout is ``RigRecord.to_json()``'s."""

from __future__ import annotations

from typing import Any

from service.store import JobRow, RigRow

FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def _hand(value: Any) -> dict[str, Any] | None:
    """A record hand (``HandRecord.to_dict()``) as the wire ``Hand``.

    The record keeps fingers in hand order (middle, ring, pinky, index, thumb) with ``tbs_frames``
    (5, 4, 3, 3) in the same order; the wire keys them by finger name. A hand annotated partly from the mesh
    and partly from the skeleton (record ``"mixed"``) is reported as ``"mesh"``; each finger's own mode is in
    the record. Fingers the hand lacks are left out of ``fingers`` and named in ``missing_fingers``.
    """
    if not isinstance(value, dict):
        return None
    fingers = value.get("fingers") or []
    frames = value.get("tbs_frames") or []
    by_name = {
        f["name"]: (f, frames[i] if i < len(frames) else None)
        for i, f in enumerate(fingers)
        if not f.get("absent")  # a finger the hand lacks (service.rigs.partial): listed as missing
    }
    annotation = value.get("annotation")
    return {
        "wrist": value.get("wrist"),
        "missing_fingers": [n for n in FINGERS if any(f["name"] == n and f.get("absent") for f in fingers)],
        "fingers": {n: [*by_name[n][0]["joints"], by_name[n][0]["tip"]] for n in FINGERS if n in by_name},
        "tip_source": {n: by_name[n][0]["tip_source"] for n in FINGERS if n in by_name},
        "annotation": annotation if annotation in ("mesh", "skeleton", "override") else "mesh",
        "tbs_frames": {n: by_name[n][1] for n in FINGERS if n in by_name},
        "hand_size": value.get("hand_size"),
        "shape": value.get("shape"),
        "overrides": {
            n: {"splay_rotation_deg": by_name[n][0]["annotation"]["splay_rotation_deg"]}
            for n in FINGERS
            if n in by_name and (by_name[n][0].get("annotation") or {}).get("mode") == "override"
        },
    }


def rig_view(row: RigRow) -> dict[str, Any]:
    record = row.record
    hands = record.get("hands") or {}
    return {
        "id": row.id,
        "name": row.name,
        "format": record.get("format", row.format),
        "created_at": row.created_at,
        "hands": {"left": _hand(hands.get("left")), "right": _hand(hands.get("right"))},
        "animations": list(record.get("animations", [])),
        "warnings": [str(w) for w in record.get("warnings", [])],
    }


def job_view(row: JobRow) -> dict[str, Any]:
    out: dict[str, Any] = {
        "id": row.id,
        "status": row.status,
        "created_at": row.created_at,
        "updated_at": row.updated_at,
    }
    if row.frames is not None:
        out["frames"] = row.frames
    if row.error is not None:
        out["error"] = row.error
    if row.status == "succeeded":
        out["result"] = f"/v1/jobs/{row.id}/result"
    return out
