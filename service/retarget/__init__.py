"""Retargeting: motions in, target node-local rotations out (spec §12); see :func:`pipeline.retarget`."""

from service.retarget.errors import RetargetInputError
from service.retarget.motion import Motion
from service.retarget.pipeline import MODES, RetargetResult, Rig, RigHand, retarget

__all__ = ["MODES", "Motion", "RetargetInputError", "RetargetResult", "Rig", "RigHand", "retarget"]
