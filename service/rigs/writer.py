"""GLB out: a rig with one animation, written so that the Khronos glTF validator reports no errors.

Two entry points:

* :func:`write_animated_glb` re-emits an uploaded rig (glTF/GLB/VRM, or the glTF that FBX converts to) as a
  self-contained GLB with the file's own nodes (the FBX converter's pivot nodes included, which the
  :class:`~service.rigs.scene.Scene` has collapsed: scene node ``i`` is output node ``scene.source_node[i]``,
  posed through ``scene.pivots``), with the file's animations removed and one new LINEAR animation added.
* :func:`write_rig_glb` writes a skinned mesh + joint hierarchy from arrays (the procedural hand generator).

Every geometry accessor is re-encoded from decoded values (float32 attributes, u8/u16 joints, u16/u32
indices, POSITION min/max), which removes a whole class of validator errors at once (strides, sparse data,
stale bounds, quantisation). Repairs are reported in the returned warnings: renormalised skin weights,
merged duplicate joints, normalised normals, dropped external images and the textures that used them,
removed animations.
"""

from __future__ import annotations

import base64
import binascii
import copy
import json
import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from service.rigs._transforms import sign_continuous
from service.rigs.errors import RigError, malformed
from service.rigs.file_animations import FileAnimation, kept_channels, read_file_animations
from service.rigs.gltf_reader import (
    HARMLESS_REQUIRED,
    AccessorReader,
    GltfDocument,
    build_scene,
    merge_duplicate_influences,
    parse_container,
    read_influences,
)
from service.rigs.limits import DEFAULT_LIMITS, ReadLimits
from service.rigs.scene import Scene, Skin

F32, I8, U8, I16, U16, U32 = 5126, 5120, 5121, 5122, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
TEXTURE_KEY = re.compile(r".*Texture$")
_UNBOUNDED = 2**62
FLOAT_ATTRS = re.compile(r"^(POSITION|NORMAL|TANGENT|TEXCOORD_\d+|COLOR_\d+|_[A-Z0-9_]+)$")


class _Bin:
    """One growing binary buffer with its bufferViews and accessors (4-byte aligned)."""

    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def copy(self) -> _Bin:
        """A buffer with the same contents that grows on its own (views and accessors are never changed once
        added, so the lists are copied, not their entries)."""
        out = _Bin()
        out.data, out.views, out.accessors = bytearray(self.data), list(self.views), list(self.accessors)
        return out

    def view(self, raw: bytes, target: int | None = None, stride: int | None = None) -> int:
        self.data += b"\x00" * (-len(self.data) % 4)
        v: dict[str, Any] = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if target is not None:
            v["target"] = target
        if stride is not None:
            v["byteStride"] = stride
        self.views.append(v)
        self.data += raw
        return len(self.views) - 1

    def accessor(
        self,
        arr: NDArray[Any],
        ctype: int,
        atype: str,
        target: int | None = None,
        minmax: bool = False,
        normalized: bool = False,
    ) -> int:
        dtype = {F32: "<f4", I8: "i1", U8: "u1", I16: "<i2", U16: "<u2", U32: "<u4"}[ctype]
        a = np.ascontiguousarray(np.asarray(arr).reshape(len(arr), -1).astype(dtype))
        ncomp = a.shape[1]
        stride = None
        if target == ARRAY_BUFFER and (ncomp * a.dtype.itemsize) % 4:
            # vertex attributes must be 4-byte aligned: pad each element
            width = ncomp * a.dtype.itemsize
            stride = width + (-width % 4)
            padded = np.zeros((len(a), stride), dtype=np.uint8)
            padded[:, :width] = a.view(np.uint8).reshape(len(a), width)
            raw = padded.tobytes()
        else:
            raw = a.tobytes()
        acc: dict[str, Any] = {
            "bufferView": self.view(raw, target, stride),
            "componentType": ctype,
            "count": len(a),
            "type": atype,
        }
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"] = (
                [float(x) for x in a.min(axis=0)] if ctype == F32 else [int(x) for x in a.min(axis=0)]
            )
            acc["max"] = (
                [float(x) for x in a.max(axis=0)] if ctype == F32 else [int(x) for x in a.max(axis=0)]
            )
        self.accessors.append(acc)
        return len(self.accessors) - 1


def pack_glb(gltf: dict[str, Any], bin_data: bytes) -> bytes:
    """GLB container: JSON chunk padded with spaces, BIN chunk padded with zeros."""
    js = json.dumps(gltf, separators=(",", ":"), allow_nan=False).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if bin_data:
        b = bytes(bin_data) + b"\x00" * (-len(bin_data) % 4)
        body += struct.pack("<II", len(b), 0x004E4942) + b
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


TYPE_OF = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


# ---------------------------------------------------------------------------------------------- animation


def _animation_json(
    b: _Bin,
    rotations: Mapping[int, ArrayLike],
    translations: Mapping[int, ArrayLike],
    fps: float,
    n_nodes: int,
    name: str,
    warnings: list[str],
    times: NDArray[np.float64] | None = None,
) -> dict[str, Any] | None:
    """One LINEAR animation of the tracks (node → (T, 4) xyzw / (T, 3)), keyed at ``times (T,)`` seconds, or
    at ``k / fps`` when ``times`` is None; None when there is no track."""
    if times is None and not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive finite number, got {fps!r}")
    tracks: list[tuple[int, str, NDArray[np.float64]]] = []
    lengths: set[int] = set()
    for node, q in sorted(rotations.items()):
        qa = np.asarray(q, dtype=np.float64)
        if qa.ndim != 2 or qa.shape[1] != 4 or len(qa) == 0:
            raise ValueError(f"rotations for node {node} must have shape (T, 4), got {qa.shape}")
        norm = np.linalg.norm(qa, axis=1, keepdims=True)
        if not np.all(np.isfinite(qa)) or np.any(norm < 1e-8):
            raise ValueError(f"rotations for node {node} contain NaN/inf or zero quaternions")
        tracks.append((int(node), "rotation", sign_continuous(qa / norm)))
        lengths.add(len(qa))
    for node, t in sorted(translations.items()):
        ta = np.asarray(t, dtype=np.float64)
        if ta.ndim != 2 or ta.shape[1] != 3 or len(ta) == 0:
            raise ValueError(f"translations for node {node} must have shape (T, 3), got {ta.shape}")
        if not np.all(np.isfinite(ta)):
            raise ValueError(f"translations for node {node} contain NaN/inf")
        tracks.append((int(node), "translation", ta))
        lengths.add(len(ta))
    if not tracks:
        return None
    if len(lengths) != 1:
        raise ValueError(f"all tracks must have the same number of frames, got {sorted(lengths)}")
    for node, _, _ in tracks:
        if not 0 <= node < n_nodes:
            raise ValueError(f"animated node {node} is out of range (the rig has {n_nodes} nodes)")
    frames = lengths.pop()
    if times is None:
        keys = (np.arange(frames, dtype=np.float64) / fps).astype(np.float32)
    elif len(times) != frames:
        raise ValueError(f"{len(times)} key times for tracks of {frames} frames")
    else:
        keys = np.asarray(times, dtype=np.float64).astype(np.float32)
    if not np.all(np.isfinite(keys)) or (frames > 1 and np.any(np.diff(keys) <= 0)):
        raise ValueError("the key times must be finite and strictly increasing as float32 (is fps too high?)")
    t_acc = b.accessor(keys, F32, "SCALAR", minmax=True)
    samplers: list[dict[str, Any]] = []
    channels: list[dict[str, Any]] = []
    for node, path, values in tracks:
        vals = values.astype(np.float32)
        if path == "rotation":  # renormalise after the float32 cast so the validator sees unit quaternions
            vals = (values / np.linalg.norm(values, axis=1, keepdims=True)).astype(np.float32)
        out_acc = b.accessor(vals, F32, TYPE_OF[vals.shape[1]])
        samplers.append({"input": t_acc, "output": out_acc, "interpolation": "LINEAR"})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})
    return {"name": name, "samplers": samplers, "channels": channels}


