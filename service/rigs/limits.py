"""Configurable read limits for uploaded rigs; each one is answered with :class:`RigLimitError`."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ReadLimits:
    """Upper bounds on what one uploaded rig may contain; the API builds one from its settings."""

    max_file_bytes: int = 256 * 1024 * 1024
    max_json_bytes: int = 32 * 1024 * 1024
    max_json_depth: int = 64
    #: JSON values (an upper bound: the ``{``, ``[`` and ``,`` bytes), counted before the JSON is parsed, so
    #: that what a parse holds in memory is bounded (≈ 100 B per value) whatever the bytes spell
    max_json_values: int = 1_000_000
    max_data_uri_bytes: int = 128 * 1024 * 1024  # decoded size of one base64 data: URI
    max_nodes: int = 20_000
    max_vertices: int = 4_000_000  # all meshes together
    max_faces: int = 8_000_000  # all meshes together
    max_accessor_elements: int = 16_000_000  # one accessor, counted in components
    max_skin_joints: int = 200_000  # all skins together
    max_animations: int = 256
    max_keyframes: int = 20_000_000  # all animation samplers together, counted in components
    fbx_timeout_s: float = 60.0


DEFAULT_LIMITS = ReadLimits()
