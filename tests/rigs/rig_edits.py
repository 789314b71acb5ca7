"""Edit a fixture rig's node tree (glTF or GLB bytes in, the same format out): the partial and degenerate
hands of docs/rigs.md ("Partial hands", "Zero-length bones") made from real rigs.

* :func:`move_out`: a chain (a node and its subtree) reparented to the scene root, its world transforms kept:
  still named, still skinned, no longer below the wrist (a four- or three-finger hand);
* :func:`move_onto`: a node moved onto another's position (its rotation, its children's world transforms and
  its skin binding kept): a zero-length bone, such as a thumb metacarpal on its proximal (Leap-style).
"""

from __future__ import annotations

import base64
import json
import struct
from typing import Any

import numpy as np

from tests.rigs.gltf_factory import pack_glb, split_glb


def _load(data: bytes) -> tuple[dict[str, Any], bytes | None, bool]:
    if data[:4] == b"glTF":
        gltf, bin_chunk = split_glb(data)
        return gltf, bin_chunk, True
    return json.loads(data), None, False


def _dump(gltf: dict[str, Any], bin_chunk: bytes | None, glb: bool) -> bytes:
    return pack_glb(gltf, bin_chunk) if glb else json.dumps(gltf).encode()


def _quat_matrix(q: list[float]) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _matrix_quat(m: np.ndarray) -> list[float]:
    from service.geometry.quat import matrix_to_quat

    return [float(v) for v in matrix_to_quat(m)]


def _local(node: dict[str, Any]) -> np.ndarray:
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
    out = np.eye(4)
    out[:3, :3] = _quat_matrix(node.get("rotation", [0, 0, 0, 1])) * np.array(node.get("scale", [1, 1, 1]))
    out[:3, 3] = node.get("translation", [0, 0, 0])
    return out


def _set_local(node: dict[str, Any], m: np.ndarray) -> None:
    node.pop("matrix", None)
    scale = np.linalg.norm(m[:3, :3], axis=0)
    node["translation"] = [float(v) for v in m[:3, 3]]
    node["rotation"] = _matrix_quat(m[:3, :3] / scale)
    node["scale"] = [float(v) for v in scale]


def _parents(gltf: dict[str, Any]) -> list[int]:
    parents = [-1] * len(gltf["nodes"])
    for i, node in enumerate(gltf["nodes"]):
        for c in node.get("children", []):
            parents[c] = i
    return parents


def _world(gltf: dict[str, Any]) -> list[np.ndarray]:
    parents = _parents(gltf)
    out: list[np.ndarray | None] = [None] * len(parents)

    def get(i: int) -> np.ndarray:
        w = out[i]
        if w is None:
            local = _local(gltf["nodes"][i])
            w = local if parents[i] < 0 else get(parents[i]) @ local
            out[i] = w
        return w

    return [get(i) for i in range(len(parents))]


def _index(gltf: dict[str, Any], name: str) -> int:
    return next(i for i, n in enumerate(gltf["nodes"]) if n.get("name") == name)


def move_out(data: bytes, names: list[str]) -> bytes:
    """``data`` with each named node (and its subtree) moved to the scene root, world transforms kept."""
    gltf, bin_chunk, glb = _load(data)
    world = _world(gltf)
    parents = _parents(gltf)
    for name in names:
        i = _index(gltf, name)
        p = parents[i]
        if p >= 0:
            gltf["nodes"][p]["children"].remove(i)
            if not gltf["nodes"][p]["children"]:
                del gltf["nodes"][p]["children"]
        _set_local(gltf["nodes"][i], world[i])
        gltf["scenes"][gltf.get("scene", 0)]["nodes"].append(i)
    return _dump(gltf, bin_chunk, glb)


def _buffer(gltf: dict[str, Any], bin_chunk: bytes | None, index: int) -> bytearray:
    uri = gltf["buffers"][index].get("uri")
    if uri is None:
        assert bin_chunk is not None
        return bytearray(bin_chunk)
    return bytearray(base64.b64decode(uri.split(",", 1)[1]))


def move_onto(data: bytes, name: str, onto: str) -> bytes:
    """``data`` with node ``name`` moved to node ``onto``'s world position: its world rotation and scale, its
    children's world transforms and the rest pose of its skin kept (its inverse bind matrix follows it)."""
    gltf, bin_chunk, glb = _load(data)
    world = _world(gltf)
    parents = _parents(gltf)
    i, j = _index(gltf, name), _index(gltf, onto)
    new = world[i].copy()
    new[:3, 3] = world[j][:3, 3]
    parent = np.eye(4) if parents[i] < 0 else world[parents[i]]
    _set_local(gltf["nodes"][i], np.linalg.inv(parent) @ new)
    for c in gltf["nodes"][i].get("children", []):
        _set_local(gltf["nodes"][c], np.linalg.inv(new) @ world[c])
    buffers: dict[int, bytearray] = {}
    for skin in gltf.get("skins", []):
        if i not in skin["joints"] or "inverseBindMatrices" not in skin:
            continue
        acc = gltf["accessors"][skin["inverseBindMatrices"]]
        view = gltf["bufferViews"][acc["bufferView"]]
        buf = buffers.setdefault(view["buffer"], _buffer(gltf, bin_chunk, view["buffer"]))
        k = skin["joints"].index(i)
        at = view.get("byteOffset", 0) + acc.get("byteOffset", 0) + 64 * k
        old_ibm = np.array(struct.unpack_from("<16f", buf, at)).reshape(4, 4).T
        # the vertices bound to it stay where they are: IBM' = inv(new) @ world_old @ IBM
        ibm = np.linalg.inv(new) @ world[i] @ old_ibm
        struct.pack_into("<16f", buf, at, *ibm.T.reshape(-1))
    for b, buf in buffers.items():
        if gltf["buffers"][b].get("uri") is None:
            bin_chunk = bytes(buf)
        else:
            gltf["buffers"][b]["uri"] = (
                "data:application/octet-stream;base64," + base64.b64encode(buf).decode()
            )
    return _dump(gltf, bin_chunk, glb)


def insert_above(data: bytes, name: str, new: str) -> bytes:
    """``data`` with a new node ``new`` between node ``name`` and its parent, at ``name``'s rest transform
    (``name`` then sits on it: a zero-length bone), unskinned."""
    gltf, bin_chunk, glb = _load(data)
    parents = _parents(gltf)
    i = _index(gltf, name)
    node = gltf["nodes"][i]
    k = len(gltf["nodes"])
    inserted = {"name": new, "children": [i]}
    _set_local(inserted, _local(node))
    gltf["nodes"].append(inserted)
    _set_local(node, np.eye(4))
    p = parents[i]
    siblings = gltf["nodes"][p]["children"] if p >= 0 else gltf["scenes"][gltf.get("scene", 0)]["nodes"]
    siblings[siblings.index(i)] = k
    return _dump(gltf, bin_chunk, glb)


def rename(data: bytes, names: dict[str, str]) -> bytes:
    """``data`` with nodes renamed (old name → new name)."""
    gltf, bin_chunk, glb = _load(data)
    for node in gltf["nodes"]:
        if node.get("name") in names:
            node["name"] = names[node["name"]]
    return _dump(gltf, bin_chunk, glb)