# ---------------------------------------------------------------------------------------------- re-emit


@dataclass(frozen=True)
class GlbTemplate:
    """An uploaded rig re-emitted for GLB output, without an animation (:func:`glb_template`): what
    :func:`write_animated_glb` adds one to. The same for every clip on that rig, so a worker keeps it; it is
    never changed by writing (each write copies the top-level document and the buffer)."""

    gltf: dict[str, Any]
    bin: _Bin
    warnings: tuple[str, ...]  # the repairs made re-emitting the rig
    nodes: tuple[int, ...] | None = None  # the output node of each scene node; None: the same index
    animations: tuple[FileAnimation, ...] = ()  # the file's animations, on the output's nodes


def glb_template(original: bytes, fmt: str, scene: Scene, limits: ReadLimits = DEFAULT_LIMITS) -> GlbTemplate:
    """Re-emit ``original`` (the file ``scene`` was read from; ``fmt`` its format, ``"fbx"`` re-runs the
    converter) with all of its nodes: where ``scene`` collapsed the converter's pivot nodes, the file's own
    node tree is read again and re-emitted. Raises :class:`RigError` for an unreadable ``original``."""
    warnings: list[str] = []
    if fmt == "fbx":
        from service.rigs.fbx_reader import convert_fbx

        doc = parse_container(convert_fbx(original, limits), limits)
    else:
        doc = parse_container(original, limits)
    source = scene.source_node if scene.pivots is not None else None  # the file's node of each scene node
    try:
        with np.errstate(all="ignore"):
            file_scene = scene if source is None else build_scene(doc, _counted_once(limits), scene.format)
            gltf, b, animations = _reemit(doc, file_scene, limits, warnings)
    except RigError:
        raise
    except (KeyError, TypeError, IndexError, AttributeError, ValueError, OverflowError) as exc:
        raise malformed(exc, "the rig's glTF structure") from None
    nodes = None if source is None else tuple(int(o) for o in source.tolist())
    return GlbTemplate(gltf, b, tuple(warnings), nodes, animations)


def write_animated_glb(
    original: bytes,
    fmt: str,
    scene: Scene,
    rotations: Mapping[int, ArrayLike],
    translations: Mapping[int, ArrayLike] | None = None,
    fps: float = 30.0,
    name: str = "s2h",
    limits: ReadLimits = DEFAULT_LIMITS,
    template: GlbTemplate | None = None,
) -> tuple[bytes, list[str]]:
    """The uploaded rig as a self-contained GLB with one animation.

    ``rotations``: scene node → (T, 4) node-local xyzw quaternions; ``translations``: node → (T, 3) in file
    units; both on the scene's node tree, written onto the file's own nodes (through ``scene.pivots`` where
    the scene collapsed FBX pivot nodes, which the output keeps). Times are ``k / fps`` seconds. ``fmt`` is
    the scene's format (``"fbx"`` re-runs the converter on ``original``). ``template``: :func:`glb_template`
    of the same arguments, if kept from an earlier call (re-emitting the rig is most of the work of a short
    clip's GLB).
    Returns the GLB bytes and the list of repairs made. Raises :class:`ValueError` for bad animation arrays
    and :class:`RigError` for an unreadable ``original``.
    """
    t = glb_template(original, fmt, scene, limits) if template is None else template
    warnings = list(t.warnings)
    if t.animations:
        warnings.append(f"removed the file's {len(t.animations)} existing animation(s)")
    gltf, b = dict(t.gltf), t.bin.copy()  # _finish and the animation change only the top level and the buffer
    n_nodes = len(scene.names)
    if t.nodes is not None:  # scene nodes → the file's nodes
        rotations, translations = _on_file_nodes(scene, t.nodes, rotations, translations or {})
        n_nodes = len(gltf["nodes"])
    anim = _animation_json(b, rotations, translations or {}, fps, n_nodes, name, warnings)
    if anim is not None:
        gltf["animations"] = [anim]
    _finish(gltf, b)
    return pack_glb(gltf, bytes(b.data)), warnings


