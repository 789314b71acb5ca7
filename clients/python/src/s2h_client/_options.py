"""``RetargetOptions``: how the service retargets a clip, shared by ``retarget`` and ``submit_job`` of both
clients (the fields are declared here once, and so is the part of the request body they make)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypedDict

from s2h_client._models import FramePolicy, Mode, Side

if TYPE_CHECKING:  # typing.Unpack is 3.11+; typing_extensions comes with pydantic
    from typing_extensions import Unpack

__all__ = ["RetargetFields", "RetargetOptions"]


@dataclass(frozen=True, kw_only=True)
class RetargetOptions:
    """The options of a retarget request, reusable across calls: ``retarget(src, dst, clip, options=opts)``.

    ``mode``: ``"asrn"`` (the network), ``"tbs_copy"``, ``"copy"`` or ``"direction_copy"``. ``hands`` maps
    source side → target side. ``frame_policy`` (mode asrn): ``"native"`` runs the network on the clip's
    frames, ``"resample"`` at its 5 fps training rate and slerps back. ``anatomical_clamp`` /
    ``keep_contacts`` / ``semantic_refinement`` (mode asrn): the service's decode-side limit clamp, contact
    refinement and choice of start with its semantic pass (the service's default: all on;
    ``semantic_refinement=False`` is the faster setting). ``target_animation``: the name or index of an
    animation stored in the target rig's file (``Rig.animations``) whose fingers to fix in place: the
    answer is that animation with the retargeted fingers at its key times (``RetargetResult.times``), every
    other channel kept. ``None`` leaves a field to the service's default (it is not sent).
    """

    mode: Mode = "asrn"
    hands: Mapping[Side, Side] | None = None
    frame_policy: FramePolicy | None = None
    anatomical_clamp: bool | None = None
    keep_contacts: bool | None = None
    semantic_refinement: bool | None = None
    target_animation: str | int | None = None

    def replace(self, **fields: Unpack[RetargetFields]) -> RetargetOptions:
        """A copy with ``fields`` changed (an unknown name raises ``TypeError``)."""
        return dataclasses.replace(self, **fields) if fields else self

    def body(self) -> dict[str, Any]:
        """The request members these options set, in field order: the mode and every field not ``None``."""
        body: dict[str, Any] = {}
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if value is not None or field.name == "mode":  # the mode is always sent
                body[field.name] = dict(value) if isinstance(value, Mapping) else value
        return body


class RetargetFields(TypedDict, total=False):
    """:class:`RetargetOptions`' fields as keywords: ``retarget(src, dst, clip, mode="copy")``."""

    mode: Mode
    hands: Mapping[Side, Side] | None
    frame_policy: FramePolicy | None
    anatomical_clamp: bool | None
    keep_contacts: bool | None
    semantic_refinement: bool | None
    target_animation: str | int | None


def resolve(options: RetargetOptions | None, fields: RetargetFields) -> RetargetOptions:
    """``options`` (default: :class:`RetargetOptions`) with the keywords given alongside it applied on top."""
    return (RetargetOptions() if options is None else options).replace(**fields)
