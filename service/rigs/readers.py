"""``read_rig(data, filename)``: one entry point for every accepted rig format, dispatched by content."""

from __future__ import annotations

from pathlib import PurePosixPath, PureWindowsPath

from service.rigs.errors import UnsupportedFormatError
from service.rigs.gltf_reader import GLB_MAGIC, read_gltf
from service.rigs.limits import DEFAULT_LIMITS, ReadLimits
from service.rigs.pivots import collapse_assimp_pivots
from service.rigs.scene import Scene

FBX_BINARY_MAGIC = b"Kaydara FBX Binary  \x00"


def sniff_format(data: bytes, filename: str | None = None) -> str:
    """``"glb"``, ``"gltf"``, ``"vrm"`` or ``"fbx"`` from the bytes (magic first, file extension second)."""
    ext = _extension(filename)
    head = data[:64]
    if head[:4] == GLB_MAGIC:
        return "vrm" if ext == ".vrm" else "glb"
    if head.startswith(FBX_BINARY_MAGIC):
        return "fbx"
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if text.startswith(b"{"):
        return "gltf"
    if (text.startswith(b";") and b"FBX" in data[:256]) or (ext == ".fbx" and b"FBXHeader" in data[:4096]):
        return "fbx"
    raise UnsupportedFormatError(
        "the upload is not a GLB, glTF (JSON), VRM or FBX file (unrecognised content"
        + (f"; file extension {ext!r}" if ext else "")
        + ")"
    )


def read_rig(data: bytes, filename: str | None = None, limits: ReadLimits = DEFAULT_LIMITS) -> Scene:
    """Parse an uploaded rig into a :class:`Scene`. Raises :class:`~service.rigs.errors.RigError` subclasses.

    ``filename`` is only a hint (``.vrm`` marks a VRM even without the extension block); it is never opened.
    """
    fmt = sniff_format(data, filename)
    if fmt == "fbx":
        from service.rigs.fbx_reader import read_fbx

        fbx_scene: Scene = read_fbx(data, limits)
        return fbx_scene
    return collapse_assimp_pivots(read_gltf(data, limits, fmt="vrm" if fmt == "vrm" else None))


def _extension(filename: str | None) -> str:
    if not filename:
        return ""
    name = PureWindowsPath(PurePosixPath(filename).name).name
    suffix = PurePosixPath(name).suffix.lower()
    return suffix[:16]