def write_fixed_animation_glb(
    original: bytes,
    fmt: str,
    scene: Scene,
    animation: int,
    times: ArrayLike,
    rotations: Mapping[int, ArrayLike],
    translations: Mapping[int, ArrayLike] | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
    template: GlbTemplate | None = None,
) -> tuple[bytes, list[str]]:
    """The uploaded rig as a self-contained GLB holding only its stored animation number ``animation`` (in the
    file's order), under its own name, with the channels of the nodes in ``rotations`` / ``translations``
    replaced and every other channel kept exactly (times, values, interpolation, component type; morph
    weights included).

    ``times (K,)``: seconds, strictly increasing; ``rotations``: scene node → (K, 4) node-local xyzw at those
    times; ``translations``: node → (K, 3), file units; on the scene's node tree, as in
    :func:`write_animated_glb` (whose other arguments these are). The new channels are LINEAR.
    Returns the GLB bytes and the repairs made. Raises :class:`ValueError` for bad arrays or an ``animation``
    the file does not have, :class:`RigError` for an unreadable ``original``.
    """
    t = glb_template(original, fmt, scene, limits) if template is None else template
    if not 0 <= animation < len(t.animations):
        raise ValueError(f"animation {animation} is out of range (the file has {len(t.animations)})")
    kept = t.animations[animation]
    warnings = list(t.warnings)
    if len(t.animations) > 1:
        warnings.append(f"removed the file's {len(t.animations) - 1} other animation(s)")
    gltf, b = dict(t.gltf), t.bin.copy()
    n_nodes = len(scene.names)
    if t.nodes is not None:
        rotations, translations = _on_file_nodes(scene, t.nodes, rotations, translations or {})
        n_nodes = len(gltf["nodes"])
    translations = translations or {}
    key_times = np.asarray(times, dtype=np.float64).reshape(-1)
    new = _animation_json(b, rotations, translations, 1.0, n_nodes, "", warnings, times=key_times)
    replaced = {(int(n), "rotation") for n in rotations} | {(int(n), "translation") for n in translations}

    def emit(values: NDArray[Any], ctype: int, atype: str, normalized: bool, minmax: bool) -> int:
        return b.accessor(values, ctype, atype, normalized=normalized, minmax=minmax)

    samplers, channels = kept_channels(kept, replaced, _morph_target_counts(gltf), emit, warnings)
    if new is not None:
        offset = len(samplers)
        samplers += new["samplers"]
        channels += [{**c, "sampler": c["sampler"] + offset} for c in new["channels"]]
    if channels:
        entry: dict[str, Any] = {"samplers": samplers, "channels": channels}
        if kept.name is not None:
            entry["name"] = kept.name
        if kept.extras is not None:
            entry["extras"] = _finite_json(kept.extras)
        gltf["animations"] = [entry]
    _finish(gltf, b)
    return pack_glb(gltf, bytes(b.data)), warnings


def _morph_target_counts(gltf: dict[str, Any]) -> dict[int, int]:
    """Output node → its mesh's morph target count (its first primitive's: the writer keeps them equal)."""
    meshes = gltf.get("meshes") or []
    out: dict[int, int] = {}
    for i, nd in enumerate(gltf["nodes"]):
        if "mesh" in nd and meshes[int(nd["mesh"])]["primitives"]:
            out[i] = len(meshes[int(nd["mesh"])]["primitives"][0].get("targets", []))
    return out


def _counted_once(limits: ReadLimits) -> ReadLimits:
    """``limits`` without the counts the file already passed when ``scene`` was read (a worker reads stored
    rigs with none of them: ``service.tasks.state``)."""
    return replace(
        limits,
        max_nodes=_UNBOUNDED,
        max_vertices=_UNBOUNDED,
        max_faces=_UNBOUNDED,
        max_skin_joints=_UNBOUNDED,
        max_animations=_UNBOUNDED,
        max_keyframes=_UNBOUNDED,
    )


def _on_file_nodes(
    scene: Scene,
    nodes: tuple[int, ...],
    rotations: Mapping[int, ArrayLike],
    translations: Mapping[int, ArrayLike],
) -> tuple[dict[int, ArrayLike], dict[int, ArrayLike]]:
    """The tracks of scene nodes as tracks of the file's nodes ``nodes[i]``, converted through the collapsed
    pivots (:class:`~service.rigs.scene.Pivots`); arrays of the wrong shape go through unchanged, for
    :func:`_animation_json` to refuse."""
    pivots = scene.pivots

    def convert(tracks: Mapping[int, ArrayLike], width: int, rotation: bool) -> dict[int, ArrayLike]:
        out: dict[int, ArrayLike] = {}
        for node, values in tracks.items():
            if not 0 <= int(node) < len(nodes):
                raise ValueError(f"animated node {node} is out of range (the rig has {len(nodes)} nodes)")
            a = np.asarray(values, dtype=np.float64)
            if pivots is not None and int(node) in pivots.moved and a.ndim == 2 and a.shape[1] == width:
                convert = pivots.file_rotations if rotation else pivots.file_translations
                a = convert(np.array([int(node)]), a[None])[0]
            out[nodes[int(node)]] = a
        return out

    return convert(rotations, 4, True), convert(translations, 3, False)


