"""FBX reader (placeholder until the assimp-based converter lands)."""

from __future__ import annotations

from service.rigs.errors import UnsupportedFormatError
from service.rigs.limits import DEFAULT_LIMITS, ReadLimits
from service.rigs.scene import Scene


def read_fbx(data: bytes, limits: ReadLimits = DEFAULT_LIMITS) -> Scene:
    """FBX bytes → Scene."""
    raise UnsupportedFormatError("FBX uploads are not supported yet")
