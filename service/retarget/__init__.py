"""Retargeting: motions in, target node-local rotations out (spec §12); see :func:`pipeline.retarget`."""

from service.retarget.errors import RetargetInputError
from service.retarget.motion import Motion
from service.retarget.pipeline import MODES, RetargetResult, retarget
from service.retarget.rig import Rig, RigHand, rig_from_record

__all__ = [
    "MODES",
    "Motion",
    "RetargetInputError",
    "RetargetResult",
    "Rig",
    "RigHand",
    "retarget",
    "rig_from_record",
]