def _reemit(
    doc: GltfDocument, scene: Scene, limits: ReadLimits, warnings: list[str]
) -> tuple[dict[str, Any], _Bin, tuple[FileAnimation, ...]]:
    src = doc.gltf
    acc = AccessorReader(doc, limits)
    b = _Bin()
    n = len(scene.names)
    source = scene.source_node if scene.source_node is not None else np.arange(n)
    src_nodes: list[dict[str, Any]] = src.get("nodes", [])
    old_to_new = {int(o): i for i, o in enumerate(source.tolist())}

    # images → textures → materials (drop images we cannot embed, and every reference to them)
    images, image_map = _images(doc, b, limits, warnings)
    textures, texture_map = _textures(src, image_map, warnings)
    dropped_ext: set[str] = set()
    materials = [_material(m, texture_map, dropped_ext) for m in src.get("materials", []) or []]
    samplers = [_sampler(x) for x in src.get("samplers", []) or []]

    # meshes: every primitive re-encoded; skinned primitives need the skin of the node that uses them
    mesh_skin: dict[int, Skin | None] = {}
    for o, nd in enumerate(src_nodes):
        if isinstance(nd, dict) and "mesh" in nd and o in old_to_new:
            sk = nd.get("skin")
            mesh_skin.setdefault(int(nd["mesh"]), scene.skins[int(sk)] if isinstance(sk, int) else None)
    meshes = []
    for mi, mesh in enumerate(src.get("meshes", []) or []):
        meshes.append(_mesh(mesh, mi, acc, b, mesh_skin.get(mi), materials, warnings))

    # skins: joints renumbered to scene nodes, IBMs re-encoded
    skins = []
    orphan_roots: set[int] = set()  # roots of skins whose joints have no common root: adopted by a new node
    for si, sk in enumerate(scene.skins):
        ibm = np.ascontiguousarray(sk.inverse_bind.transpose(0, 2, 1)).reshape(-1, 16)
        entry: dict[str, Any] = {
            "joints": [int(j) for j in sk.joints],
            "inverseBindMatrices": b.accessor(ibm, F32, "MAT4"),
        }
        src_skin = (src.get("skins") or [])[si]
        if isinstance(src_skin, dict) and isinstance(src_skin.get("name"), str):
            entry["name"] = src_skin["name"]
        root = _common_root(scene, sk.joints)
        if root is not None:
            entry["skeleton"] = root
        else:
            orphan_roots |= {_root_of(scene, int(j)) for j in sk.joints}
        skins.append(entry)

    nodes = []
    for i in range(n):
        o = int(source[i])
        nd = src_nodes[o] if 0 <= o < len(src_nodes) and isinstance(src_nodes[o], dict) else {}
        out: dict[str, Any] = {"name": scene.names[i]}
        for key in ("mesh", "skin"):
            if key in nd:
                out[key] = copy.deepcopy(nd[key])
        if "weights" in nd and "mesh" in out:
            weights = _morph_weights(nd["weights"], meshes[int(out["mesh"])])
            if weights is not None:
                out["weights"] = weights
        if "camera" in nd:
            dropped_ext.add("cameras")
        ext = _vendor_extensions(nd.get("extensions"), dropped_ext)
        if ext:
            out["extensions"] = ext
        if "extras" in nd:
            out["extras"] = _finite_json(nd["extras"])
        t, r, s = scene.rest_translation[i], scene.rest_rotation[i], scene.rest_scale[i]
        if np.any(t != 0):
            out["translation"] = [float(x) for x in t]
        if not np.allclose(r, [0, 0, 0, 1]):
            out["rotation"] = [float(x) for x in r / np.linalg.norm(r)]
        if np.any(s != 1):
            out["scale"] = [float(x) for x in s]
        kids = scene.children(i)
        if kids:
            out["children"] = kids
        if "skin" in out and ("mesh" not in out or not _all_skinned(meshes[int(out["mesh"])])):
            del out["skin"]
        nodes.append(out)

    roots = [i for i in range(n) if scene.parents[i] < 0]
    if orphan_roots:
        warnings.append(
            "a skin's joints had no common root; an identity node 's2h_skin_root' was added above them"
        )
        nodes.append({"name": _fresh_name("s2h_skin_root", scene.names), "children": sorted(orphan_roots)})
        roots = [r for r in roots if r not in orphan_roots] + [len(nodes) - 1]
    # one scene holding every root: skinned meshes and their joints are then always in the same scene
    entry2: dict[str, Any] = {"nodes": roots}
    src_scenes = src.get("scenes") or []
    first = src_scenes[0] if isinstance(src_scenes, list) and src_scenes else None
    if isinstance(first, dict) and isinstance(first.get("name"), str):
        entry2["name"] = first["name"]
    if isinstance(src_scenes, list) and len(src_scenes) > 1:
        warnings.append(f"the file's {len(src_scenes)} scenes were merged into one")
    scenes = [entry2]
    asset: dict[str, Any] = {"version": "2.0", "generator": "s2h writer"}
    if isinstance(src.get("asset"), dict) and isinstance(src["asset"].get("copyright"), str):
        asset["copyright"] = src["asset"]["copyright"]

    gltf: dict[str, Any] = {
        "asset": asset,
        "scene": 0,
        "scenes": scenes,
        "nodes": nodes,
    }
    for key, val in (
        ("meshes", meshes),
        ("skins", skins),
        ("materials", materials),
        ("textures", textures),
        ("images", images),
        ("samplers", samplers),
    ):
        if val:
            gltf[key] = val
    root_ext = _vendor_extensions(src.get("extensions"), dropped_ext)
    if root_ext:
        if old_to_new == {i: i for i in range(len(src_nodes))}:
            gltf["extensions"] = root_ext
        else:
            warnings.append(
                f"document-level extensions {', '.join(sorted(root_ext))} refer to collapsed nodes; "
                "they were dropped"
            )
    if "extras" in src:
        gltf["extras"] = _finite_json(src["extras"])
    for mesh_out in meshes:
        if "weights" in mesh_out and _morph_weights(mesh_out["weights"], mesh_out) is None:
            del mesh_out["weights"]
    if dropped_ext:
        warnings.append(
            "dropped parts the retargeted output does not need and that could not be checked: "
            + ", ".join(sorted(dropped_ext))
        )
    required = [e for e in src.get("extensionsRequired", []) or [] if isinstance(e, str)]
    gltf["extensionsRequired"] = [
        e for e in required if HARMLESS_REQUIRED.match(e) and e != "KHR_mesh_quantization"
    ]
    return gltf, b, read_file_animations(doc, acc, old_to_new)


def _root_of(scene: Scene, i: int) -> int:
    while scene.parents[i] >= 0:
        i = int(scene.parents[i])
    return i


def _fresh_name(base: str, names: Sequence[str]) -> str:
    taken = set(names)
    name, k = base, 0
    while name in taken:
        k += 1
        name = f"{base}.{k}"
    return name


def _all_skinned(mesh_out: dict[str, Any]) -> bool:
    return all("JOINTS_0" in p["attributes"] for p in mesh_out["primitives"])


def _kept_below(old: int, old_to_new: dict[int, int], src_nodes: list[Any]) -> int | None:
    """The kept node for a scene root: itself, or the node a collapsed pivot chain ends at."""
    seen = 0
    while old not in old_to_new and seen < 64:
        nd = src_nodes[old] if 0 <= old < len(src_nodes) else None
        kids = nd.get("children", []) if isinstance(nd, dict) else []
        if len(kids) != 1:
            return None
        old = int(kids[0])
        seen += 1
    return old_to_new.get(old)


def _common_root(scene: Scene, joints: NDArray[np.int64]) -> int | None:
    """Closest common ancestor (or self) of all joints, or None when they have no common root."""

    def chain(i: int) -> list[int]:
        out = []
        while i >= 0:
            out.append(i)
            i = int(scene.parents[i])
        return out[::-1]

    chains = [chain(int(j)) for j in joints]
    root = None
    for level in zip(*chains, strict=False):
        if all(x == level[0] for x in level):
            root = level[0]
        else:
            break
    return root


