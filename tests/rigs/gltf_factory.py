"""Build small glTF/GLB files in code (a valid skinned rig to start from, and hostile variants of it)."""

from __future__ import annotations

import base64
import copy
import json
import struct
from typing import Any

import numpy as np


def pack_glb(gltf: dict[str, Any], bin_chunk: bytes | None) -> bytes:
    """A GLB container: header, JSON chunk (space-padded), optional BIN chunk (zero-padded)."""
    js = json.dumps(gltf, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if bin_chunk is not None:
        b = bin_chunk + b"\x00" * (-len(bin_chunk) % 4)
        body += struct.pack("<II", len(b), 0x004E4942) + b
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def split_glb(data: bytes) -> tuple[dict[str, Any], bytes | None]:
    """Inverse of :func:`pack_glb` for well-formed input."""
    jlen = struct.unpack_from("<I", data, 12)[0]
    gltf = json.loads(data[20 : 20 + jlen])
    rest = data[20 + jlen :]
    bin_chunk = rest[8 : 8 + struct.unpack_from("<I", rest, 0)[0]] if len(rest) >= 8 else None
    return gltf, bin_chunk


class _Bin:
    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def add(
        self, arr: np.ndarray, ctype: int, atype: str, target: int | None = None, minmax: bool = False
    ) -> int:
        self.data += b"\x00" * (-len(self.data) % 4)
        raw = np.ascontiguousarray(arr).tobytes()
        view: dict[str, Any] = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        self.views.append(view)
        self.data += raw
        acc: dict[str, Any] = {
            "bufferView": len(self.views) - 1,
            "componentType": ctype,
            "count": len(arr),
            "type": atype,
        }
        if minmax:
            a2 = np.asarray(arr).reshape(len(arr), -1)
            acc["min"] = a2.min(axis=0).tolist()
            acc["max"] = a2.max(axis=0).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1


def minimal_rig() -> tuple[dict[str, Any], bytes]:
    """A 3-joint chain (root → a → b) skinning a 4-triangle strip along +Y, bind pose = rest pose."""
    b = _Bin()
    ys = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    pos = np.array([[x, y, 0.0] for y in ys for x in (-0.1, 0.1)], dtype=np.float32)
    faces = []
    for k in range(len(ys) - 1):
        i = 2 * k
        faces += [i, i + 1, i + 2, i + 1, i + 3, i + 2]
    idx = np.array(faces, dtype=np.uint16)
    joints = np.zeros((len(pos), 4), dtype=np.uint8)
    joints[:, 0] = np.minimum((pos[:, 1] // 0.75).astype(np.uint8), 2)
    weights = np.zeros((len(pos), 4), dtype=np.float32)
    weights[:, 0] = 1.0
    normals = np.tile(np.array([0, 0, 1], dtype=np.float32), (len(pos), 1))
    joint_world_y = np.array([0.0, 0.75, 1.5])
    ibm = np.tile(np.eye(4, dtype=np.float32), (3, 1, 1))
    ibm[:, 1, 3] = -joint_world_y
    ibm_cm = np.ascontiguousarray(ibm.transpose(0, 2, 1)).reshape(3, 16)  # column-major
    a_pos = b.add(pos, 5126, "VEC3", 34962, minmax=True)
    a_nrm = b.add(normals, 5126, "VEC3", 34962)
    a_j = b.add(joints, 5121, "VEC4", 34962)
    a_w = b.add(weights, 5126, "VEC4", 34962)
    a_idx = b.add(idx, 5123, "SCALAR", 34963)
    a_ibm = b.add(ibm_cm, 5126, "MAT4")
    gltf: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": "s2h tests"},
        "scene": 0,
        "scenes": [{"nodes": [0, 3]}],
        "nodes": [
            {"name": "root", "children": [1]},
            {"name": "a", "translation": [0.0, 0.75, 0.0], "children": [2]},
            {"name": "b", "translation": [0.0, 0.75, 0.0]},
            {"name": "skinned", "mesh": 0, "skin": 0},
        ],
        "meshes": [
            {
                "name": "strip",
                "primitives": [
                    {
                        "attributes": {"POSITION": a_pos, "NORMAL": a_nrm, "JOINTS_0": a_j, "WEIGHTS_0": a_w},
                        "indices": a_idx,
                    }
                ],
            }
        ],
        "skins": [{"joints": [0, 1, 2], "inverseBindMatrices": a_ibm, "skeleton": 0}],
        "accessors": b.accessors,
        "bufferViews": b.views,
        "buffers": [{"byteLength": len(b.data)}],
    }
    return gltf, bytes(b.data)


def minimal_glb() -> bytes:
    gltf, data = minimal_rig()
    return pack_glb(gltf, data)


def minimal_gltf_json(gltf: dict[str, Any] | None = None, data: bytes | None = None) -> bytes:
    """The same rig as glTF JSON with the buffer embedded as a base64 data: URI."""
    if gltf is None or data is None:
        gltf, data = minimal_rig()
    g = copy.deepcopy(gltf)
    g["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    return json.dumps(g).encode()
