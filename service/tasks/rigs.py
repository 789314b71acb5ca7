"""Worker tasks on rigs: registration (parse, map, annotate) and frame overrides."""

from __future__ import annotations

from typing import Any

from service.core.errors import InvalidInput
from service.rigs.limits import ReadLimits
from service.rigs.register import RigRecord, apply_override, register_rig
from service.tasks.state import WorkerState


def register(
    state: WorkerState, data: bytes, filename: str | None, limits: ReadLimits | None = None
) -> dict[str, Any]:
    """Parse, map, annotate: ``{"record": RigRecord.to_json(), "format": ...}``. Raises RigError (4xx)."""
    record = register_rig(data, filename, limits)
    record_json = record.to_json()
    return {"record": record_json, "format": getattr(record, "format", None) or record_json.get("format")}


def override(
    state: WorkerState, record_json: dict[str, Any], overrides: dict[str, dict[str, float]]
) -> dict[str, Any]:
    """Apply ``{side: {finger: splay_rotation_deg}}`` in order; returns the new record JSON."""
    record = RigRecord.from_json(record_json)
    for side, fingers in overrides.items():
        if side not in record.hands:
            present = ", ".join(sorted(record.hands)) or "none"
            raise InvalidInput(f"overrides.{side}: the rig has no {side} hand (hands: {present})")
        for finger, degrees in fingers.items():
            try:
                record = apply_override(record, side, finger, degrees)
            except (KeyError, ValueError) as exc:
                raise InvalidInput(f"overrides.{side}.{finger}: {exc}") from None
    result: dict[str, Any] = record.to_json()
    return result