def _images(
    doc: GltfDocument, b: _Bin, limits: ReadLimits, warnings: list[str]
) -> tuple[list[dict[str, Any]], dict[int, int]]:
    images: list[dict[str, Any]] = []
    mapping: dict[int, int] = {}
    dropped: list[int] = []
    views = doc.gltf.get("bufferViews", []) or []
    for i, img in enumerate(doc.gltf.get("images", []) or []):
        if not isinstance(img, dict):
            continue
        raw: bytes | None = None
        uri = img.get("uri")
        if isinstance(uri, str) and uri.startswith("data:"):
            head, _, payload = uri.partition(",")
            if head.endswith(";base64") and len(payload) * 3 // 4 <= limits.max_data_uri_bytes:
                try:
                    raw = base64.b64decode(payload)
                except (binascii.Error, ValueError):
                    raw = None
        elif isinstance(img.get("bufferView"), int) and 0 <= img["bufferView"] < len(views):
            v = views[img["bufferView"]]
            bi = v.get("buffer", 0)
            if isinstance(bi, int) and 0 <= bi < len(doc.buffers):
                off, ln = int(v.get("byteOffset", 0)), int(v.get("byteLength", 0))
                buf = doc.buffers[bi]
                raw = buf[off : off + ln] if 0 <= off and off + ln <= len(buf) else None
        sniffed = _image_mime(raw) if raw is not None else None
        if raw is None or sniffed is None:
            dropped.append(i)
            continue
        out: dict[str, Any] = {"bufferView": b.view(raw), "mimeType": sniffed}
        if isinstance(img.get("name"), str):
            out["name"] = img["name"]
        mapping[i] = len(images)
        images.append(out)
    if dropped:
        warnings.append(
            f"dropped {len(dropped)} image(s) that are external files or not embedded PNG/JPEG (images "
            f"{', '.join(map(str, dropped[:10]))}{'...' if len(dropped) > 10 else ''}), with the textures "
            "and material slots that used them"
        )
    return images, mapping


def _image_mime(raw: bytes) -> str | None:
    if raw.startswith(b"\x89PNG\r\n\x1a\n"):
        return "image/png"
    if raw.startswith(b"\xff\xd8\xff"):
        return "image/jpeg"
    return None  # webp/ktx2 would need their extensions declared; not worth keeping for retargeting output


def _textures(
    src: dict[str, Any], image_map: dict[int, int], warnings: list[str]
) -> tuple[list[dict[str, Any]], dict[int, int]]:
    textures: list[dict[str, Any]] = []
    mapping: dict[int, int] = {}
    n_samplers = len(src.get("samplers", []) or [])
    for i, tex in enumerate(src.get("textures", []) or []):
        if not isinstance(tex, dict):
            continue
        s = tex.get("source")
        if not isinstance(s, int) or s not in image_map:
            continue
        out: dict[str, Any] = {"source": image_map[s]}
        if isinstance(tex.get("sampler"), int) and 0 <= tex["sampler"] < n_samplers:
            out["sampler"] = tex["sampler"]
        if isinstance(tex.get("name"), str):
            out["name"] = tex["name"]
        mapping[i] = len(textures)
        textures.append(out)
    dropped = len(src.get("textures", []) or []) - len(textures)
    if dropped:
        warnings.append(f"{dropped} texture(s) without a usable image were dropped")
    return textures, mapping


def _finite_json(obj: Any, depth: int = 0) -> Any:
    """A copy of JSON data without non-finite numbers (dropped), cut off below 64 levels."""
    if depth > 64:
        return None
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            c = _finite_json(v, depth + 1)
            if c is not None or v is None:
                out[str(k)] = c
        return out
    if isinstance(obj, list):
        return [c for c in (_finite_json(v, depth + 1) for v in obj) if c is not None]
    return obj


def _vendor_extensions(ext: Any, dropped: set[str]) -> dict[str, Any]:
    """Vendor extensions (VRM, VRMC_*, ...) kept as data; ratified KHR_/EXT_ ones (whose content the validator
    checks and we do not rewrite) are dropped and named in ``dropped``."""
    if not isinstance(ext, dict):
        return {}
    out: dict[str, Any] = {}
    for name, val in ext.items():
        if str(name).startswith(("KHR_", "EXT_")):
            dropped.add(str(name))
        elif isinstance(val, dict):
            out[str(name)] = _finite_json(val)
    return out


def _unit_float(v: Any, lo: float = 0.0, hi: float = 1.0) -> float | None:
    if isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v):
        return float(min(max(v, lo), hi))
    return None


def _factor(v: Any, n: int) -> list[float] | None:
    if isinstance(v, list) and len(v) == n:
        vals = [_unit_float(x) for x in v]
        if all(x is not None for x in vals):
            return [float(x) for x in vals if x is not None]
    return None


def _texinfo(v: Any, texture_map: dict[int, int]) -> dict[str, Any] | None:
    if not isinstance(v, dict):
        return None
    idx = v.get("index")
    if isinstance(idx, bool) or not isinstance(idx, int) or idx not in texture_map:
        return None
    out: dict[str, Any] = {"index": texture_map[idx]}
    tc = v.get("texCoord")
    if isinstance(tc, int) and not isinstance(tc, bool) and 0 <= tc < 8:
        out["texCoord"] = tc
    return out


def _material(m: Any, texture_map: dict[int, int], dropped: set[str]) -> dict[str, Any]:
    """A material rebuilt from its valid core fields (and the few extensions we can check)."""
    out: dict[str, Any] = {}
    if not isinstance(m, dict):
        return out
    if isinstance(m.get("name"), str):
        out["name"] = m["name"]
    pbr_in = m.get("pbrMetallicRoughness")
    if isinstance(pbr_in, dict):
        pbr: dict[str, Any] = {}
        if (f := _factor(pbr_in.get("baseColorFactor"), 4)) is not None:
            pbr["baseColorFactor"] = f
        for key in ("metallicFactor", "roughnessFactor"):
            if (x := _unit_float(pbr_in.get(key))) is not None:
                pbr[key] = x
        for key in ("baseColorTexture", "metallicRoughnessTexture"):
            if (t := _texinfo(pbr_in.get(key), texture_map)) is not None:
                pbr[key] = t
        out["pbrMetallicRoughness"] = pbr
    if (t := _texinfo(m.get("normalTexture"), texture_map)) is not None:
        sc = m["normalTexture"].get("scale")
        if isinstance(sc, int | float) and not isinstance(sc, bool) and np.isfinite(sc):
            t["scale"] = float(sc)
        out["normalTexture"] = t
    if (t := _texinfo(m.get("occlusionTexture"), texture_map)) is not None:
        if (x := _unit_float(m["occlusionTexture"].get("strength"))) is not None:
            t["strength"] = x
        out["occlusionTexture"] = t
    if (t := _texinfo(m.get("emissiveTexture"), texture_map)) is not None:
        out["emissiveTexture"] = t
    if (f := _factor(m.get("emissiveFactor"), 3)) is not None:
        out["emissiveFactor"] = f
    if m.get("alphaMode") in ("OPAQUE", "MASK", "BLEND"):
        out["alphaMode"] = m["alphaMode"]
    if out.get("alphaMode") == "MASK" and (x := _unit_float(m.get("alphaCutoff"), 0.0, 1e9)) is not None:
        out["alphaCutoff"] = x
    if isinstance(m.get("doubleSided"), bool):
        out["doubleSided"] = m["doubleSided"]
    ext_in = m.get("extensions")
    ext: dict[str, Any] = {}
    if isinstance(ext_in, dict):
        sg = ext_in.get("KHR_materials_pbrSpecularGlossiness")
        if isinstance(sg, dict):
            e: dict[str, Any] = {}
            if (f := _factor(sg.get("diffuseFactor"), 4)) is not None:
                e["diffuseFactor"] = f
            if (f := _factor(sg.get("specularFactor"), 3)) is not None:
                e["specularFactor"] = f
            if (x := _unit_float(sg.get("glossinessFactor"))) is not None:
                e["glossinessFactor"] = x
            for key in ("diffuseTexture", "specularGlossinessTexture"):
                if (t := _texinfo(sg.get(key), texture_map)) is not None:
                    e[key] = t
            ext["KHR_materials_pbrSpecularGlossiness"] = e
        if isinstance(ext_in.get("KHR_materials_unlit"), dict):
            ext["KHR_materials_unlit"] = {}
        es = ext_in.get("KHR_materials_emissive_strength")
        if isinstance(es, dict):
            x = _unit_float(es.get("emissiveStrength"), 0.0, 1e9)
            ext["KHR_materials_emissive_strength"] = {} if x is None else {"emissiveStrength": x}
        rest = {k: v for k, v in ext_in.items() if k not in ext}
        ext.update(_vendor_extensions(rest, dropped))
    if ext:
        out["extensions"] = ext
    if "extras" in m:
        out["extras"] = _finite_json(m["extras"])
    return out


def _sampler(x: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if not isinstance(x, dict):
        return out
    allowed = {
        "magFilter": (9728, 9729),
        "minFilter": (9728, 9729, 9984, 9985, 9986, 9987),
        "wrapS": (33071, 33648, 10497),
        "wrapT": (33071, 33648, 10497),
    }
    for key, ok in allowed.items():
        if x.get(key) in ok and not isinstance(x.get(key), bool):
            out[key] = x[key]
    if isinstance(x.get("name"), str):
        out["name"] = x["name"]
    return out


def _morph_weights(w: Any, mesh_out: dict[str, Any]) -> list[float] | None:
    """Morph weights that match the written mesh's target count, else None."""
    counts = {len(p.get("targets", [])) for p in mesh_out["primitives"]}
    if len(counts) != 1 or not isinstance(w, list):
        return None
    (count,) = counts
    if count == 0 or len(w) != count:
        return None
    if not all(isinstance(x, int | float) and not isinstance(x, bool) and np.isfinite(x) for x in w):
        return None
    return [float(x) for x in w]


def _texcoords_needed(obj: Any) -> set[int]:
    """TEXCOORD set indices that a material's texture bindings use (``texCoord``, default 0)."""
    out: set[int] = set()
    if isinstance(obj, dict):
        for key, val in obj.items():
            if TEXTURE_KEY.match(key) and isinstance(val, dict) and "index" in val:
                tc = val.get("texCoord", 0)
                out.add(tc if isinstance(tc, int) else 0)
            out |= _texcoords_needed(val)
    elif isinstance(obj, list):
        for item in obj:
            out |= _texcoords_needed(item)
    return out


def _unit_rows(v: NDArray[np.float64], fallback: Sequence[float]) -> tuple[NDArray[np.float64], int]:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    bad = ~np.isfinite(n[:, 0]) | (n[:, 0] < 1e-12)
    out = np.where(
        bad[:, None],
        np.asarray(fallback, dtype=np.float64)[None, :],
        v / np.where(bad, 1.0, n[:, 0])[:, None],
    )
    return out, int((np.abs(n[:, 0] - 1) > 1e-4).sum())


def _mesh(
    mesh: Any,
    mi: int,
    acc: AccessorReader,
    b: _Bin,
    skin: Skin | None,
    materials: list[Any],
    warnings: list[str],
) -> dict[str, Any]:
    out: dict[str, Any] = {"primitives": []}
    if isinstance(mesh.get("name"), str):
        out["name"] = mesh["name"]
    if isinstance(mesh.get("weights"), list):
        out["weights"] = mesh["weights"]  # checked against the written targets by the caller
    if "extras" in mesh:
        out["extras"] = _finite_json(mesh["extras"])
    for pi, prim in enumerate(mesh.get("primitives", [])):
        what = f"mesh {mi} primitive {pi}"
        mode = prim.get("mode", 4)
        attrs = prim.get("attributes", {})
        if mode != 4 or "POSITION" not in attrs:
            warnings.append(f"{what} (not triangles, or no POSITION) was dropped")
            continue
        pos = acc.read(attrs["POSITION"]).astype(np.float64)
        v = len(pos)
        new_attrs: dict[str, int] = {"POSITION": b.accessor(pos, F32, "VEC3", ARRAY_BUFFER, minmax=True)}
        for key, ai in attrs.items():
            if key == "POSITION" or key.startswith(("JOINTS_", "WEIGHTS_")):
                continue
            if not FLOAT_ATTRS.match(key):
                warnings.append(f"{what} attribute {key!r} is not standard and was dropped")
                continue
            try:
                data = acc.read(ai).astype(np.float64)
            except RigError:
                warnings.append(f"{what} attribute {key} is unreadable and was dropped")
                continue
            if len(data) != v:
                warnings.append(f"{what} attribute {key} has the wrong count and was dropped")
                continue
            if key == "NORMAL":
                if data.shape[1] != 3:
                    continue
                data, fixed = _unit_rows(data, (0.0, 0.0, 1.0))
                if fixed:
                    warnings.append(f"{what}: {fixed} normals were not unit length and were normalised")
            elif key == "TANGENT":
                if data.shape[1] != 4:
                    continue
                xyz, fixed = _unit_rows(data[:, :3], (1.0, 0.0, 0.0))
                data = np.concatenate([xyz, np.where(data[:, 3:] < 0, -1.0, 1.0)], axis=1)
                if fixed:
                    warnings.append(f"{what}: {fixed} tangents were not unit length and were normalised")
            elif key.startswith("COLOR_"):
                if data.shape[1] not in (3, 4):
                    continue
                data = np.clip(data, 0.0, 1.0)
            elif key.startswith("TEXCOORD_") and data.shape[1] != 2:
                continue
            if not np.all(np.isfinite(data)):
                warnings.append(f"{what} attribute {key} has NaN/inf values and was dropped")
                continue
            new_attrs[key] = b.accessor(data, F32, TYPE_OF[data.shape[1]], ARRAY_BUFFER)
        for prefix in ("TEXCOORD_", "COLOR_"):
            k = 0
            while f"{prefix}{k}" in new_attrs:
                k += 1
            gaps = sorted(a for a in new_attrs if a.startswith(prefix) and int(a[len(prefix) :]) >= k)
            for a in gaps:
                del new_attrs[a]
            if gaps:
                warnings.append(f"{what}: {', '.join(gaps)} dropped (the set numbering must be continuous)")
        if skin is not None and "JOINTS_0" in attrs and "WEIGHTS_0" in attrs:
            joints, weights = read_influences(attrs, acc, v, skin, what, warnings)  # merged, renormalised
            w32 = weights.astype(np.float32)
            w32 /= w32.sum(axis=1, keepdims=True)
            jtype = U8 if len(skin.joints) <= 256 else U16
            new_attrs["JOINTS_0"] = b.accessor(joints, jtype, "VEC4", ARRAY_BUFFER)
            new_attrs["WEIGHTS_0"] = b.accessor(w32, F32, "VEC4", ARRAY_BUFFER)
        elif "JOINTS_0" in attrs:
            warnings.append(f"{what} has skin weights but no skinned node uses it; the weights were dropped")
        entry: dict[str, Any] = {"attributes": new_attrs}
        if "indices" in prim:
            idx = acc.read(prim["indices"], normalize=False)[:, 0]
        else:
            idx = np.arange(v, dtype=np.int64)
        idx = idx[: len(idx) - len(idx) % 3]
        if len(idx) == 0:
            warnings.append(f"{what} has no triangles and was dropped")
            continue
        itype = U16 if v < 65535 else U32
        entry["indices"] = b.accessor(idx, itype, "SCALAR", ELEMENT_ARRAY_BUFFER)
        mat = prim.get("material")
        if isinstance(mat, int) and 0 <= mat < len(materials):
            missing = {f"TEXCOORD_{k}" for k in _texcoords_needed(materials[mat])} - set(new_attrs)
            if missing:
                warnings.append(
                    f"{what}: material {mat} needs {', '.join(sorted(missing))}, which the primitive lacks; "
                    "the material was removed from it"
                )
            else:
                entry["material"] = mat
        targets = prim.get("targets")
        if isinstance(targets, list) and targets:
            new_targets = _targets(targets, acc, b, v)
            if new_targets is None:
                warnings.append(f"{what} morph targets are unreadable and were dropped")
            else:
                entry["targets"] = new_targets
        out["primitives"].append(entry)
    has_joints = ["JOINTS_0" in p["attributes"] for p in out["primitives"]]
    if skin is not None and any(has_joints) and not all(has_joints):
        warnings.append(f"mesh {mi}: primitives without skin weights were bound to the skin's first joint")
        for p, ok in zip(out["primitives"], has_joints, strict=True):
            if not ok:
                count = b.accessors[p["attributes"]["POSITION"]]["count"]
                w = np.zeros((count, 4))
                w[:, 0] = 1.0
                p["attributes"]["JOINTS_0"] = b.accessor(np.zeros((count, 4)), U8, "VEC4", ARRAY_BUFFER)
                p["attributes"]["WEIGHTS_0"] = b.accessor(w, F32, "VEC4", ARRAY_BUFFER)
    if len({len(p.get("targets", [])) for p in out["primitives"]}) > 1:
        warnings.append(f"mesh {mi} primitives have different morph target counts; the targets were dropped")
        for p in out["primitives"]:
            p.pop("targets", None)
    if not out["primitives"]:
        warnings.append(f"mesh {mi} had no usable primitive; a degenerate placeholder triangle was written")
        tri = np.zeros((3, 3))
        tri[1, 0] = tri[2, 1] = 1e-6
        out["primitives"].append(
            {
                "attributes": {"POSITION": b.accessor(tri, F32, "VEC3", ARRAY_BUFFER, minmax=True)},
                "indices": b.accessor(np.arange(3), U16, "SCALAR", ELEMENT_ARRAY_BUFFER),
            }
        )
    return out


def _targets(targets: list[Any], acc: AccessorReader, b: _Bin, v: int) -> list[dict[str, int]] | None:
    """Morph targets re-encoded (POSITION/NORMAL/TANGENT deltas), or None when any of them is unusable."""
    decoded: list[dict[str, NDArray[np.float64]]] = []
    for target in targets:
        if not isinstance(target, dict):
            return None
        d: dict[str, NDArray[np.float64]] = {}
        for key, ai in target.items():
            if key not in ("POSITION", "NORMAL", "TANGENT"):
                continue
            try:
                arr = acc.read(ai).astype(np.float64)
            except RigError:
                return None
            if arr.shape != (v, 3) or not np.all(np.isfinite(arr)):
                return None
            d[key] = arr
        if not d:
            return None
        decoded.append(d)
    return [
        {k: b.accessor(arr, F32, "VEC3", ARRAY_BUFFER, minmax=k == "POSITION") for k, arr in d.items()}
        for d in decoded
    ]


def _finish(gltf: dict[str, Any], b: _Bin) -> None:
    gltf["accessors"] = b.accessors
    gltf["bufferViews"] = b.views
    gltf["buffers"] = [{"byteLength": len(b.data) + (-len(b.data) % 4)}]
    used = sorted(_extensions_in(gltf))
    required = [e for e in gltf.pop("extensionsRequired", []) if e in used]
    if used:
        gltf["extensionsUsed"] = used
    if required:
        gltf["extensionsRequired"] = required
    for key in ("accessors", "bufferViews"):
        if not gltf[key]:
            del gltf[key]
    if not b.data:
        del gltf["buffers"]


def _extensions_in(obj: Any) -> set[str]:
    found: set[str] = set()
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k == "extensions" and isinstance(v, dict):
                found.update(str(x) for x in v)
            if k not in ("extras",):
                found |= _extensions_in(v)
    elif isinstance(obj, list):
        for item in obj:
            found |= _extensions_in(item)
    return found


# ---------------------------------------------------------------------------------------------- from arrays


def write_rig_glb(
    *,
    names: Sequence[str],
    parents: ArrayLike,
    translations: ArrayLike,
    rotations: ArrayLike,
    scales: ArrayLike | None = None,
    vertices: ArrayLike | None = None,
    faces: ArrayLike | None = None,
    joints: ArrayLike | None = None,
    weights: ArrayLike | None = None,
    normals: ArrayLike | None = None,
    animation_rotations: Mapping[int, ArrayLike] | None = None,
    animation_translations: Mapping[int, ArrayLike] | None = None,
    fps: float = 30.0,
    animation_name: str = "s2h",
    mesh_name: str = "mesh",
) -> bytes:
    """A skinned rig from arrays, as GLB bytes.

    ``names (J,)``, ``parents (J,)`` (-1 for roots, no cycles), node-local rest ``translations (J, 3)``,
    ``rotations (J, 4)`` xyzw and ``scales (J, 3)`` (default ones). Optional mesh in **world rest** space:
    ``vertices (V, 3)``, ``faces (F, 3)``, ``joints (V, 4)`` node indices, ``weights (V, 4)`` (renormalised),
    ``normals (V, 3)``; it is bound to a skin over all J nodes (IBMs = inverse world rest) on an extra root
    node called ``mesh_name``. Optional animation as in :func:`write_animated_glb` (node → (T, 4) / (T, 3)).
    Raises :class:`ValueError` on inconsistent arrays.
    """
    from service.rigs._transforms import trs_to_matrix
    from service.rigs.scene import compute_world, topological_order

    nj = len(names)
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    t = np.asarray(translations, dtype=np.float64).reshape(nj, 3)
    r = np.asarray(rotations, dtype=np.float64).reshape(nj, 4)
    s = np.ones((nj, 3)) if scales is None else np.asarray(scales, dtype=np.float64).reshape(nj, 3)
    if par.shape != (nj,) or np.any(par >= nj) or np.any(par < -1):
        raise ValueError("parents must have one entry per name, each -1 or a valid node index")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(r)) and np.all(np.isfinite(s))):
        raise ValueError("rest transforms contain NaN/inf")
    rn = np.linalg.norm(r, axis=1, keepdims=True)
    if np.any(rn < 1e-8):
        raise ValueError("rest rotations contain zero quaternions")
    r = r / rn
    kids: dict[int, list[int]] = {}  # glTF children lists, and the roots under -1
    for i, p in enumerate(par.tolist()):
        kids.setdefault(p, []).append(i)
    order = topological_order(par)
    if len(order) != nj:
        raise ValueError("parents contain a cycle")
    world = compute_world(par, trs_to_matrix(t, r, s), order)

    b = _Bin()
    nodes: list[dict[str, Any]] = []
    for i in range(nj):
        nd: dict[str, Any] = {"name": str(names[i])}
        if np.any(t[i] != 0):
            nd["translation"] = [float(x) for x in t[i]]
        if not np.allclose(r[i], [0, 0, 0, 1]):
            nd["rotation"] = [float(x) for x in r[i]]
        if np.any(s[i] != 1):
            nd["scale"] = [float(x) for x in s[i]]
        if kids.get(i):
            nd["children"] = kids[i]
        nodes.append(nd)
    roots = list(kids.get(-1, []))
    gltf: dict[str, Any] = {"asset": {"version": "2.0", "generator": "s2h writer"}, "scene": 0}
    if vertices is not None:
        if faces is None or joints is None or weights is None:
            raise ValueError("a mesh needs vertices, faces, joints and weights")
        verts = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        v = len(verts)
        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        j = np.asarray(joints, dtype=np.int64).reshape(v, -1)
        w = np.asarray(weights, dtype=np.float64).reshape(v, -1)
        if j.shape != w.shape or j.shape[1] > 4:
            raise ValueError("joints and weights must both be (V, k) with k ≤ 4")
        if j.shape[1] < 4:
            j = np.pad(j, ((0, 0), (0, 4 - j.shape[1])))
            w = np.pad(w, ((0, 0), (0, 4 - w.shape[1])))
        if v == 0 or len(f) == 0 or f.min() < 0 or f.max() >= v:
            raise ValueError("faces must index the vertices")
        if j.min() < 0 or j.max() >= nj:
            raise ValueError("joints must be node indices")
        if not (np.all(np.isfinite(verts)) and np.all(np.isfinite(w))):
            raise ValueError("vertices/weights contain NaN/inf")
        w = np.maximum(w, 0)
        j, w = merge_duplicate_influences(j, w)
        sums = w.sum(axis=1)
        w[sums <= 0] = [1.0, 0.0, 0.0, 0.0]
        w32 = (w / w.sum(axis=1, keepdims=True)).astype(np.float32)
        w32 /= w32.sum(axis=1, keepdims=True)
        attrs = {"POSITION": b.accessor(verts, F32, "VEC3", ARRAY_BUFFER, minmax=True)}
        if normals is not None:
            nrm, _ = _unit_rows(np.asarray(normals, dtype=np.float64).reshape(v, 3), (0.0, 0.0, 1.0))
            attrs["NORMAL"] = b.accessor(nrm, F32, "VEC3", ARRAY_BUFFER)
        attrs["JOINTS_0"] = b.accessor(j, U8 if nj <= 256 else U16, "VEC4", ARRAY_BUFFER)
        attrs["WEIGHTS_0"] = b.accessor(w32, F32, "VEC4", ARRAY_BUFFER)
        prim = {
            "attributes": attrs,
            "indices": b.accessor(f.reshape(-1), U16 if v < 65535 else U32, "SCALAR", ELEMENT_ARRAY_BUFFER),
        }
        ibm = np.linalg.inv(world)
        ibm[:, 3] = [0.0, 0.0, 0.0, 1.0]
        ibm_acc = b.accessor(np.ascontiguousarray(ibm.transpose(0, 2, 1)).reshape(-1, 16), F32, "MAT4")
        skin: dict[str, Any] = {"joints": list(range(nj)), "inverseBindMatrices": ibm_acc}
        if len(roots) == 1:
            skin["skeleton"] = roots[0]
        mesh_label = mesh_name if mesh_name not in set(names) else f"{mesh_name}.mesh"
        nodes.append({"name": mesh_label, "mesh": 0, "skin": 0})
        roots.append(len(nodes) - 1)
        gltf["meshes"] = [{"name": mesh_label, "primitives": [prim]}]
        gltf["skins"] = [skin]
    gltf["scenes"] = [{"nodes": roots}]
    gltf["nodes"] = nodes
    warnings: list[str] = []
    anim = _animation_json(
        b, animation_rotations or {}, animation_translations or {}, fps, nj, animation_name, warnings
    )
    if anim is not None:
        gltf["animations"] = [anim]
    _finish(gltf, b)
    return pack_glb(gltf, bytes(b.data))
