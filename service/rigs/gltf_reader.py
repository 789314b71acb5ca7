"""glTF 2.0 / GLB / VRM reader: bytes → :class:`~service.rigs.scene.Scene`, never trusting the file.

The container (GLB chunks, JSON) is parsed here, not by pygltflib, so that every length, offset, count and
index is checked against what the upload really holds before anything is allocated. Nothing an upload points
to is ever opened: buffers must be embedded (GLB ``BIN`` chunk or ``data:`` URI), images are never read.
"""

from __future__ import annotations

import base64
import binascii
import json
import re
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from service.rigs._transforms import decompose, trs_to_matrix
from service.rigs.errors import (
    ExternalReferenceError,
    RigError,
    RigFormatError,
    RigLimitError,
    UnsupportedExtensionError,
    malformed,
)
from service.rigs.limits import DEFAULT_LIMITS, ReadLimits
from service.rigs.scene import (
    Animation,
    RigFormat,
    Scene,
    Skin,
    SkinnedMesh,
    Track,
    compute_world,
    topological_order,
    unique_names,
)

GLB_MAGIC = b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942

COMPONENT_DTYPES: dict[int, str] = {
    5120: "<i1",
    5121: "<u1",
    5122: "<i2",
    5123: "<u2",
    5125: "<u4",
    5126: "<f4",
}
NORMALIZE_DIV: dict[int, float] = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
TYPE_COMPONENTS: dict[str, int] = {
    "SCALAR": 1,
    "VEC2": 2,
    "VEC3": 3,
    "VEC4": 4,
    "MAT2": 4,
    "MAT3": 9,
    "MAT4": 16,
}

#: required extensions that do not change how geometry, skins or animation are decoded
HARMLESS_REQUIRED = re.compile(
    r"^(KHR_mesh_quantization|KHR_texture_transform|KHR_texture_basisu|KHR_materials_\w+|KHR_lights_punctual"
    r"|EXT_texture_webp|EXT_texture_avif|VRM|VRMC_\w+)$"
)
#: compression extensions refused by name even when only "used"
COMPRESSION = ("KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression")


@dataclass
class GltfDocument:
    """The parsed container: JSON dict, decoded buffers and the container kind."""

    gltf: dict[str, Any]
    buffers: list[bytes]
    container: str  # "glb" | "gltf"
    warnings: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------- container


def parse_container(data: bytes, limits: ReadLimits = DEFAULT_LIMITS) -> GltfDocument:
    """GLB or glTF JSON bytes → JSON + embedded buffers. Raises :class:`RigError` subclasses."""
    if len(data) > limits.max_file_bytes:
        raise RigLimitError(f"the file is {len(data)} bytes; the limit is {limits.max_file_bytes}")
    warnings: list[str] = []
    bin_chunk: bytes | None = None
    if data[:4] == GLB_MAGIC:
        container = "glb"
        json_bytes, bin_chunk = _split_glb(data)
    else:
        container = "gltf"
        json_bytes = data
    gltf = _load_json(json_bytes, limits)
    asset = gltf.get("asset")
    version = asset.get("version") if isinstance(asset, dict) else None
    if not isinstance(version, str) or not version.startswith("2."):
        raise RigFormatError(f"asset.version is {version!r}; only glTF 2.x is supported")
    _check_extensions(gltf)
    buffers = _decode_buffers(gltf, bin_chunk, limits, warnings)
    _drop_external_images(gltf, warnings)
    return GltfDocument(gltf=gltf, buffers=buffers, container=container, warnings=warnings)


def _split_glb(data: bytes) -> tuple[bytes, bytes | None]:
    if len(data) < 20:
        raise RigFormatError(f"GLB is truncated: {len(data)} bytes, the header and first chunk need 20")
    _, version, length = struct.unpack_from("<4sII", data, 0)
    if version != 2:
        raise RigFormatError(f"GLB container version {version} is not supported (expected 2)")
    if length > len(data):
        raise RigFormatError(f"GLB header declares {length} bytes but the file has {len(data)} (truncated)")
    if length < 20:
        raise RigFormatError(f"GLB header declares an impossible length {length}")
    pos = 12
    json_bytes: bytes | None = None
    bin_chunk: bytes | None = None
    index = 0
    while pos < length:
        if pos + 8 > length:
            raise RigFormatError(f"GLB chunk {index} header at byte {pos} runs past the end of the file")
        clen, ctype = struct.unpack_from("<II", data, pos)
        start, end = pos + 8, pos + 8 + clen
        if end > length:
            raise RigFormatError(f"GLB chunk {index} declares {clen} bytes, past the end of the file")
        if index == 0:
            if ctype != CHUNK_JSON:
                raise RigFormatError("the first GLB chunk is not JSON")
            json_bytes = data[start:end]
        elif ctype == CHUNK_BIN:
            if bin_chunk is not None:
                raise RigFormatError("the GLB has more than one BIN chunk")
            bin_chunk = data[start:end]
        pos = end
        index += 1
    if json_bytes is None:
        raise RigFormatError("the GLB has no JSON chunk")
    return json_bytes, bin_chunk


def _load_json(raw: bytes, limits: ReadLimits) -> dict[str, Any]:
    if len(raw) > limits.max_json_bytes:
        raise RigLimitError(f"the glTF JSON is {len(raw)} bytes; the limit is {limits.max_json_bytes}")
    raw = raw.rstrip(b" \x00\t\r\n")
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    if not raw.lstrip()[:1] == b"{":
        raise RigFormatError("not a glTF file: the content is neither a GLB container nor a JSON object")
    values = raw.count(b"{") + raw.count(b"[") + raw.count(b",")
    if values > limits.max_json_values:
        raise RigLimitError(
            f"the glTF JSON holds about {values} values (objects, arrays and list items); the limit is "
            f"{limits.max_json_values} (S2H_MAX_RIG_JSON_VALUES)"
        )
    try:
        obj = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise RigFormatError(f"the glTF JSON is not valid UTF-8 (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise RigFormatError(
            f"the glTF JSON is malformed: {exc.msg} at line {exc.lineno} column {exc.colno}"
        ) from None
    except RecursionError:
        raise RigLimitError("the glTF JSON nests too deeply") from None
    if not isinstance(obj, dict):
        raise RigFormatError("the glTF JSON is not an object")
    if _json_deeper_than(obj, limits.max_json_depth):
        raise RigLimitError(f"the glTF JSON nests more than {limits.max_json_depth} levels deep (the limit)")
    return obj


def _json_deeper_than(obj: Any, limit: int) -> bool:
    """True when parsed JSON nests deeper than ``limit`` (json.loads itself stops near 1000 levels)."""
    stack: list[tuple[Any, int]] = [(obj, 1)]
    while stack:
        node, depth = stack.pop()
        if depth > limit:
            return True
        if isinstance(node, dict):
            stack.extend((v, depth + 1) for v in node.values() if isinstance(v, dict | list))
        elif isinstance(node, list):
            stack.extend((v, depth + 1) for v in node if isinstance(v, dict | list))
    return False


def _check_extensions(gltf: dict[str, Any]) -> None:
    required = gltf.get("extensionsRequired", [])
    used = gltf.get("extensionsUsed", [])
    if not isinstance(required, list) or not isinstance(used, list):
        raise RigFormatError("extensionsRequired/extensionsUsed must be arrays")
    for ext in [*required, *used]:
        if not isinstance(ext, str):
            raise RigFormatError("extension names must be strings")
        if ext in COMPRESSION:
            raise UnsupportedExtensionError(
                ext, f"the file uses the compression extension {ext!r}; upload an uncompressed glTF/GLB"
            )
    for ext in required:
        if not HARMLESS_REQUIRED.match(ext):
            raise UnsupportedExtensionError(ext)


def _decode_buffers(
    gltf: dict[str, Any], bin_chunk: bytes | None, limits: ReadLimits, warnings: list[str]
) -> list[bytes]:
    out: list[bytes] = []
    for i, buf in enumerate(_list(gltf, "buffers")):
        if not isinstance(buf, dict):
            raise RigFormatError(f"buffer {i} is not an object")
        length = _int(buf.get("byteLength"), f"buffer {i} byteLength", minimum=1)
        uri = buf.get("uri")
        if uri is None:
            if i != 0 or bin_chunk is None:
                raise RigFormatError(f"buffer {i} has no uri and there is no GLB BIN chunk for it")
            data = bin_chunk
        else:
            if not isinstance(uri, str):
                raise RigFormatError(f"buffer {i} uri is not a string")
            data = _decode_data_uri(uri, f"buffer {i}", limits)
        if len(data) < length:
            raise RigFormatError(f"buffer {i} declares {length} bytes but holds only {len(data)}")
        out.append(data[:length])
    return out


def describe_uri(uri: str) -> str:
    """A client-safe description of a non-embedded URI (scheme only; never the path itself)."""
    m = re.match(r"^([A-Za-z][A-Za-z0-9+.-]*):", uri)
    if m and len(m.group(1)) > 1:
        return f"an external {m.group(1).lower()}: URI"
    if ".." in uri.replace("\\", "/").split("/"):
        return "a relative path that climbs out of its folder"
    return "a relative file path"


def _decode_data_uri(uri: str, what: str, limits: ReadLimits) -> bytes:
    if not uri.startswith("data:"):
        raise ExternalReferenceError(
            f"{what} refers to {describe_uri(uri)}; only embedded data (GLB or base64 data: URIs) is accepted"
        )
    head, sep, payload = uri.partition(",")
    if not sep or not head.endswith(";base64"):
        raise RigFormatError(f"{what} data: URI is not base64-encoded")
    if len(payload) * 3 // 4 > limits.max_data_uri_bytes:
        raise RigLimitError(
            f"{what} data: URI decodes to about {len(payload) * 3 // 4} bytes; "
            f"the limit is {limits.max_data_uri_bytes}"
        )
    try:
        return base64.b64decode(payload, validate=False)
    except (binascii.Error, ValueError):
        raise RigFormatError(f"{what} data: URI is not valid base64") from None


def _drop_external_images(gltf: dict[str, Any], warnings: list[str]) -> None:
    images = gltf.get("images", [])
    if not isinstance(images, list):
        return
    for i, img in enumerate(images):
        if isinstance(img, dict) and isinstance(img.get("uri"), str) and not img["uri"].startswith("data:"):
            warnings.append(
                f"image {i} refers to {describe_uri(img['uri'])}; it was not opened (textures are unused)"
            )


# ---------------------------------------------------------------------------------------------- small checks


def _list(obj: dict[str, Any], key: str) -> list[Any]:
    v = obj.get(key, [])
    if not isinstance(v, list):
        raise RigFormatError(f"{key!r} must be an array")
    return v


def _int(v: Any, what: str, minimum: int = 0, maximum: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int | float) or (isinstance(v, float) and not v.is_integer()):
        raise RigFormatError(f"{what} must be an integer, got {type(v).__name__}")
    iv = int(v)
    if iv < minimum or (maximum is not None and iv > maximum):
        rng = f"≥ {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise RigFormatError(f"{what} is {iv}, expected {rng}")
    return iv


def _index(v: Any, n: int, what: str) -> int:
    if n == 0:
        raise RigFormatError(f"{what} refers to index {v!r}, but there are none")
    return _int(v, what, 0, n - 1)


def _floats(v: Any, n: int, what: str) -> NDArray[np.float64]:
    if (
        not isinstance(v, list)
        or len(v) != n
        or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    ):
        raise RigFormatError(f"{what} must be an array of {n} numbers")
    a = np.asarray(v, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise RigFormatError(f"{what} contains NaN or infinite values")
    return a


# ---------------------------------------------------------------------------------------------- accessors


class AccessorReader:
    """Reads accessors with every offset and count checked against the bufferView and buffer."""

    def __init__(self, doc: GltfDocument, limits: ReadLimits) -> None:
        self.doc = doc
        self.limits = limits
        self.accessors = _list(doc.gltf, "accessors")
        self.views = _list(doc.gltf, "bufferViews")
        self._cache: dict[tuple[int, bool], NDArray[Any]] = {}

    def meta(self, i: int) -> dict[str, Any]:
        acc = self.accessors[_index(i, len(self.accessors), "accessor reference")]
        if not isinstance(acc, dict):
            raise RigFormatError(f"accessor {i} is not an object")
        return acc

    def read(self, i: int, normalize: bool = True) -> NDArray[Any]:
        """(count, ncomp) array: float64 for float/normalized data, int64 for plain integers."""
        index = _index(i, len(self.accessors), "accessor reference")
        key = (index, normalize)
        if key not in self._cache:
            self._cache[key] = self._read(index, normalize)
        return self._cache[key]

    def _read(self, i: int, normalize: bool) -> NDArray[Any]:
        acc = self.meta(i)
        what = f"accessor {i}"
        ctype = acc.get("componentType")
        if ctype not in COMPONENT_DTYPES:
            raise RigFormatError(f"{what} has unknown componentType {ctype!r}")
        atype = acc.get("type")
        if atype not in TYPE_COMPONENTS:
            raise RigFormatError(f"{what} has unknown type {atype!r}")
        ncomp = TYPE_COMPONENTS[atype]
        count = _int(acc.get("count"), f"{what} count", minimum=1)
        if count * ncomp > self.limits.max_accessor_elements:
            raise RigLimitError(
                f"{what} declares {count} × {ncomp} components; "
                f"the limit is {self.limits.max_accessor_elements}"
            )
        dtype = np.dtype(COMPONENT_DTYPES[ctype])
        if "bufferView" in acc:
            arr = self._view_array(acc.get("bufferView"), acc.get("byteOffset", 0), count, ncomp, dtype, what)
        else:
            arr = np.zeros((count, ncomp), dtype=dtype)
        if "sparse" in acc:
            arr = self._apply_sparse(acc["sparse"], arr, ncomp, dtype, what)
        norm = bool(acc.get("normalized", False))
        if ctype == 5126:
            out: NDArray[Any] = arr.astype(np.float64)
        elif norm and normalize:
            out = np.maximum(arr.astype(np.float64) / NORMALIZE_DIV[ctype], -1.0)
        else:
            out = arr.astype(np.int64)
        return out

    def _view_array(
        self, view_i: Any, acc_off: Any, count: int, ncomp: int, dtype: np.dtype[Any], what: str
    ) -> NDArray[Any]:
        vi = _index(view_i, len(self.views), f"{what} bufferView")
        view = self.views[vi]
        if not isinstance(view, dict):
            raise RigFormatError(f"bufferView {vi} is not an object")
        bi = _index(view.get("buffer"), len(self.doc.buffers), f"bufferView {vi} buffer")
        buf = self.doc.buffers[bi]
        voff = _int(view.get("byteOffset", 0), f"bufferView {vi} byteOffset")
        vlen = _int(view.get("byteLength"), f"bufferView {vi} byteLength", minimum=1)
        if voff + vlen > len(buf):
            raise RigFormatError(
                f"bufferView {vi} spans bytes {voff}..{voff + vlen} but buffer {bi} has only {len(buf)}"
            )
        elem = ncomp * dtype.itemsize
        stride = view.get("byteStride")
        stride = elem if stride is None else _int(stride, f"bufferView {vi} byteStride", 4, 252)
        if stride < elem:
            raise RigFormatError(
                f"bufferView {vi} byteStride {stride} is smaller than {what}'s element ({elem} B)"
            )
        aoff = _int(acc_off, f"{what} byteOffset")
        need = aoff + stride * (count - 1) + elem
        if need > vlen:
            raise RigLimitError(
                f"{what} needs {need} bytes ({count} elements) but bufferView {vi} holds only {vlen}"
            )
        arr = np.ndarray(
            shape=(count, ncomp),
            dtype=dtype,
            buffer=buf,
            offset=voff + aoff,
            strides=(stride, dtype.itemsize),
        )
        return arr.copy()

    def _apply_sparse(
        self, sparse: Any, arr: NDArray[Any], ncomp: int, dtype: np.dtype[Any], what: str
    ) -> NDArray[Any]:
        if (
            not isinstance(sparse, dict)
            or not isinstance(sparse.get("indices"), dict)
            or not isinstance(sparse.get("values"), dict)
        ):
            raise RigFormatError(f"{what} sparse block is malformed")
        scount = _int(sparse.get("count"), f"{what} sparse count", minimum=1, maximum=len(arr))
        ind = sparse["indices"]
        ictype = ind.get("componentType")
        if ictype not in (5121, 5123, 5125):
            raise RigFormatError(f"{what} sparse indices componentType {ictype!r} is invalid")
        idx = self._view_array(
            ind.get("bufferView"),
            ind.get("byteOffset", 0),
            scount,
            1,
            np.dtype(COMPONENT_DTYPES[ictype]),
            what,
        )[:, 0].astype(np.int64)
        if np.any(idx >= len(arr)):
            raise RigFormatError(
                f"{what} sparse index {int(idx.max())} is out of range ({len(arr)} elements)"
            )
        vals = sparse["values"]
        values = self._view_array(
            vals.get("bufferView"), vals.get("byteOffset", 0), scount, ncomp, dtype, what
        )
        arr = arr.copy()
        arr[idx] = values
        return arr


# ---------------------------------------------------------------------------------------------- the reader


def read_gltf(data: bytes, limits: ReadLimits = DEFAULT_LIMITS, fmt: RigFormat | None = None) -> Scene:
    """GLB / glTF JSON (embedded buffers) / VRM bytes → Scene. Raises :class:`RigError` subclasses only."""
    doc = parse_container(data, limits)
    try:
        with np.errstate(
            all="ignore"
        ):  # garbage bytes may hold signalling NaNs; values are checked explicitly
            return build_scene(doc, limits, fmt)
    except RigError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as exc:
        # the structured checks above cover the known cases; this keeps an unforeseen shape a 4xx
        raise malformed(exc) from None


def build_scene(doc: GltfDocument, limits: ReadLimits, fmt: RigFormat | None = None) -> Scene:
    """The Scene of a parsed container (node TRS, skins, skinned meshes in world rest, animations, VRM)."""
    gltf = doc.gltf
    warnings = list(doc.warnings)
    nodes = _list(gltf, "nodes")
    n = len(nodes)
    if n == 0:
        raise RigFormatError("the file has no nodes")
    if n > limits.max_nodes:
        raise RigLimitError(f"the file has {n} nodes; the limit is {limits.max_nodes}")
    for i, nd in enumerate(nodes):
        if not isinstance(nd, dict):
            raise RigFormatError(f"node {i} is not an object")

    parents = _parents(nodes)
    order = _topological(parents)
    t, r, s = _rest_trs(nodes, warnings)
    local = trs_to_matrix(t, r, s)
    world = compute_world(parents, local, order)
    names = unique_names(
        [nd.get("name") if isinstance(nd.get("name"), str) else None for nd in nodes], warnings
    )

    acc = AccessorReader(doc, limits)
    skin_list = _list(gltf, "skins")
    total_joints = sum(
        len(sk["joints"]) for sk in skin_list if isinstance(sk, dict) and isinstance(sk.get("joints"), list)
    )
    if total_joints > limits.max_skin_joints:
        raise RigLimitError(
            f"the skins list {total_joints} joints in all; the limit is {limits.max_skin_joints}"
        )
    skins = _skins(gltf, acc, n, warnings)
    meshes = _meshes(gltf, nodes, acc, skins, world, limits, warnings)
    animations = _animations(gltf, acc, n, limits, warnings)
    vrm_humanoid, vrm_version = _vrm(gltf, n, warnings)

    kind: RigFormat
    if fmt is not None:
        kind = fmt
    elif vrm_version is not None:
        kind = "vrm"
    else:
        kind = "glb" if doc.container == "glb" else "gltf"
    return Scene(
        format=kind,
        names=names,
        parents=parents,
        rest_translation=t,
        rest_rotation=r,
        rest_scale=s,
        world_rest=world,
        meshes=meshes,
        skins=skins,
        animations=animations,
        vrm_humanoid=vrm_humanoid,
        vrm_version=vrm_version,
        unit_to_metres=1.0,
        up_axis="y",
        warnings=warnings,
        source_node=np.arange(n, dtype=np.int64),
    )


def _parents(nodes: list[Any]) -> NDArray[np.int64]:
    n = len(nodes)
    parents = np.full(n, -1, dtype=np.int64)
    for i, nd in enumerate(nodes):
        children = nd.get("children", [])
        if not isinstance(children, list):
            raise RigFormatError(f"node {i} children must be an array")
        for c in children:
            ci = _index(c, n, f"node {i} child")
            if ci == i:
                raise RigFormatError(f"node {i} lists itself as a child (cycle in the node graph)")
            if parents[ci] != -1:
                raise RigFormatError(f"node {ci} has more than one parent (nodes {int(parents[ci])} and {i})")
            parents[ci] = i
    return parents


def _topological(parents: NDArray[np.int64]) -> list[int]:
    order = topological_order(parents)
    if len(order) != len(parents):
        seen = set(order)
        bad = min(i for i in range(len(parents)) if i not in seen)
        raise RigFormatError(f"the node graph has a cycle (node {bad} is its own ancestor)")
    return order


def _rest_trs(
    nodes: list[Any], warnings: list[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    n = len(nodes)
    t = np.zeros((n, 3))
    r = np.zeros((n, 4))
    r[:, 3] = 1.0
    s = np.ones((n, 3))
    for i, nd in enumerate(nodes):
        if "matrix" in nd:
            if any(k in nd for k in ("translation", "rotation", "scale")):
                warnings.append(f"node {i} has both a matrix and TRS; the matrix was used")
            m = _floats(nd["matrix"], 16, f"node {i} matrix").reshape(4, 4).T  # column-major
            if not np.allclose(m[3], [0, 0, 0, 1], atol=1e-6):
                raise RigFormatError(f"node {i} matrix is not affine (bottom row is not 0 0 0 1)")
            ti, ri, si, resid = decompose(m)
            if resid > 1e-4 * max(1.0, float(np.max(np.abs(m[:3, :3])))):
                warnings.append(
                    f"node {i} matrix has shear; it was approximated by translation/rotation/scale"
                )
            t[i], r[i], s[i] = ti, ri, si
            continue
        if "translation" in nd:
            t[i] = _floats(nd["translation"], 3, f"node {i} translation")
        if "rotation" in nd:
            q = _floats(nd["rotation"], 4, f"node {i} rotation")
            norm = float(np.linalg.norm(q))
            if norm < 1e-6:
                warnings.append(f"node {i} rotation is a zero quaternion; identity was used")
                q = np.array([0.0, 0.0, 0.0, 1.0])
            elif abs(norm - 1.0) > 1e-3:
                warnings.append(f"node {i} rotation was not a unit quaternion; it was normalised")
            r[i] = q / (norm if norm >= 1e-6 else 1.0)
        if "scale" in nd:
            s[i] = _floats(nd["scale"], 3, f"node {i} scale")
    return t, r, s


def _skins(gltf: dict[str, Any], acc: AccessorReader, n: int, warnings: list[str]) -> list[Skin]:
    out: list[Skin] = []
    for si, sk in enumerate(_list(gltf, "skins")):
        if not isinstance(sk, dict):
            raise RigFormatError(f"skin {si} is not an object")
        jl = sk.get("joints")
        if not isinstance(jl, list) or not jl:
            raise RigFormatError(f"skin {si} has no joints")
        joints = np.asarray([_index(j, n, f"skin {si} joint") for j in jl], dtype=np.int64)
        if len(np.unique(joints)) != len(joints):
            raise RigFormatError(f"skin {si} lists a joint node more than once")
        if "inverseBindMatrices" in sk:
            ibm_acc = acc.meta(sk["inverseBindMatrices"])
            if ibm_acc.get("type") != "MAT4" or ibm_acc.get("componentType") != 5126:
                raise RigFormatError(f"skin {si} inverseBindMatrices must be a float MAT4 accessor")
            arr = acc.read(sk["inverseBindMatrices"])
            if len(arr) < len(joints):
                raise RigFormatError(
                    f"skin {si} has {len(joints)} joints but only {len(arr)} inverse bind matrices"
                )
            ibm = arr[: len(joints)].reshape(-1, 4, 4).transpose(0, 2, 1).copy()
            if not np.all(np.isfinite(ibm)):
                raise RigFormatError(f"skin {si} inverse bind matrices contain NaN or infinite values")
            if not np.allclose(ibm[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
                warnings.append(f"skin {si} inverse bind matrices were not affine; their last row was reset")
            ibm[:, 3] = [0.0, 0.0, 0.0, 1.0]
        else:
            ibm = np.tile(np.eye(4), (len(joints), 1, 1))
        name = str(sk["name"]) if isinstance(sk.get("name"), str) else f"skin{si}"
        out.append(Skin(name=name, joints=joints, inverse_bind=ibm))
    return out


def _meshes(
    gltf: dict[str, Any],
    nodes: list[Any],
    acc: AccessorReader,
    skins: list[Skin],
    world: NDArray[np.float64],
    limits: ReadLimits,
    warnings: list[str],
) -> list[SkinnedMesh]:
    meshes_json = _list(gltf, "meshes")
    out: list[SkinnedMesh] = []
    total_v = total_f = 0
    for ni, nd in enumerate(nodes):
        if "mesh" not in nd:
            continue
        mi = _index(nd["mesh"], len(meshes_json), f"node {ni} mesh")
        mesh = meshes_json[mi]
        if not isinstance(mesh, dict):
            raise RigFormatError(f"mesh {mi} is not an object")
        skin: Skin | None = None
        skin_i: int | None = None
        if "skin" in nd:
            skin_i = _index(nd["skin"], len(skins), f"node {ni} skin")
            skin = skins[skin_i]
        mname = str(mesh["name"]) if isinstance(mesh.get("name"), str) else f"mesh{mi}"
        prims = _list(mesh, "primitives")
        for pi, prim in enumerate(prims):
            what = f"mesh {mi} primitive {pi}"
            if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
                raise RigFormatError(f"{what} has no attributes object")
            mode = prim.get("mode", 4)
            if mode != 4:
                warnings.append(f"{what} has mode {mode!r} (not triangles); it was skipped")
                continue
            if "extensions" in prim and isinstance(prim["extensions"], dict):
                for ext in prim["extensions"]:
                    if ext in COMPRESSION:
                        raise UnsupportedExtensionError(ext)
            attrs = prim["attributes"]
            if "POSITION" not in attrs:
                warnings.append(f"{what} has no POSITION; it was skipped")
                continue
            pos = acc.read(attrs["POSITION"]).astype(np.float64)
            if pos.shape[1] != 3:
                raise RigFormatError(f"{what} POSITION must be VEC3")
            if not np.all(np.isfinite(pos)):
                raise RigFormatError(f"{what} POSITION contains NaN or infinite values")
            v = len(pos)
            total_v += v
            if total_v > limits.max_vertices:
                raise RigLimitError(f"the meshes have more than {limits.max_vertices} vertices (the limit)")
            if "indices" in prim:
                idx_meta = acc.meta(prim["indices"])
                if (
                    idx_meta.get("componentType") not in (5121, 5123, 5125)
                    or idx_meta.get("type") != "SCALAR"
                ):
                    raise RigFormatError(f"{what} indices must be unsigned integer scalars")
                idx = acc.read(prim["indices"], normalize=False)[:, 0]
            else:
                idx = np.arange(v, dtype=np.int64)
            if len(idx) % 3:
                warnings.append(f"{what} index count {len(idx)} is not a multiple of 3; the tail was dropped")
                idx = idx[: len(idx) - len(idx) % 3]
            if len(idx) and (int(idx.max()) >= v):
                raise RigFormatError(f"{what} index {int(idx.max())} is out of range ({v} vertices)")
            faces = idx.reshape(-1, 3).astype(np.int64)
            total_f += len(faces)
            if total_f > limits.max_faces:
                raise RigLimitError(f"the meshes have more than {limits.max_faces} faces (the limit)")
            normals = None
            if "NORMAL" in attrs:
                nrm = acc.read(attrs["NORMAL"]).astype(np.float64)
                if nrm.shape == (v, 3) and np.all(np.isfinite(nrm)):
                    normals = nrm
                else:
                    warnings.append(f"{what} NORMAL is unusable (wrong shape or non-finite); it was dropped")
            if skin is not None and "JOINTS_0" in attrs and "WEIGHTS_0" in attrs:
                joints, weights = read_influences(attrs, acc, v, skin, what, warnings)
                verts, nrms = _skin_to_world(pos, normals, joints, weights, skin, world, ni, what, warnings)
                node_joints = skin.joints[joints]
            else:
                if skin is not None:
                    warnings.append(
                        f"{what} is on a skinned node but has no JOINTS_0/WEIGHTS_0; bound rigidly"
                    )
                m = world[ni]
                verts = pos @ m[:3, :3].T + m[:3, 3]
                nrms = None if normals is None else _unit(normals @ np.linalg.inv(m[:3, :3]))
                node_joints = np.zeros((v, 4), dtype=np.int64)
                node_joints[:, 0] = ni
                weights = np.zeros((v, 4))
                weights[:, 0] = 1.0
            if not np.all(np.isfinite(verts)):
                raise RigFormatError(f"{what} world rest positions are not finite (degenerate transforms)")
            out.append(
                SkinnedMesh(
                    name=mname if len(prims) == 1 else f"{mname}.{pi}",
                    node=ni,
                    vertices=verts,
                    faces=faces,
                    joints=node_joints,
                    weights=weights,
                    normals=nrms,
                    skin=skin_i,
                )
            )
    return out


def read_influences(
    attrs: dict[str, Any], acc: AccessorReader, v: int, skin: Skin, what: str, warnings: list[str]
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    sets = []
    k = 0
    while f"JOINTS_{k}" in attrs and f"WEIGHTS_{k}" in attrs:
        jm = acc.meta(attrs[f"JOINTS_{k}"])
        if jm.get("componentType") not in (5121, 5123):
            raise RigFormatError(f"{what} JOINTS_{k} must be unsigned byte or short")
        j = acc.read(attrs[f"JOINTS_{k}"], normalize=False)
        w = acc.read(attrs[f"WEIGHTS_{k}"])
        if j.shape != (v, 4) or w.shape != (v, 4):
            raise RigFormatError(f"{what} JOINTS_{k}/WEIGHTS_{k} must be VEC4 with one entry per vertex")
        sets.append((j, w))
        k += 1
    joints = np.concatenate([s[0] for s in sets], axis=1)
    weights = np.concatenate([s[1] for s in sets], axis=1)
    if not np.all(np.isfinite(weights)):
        raise RigFormatError(f"{what} skin weights contain NaN or infinite values")
    weights = np.maximum(weights, 0.0)
    nj = len(skin.joints)
    bad = joints >= nj
    if np.any(bad & (weights > 0)):
        raise RigFormatError(f"{what} references skin joint {int(joints[bad].max())}, but the skin has {nj}")
    joints = np.where(bad, 0, joints)
    joints, weights = merge_duplicate_influences(joints, weights)
    if joints.shape[1] > 4 and np.any(weights[:, 4:] > 0):
        warnings.append(f"{what} has {joints.shape[1]} influences per vertex; the 4 largest were kept")
    joints, weights = joints[:, :4], weights[:, :4]  # sorted by weight above
    sums = weights.sum(axis=1)
    zero = sums <= 1e-8
    if np.any(zero):
        warnings.append(
            f"{what}: {int(zero.sum())} vertices have no skin weight; bound to the skin's first joint"
        )
        weights[zero] = [1.0, 0.0, 0.0, 0.0]
        joints[zero] = 0
        sums = weights.sum(axis=1)
    if np.any(np.abs(sums - 1.0) > 2e-3):
        warnings.append(f"{what} skin weights did not sum to 1; they were renormalised")
    return joints.astype(np.int64), weights / sums[:, None]


def merge_duplicate_influences(
    joints: NDArray[np.int64], weights: NDArray[np.float64]
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """(V, K) influences with a joint repeated in one vertex summed into its first slot; the slots are then
    sorted by decreasing weight, and slots of zero weight point at joint slot 0."""
    joints = joints.copy()
    weights = weights.copy()
    k = joints.shape[1]
    for a in range(k):
        for b in range(a + 1, k):
            dup = (joints[:, a] == joints[:, b]) & (weights[:, b] > 0)
            if np.any(dup):
                weights[dup, a] += weights[dup, b]
                weights[dup, b] = 0.0
    order = np.argsort(-weights, axis=1, kind="stable")
    joints = np.take_along_axis(joints, order, axis=1)
    weights = np.take_along_axis(weights, order, axis=1)
    joints[weights <= 0] = 0
    return joints, weights


def _skin_to_world(
    pos: NDArray[np.float64],
    normals: NDArray[np.float64] | None,
    joints: NDArray[np.int64],
    weights: NDArray[np.float64],
    skin: Skin,
    world: NDArray[np.float64],
    mesh_node: int,
    what: str,
    warnings: list[str],
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Linear-blend skinning at the rest pose: what a renderer shows with no animation applied.

    In a file saved in bind pose ``world[joint] @ IBM`` equals the mesh node's world matrix for every joint;
    otherwise the mesh is shown deformed to the node rest pose (and we warn), which is what lines up with
    the joints.
    """
    jm = world[skin.joints] @ skin.inverse_bind  # (J, 4, 4)
    ref = world[mesh_node]
    used = np.unique(joints[weights > 0])
    scale = max(1.0, float(np.max(np.abs(world[:, :3, 3]))))  # scene extent, file units
    norm = np.array([1.0, 1.0, 1.0, scale])
    spread = float(np.max(np.abs(jm[used][:, :3, :] - jm[used][:1, :3, :]) / norm))
    offset = float(np.max(np.abs(jm[used][:, :3, :] - ref[None, :3, :]) / norm))
    if spread > 1e-4:
        warnings.append(
            f"{what}: joint rest transforms do not match the inverse bind matrices (the file was not saved "
            "in bind pose); the mesh was skinned to the rest pose"
        )
    elif offset > 1e-4:
        warnings.append(
            f"{what}: the skin's bind-shape transform differs from the mesh node's transform (usual after an "
            "FBX conversion); the vertices were placed by the skin, which agrees with the skeleton"
        )
    v = len(pos)
    verts = np.zeros((v, 3))
    nrms = None if normals is None else np.zeros((v, 3))
    chunk = 65536
    for a in range(0, v, chunk):
        b = min(v, a + chunk)
        blend = np.einsum("vk,vkij->vij", weights[a:b], jm[joints[a:b]])  # (c, 4, 4)
        verts[a:b] = np.einsum("vij,vj->vi", blend[:, :3, :3], pos[a:b]) + blend[:, :3, 3]
        if nrms is not None and normals is not None:
            nrms[a:b] = np.einsum("vij,vj->vi", blend[:, :3, :3], normals[a:b])
    return verts, (None if nrms is None else _unit(nrms))


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    out: NDArray[np.float64] = v / np.where(n > 1e-12, n, 1.0)
    return out


def _animations(
    gltf: dict[str, Any], acc: AccessorReader, n: int, limits: ReadLimits, warnings: list[str]
) -> dict[str, Animation]:
    anims = _list(gltf, "animations")
    if len(anims) > limits.max_animations:
        raise RigLimitError(f"the file has {len(anims)} animations; the limit is {limits.max_animations}")
    out: dict[str, Animation] = {}
    keys_total = 0
    names = unique_names(
        [
            a.get("name") if isinstance(a, dict) and isinstance(a.get("name"), str) else f"animation{i}"
            for i, a in enumerate(anims)
        ],
        [],
    )
    for ai, an in enumerate(anims):
        if not isinstance(an, dict):
            raise RigFormatError(f"animation {ai} is not an object")
        samplers = _list(an, "samplers")
        anim = Animation(name=names[ai])
        for ci, ch in enumerate(_list(an, "channels")):
            what = f"animation {ai} channel {ci}"
            if not isinstance(ch, dict) or not isinstance(ch.get("target"), dict):
                raise RigFormatError(f"{what} is malformed")
            tgt = ch["target"]
            path = tgt.get("path")
            if path not in ("rotation", "translation", "scale", "weights") or "node" not in tgt:
                continue  # pointer targets are not part of a skeleton
            if path == "weights":  # not part of the pose: kept for what the animation moves, where readable
                track = _weights_track(ch, samplers, acc, what, warnings)
                if track is not None and isinstance(tgt["node"], int) and 0 <= tgt["node"] < n:
                    anim.weights[tgt["node"]] = track
                    keys_total += track.values.size + track.times.size
                    if keys_total > limits.max_keyframes:
                        raise RigLimitError(
                            f"the animations hold more than {limits.max_keyframes} key values (the limit)"
                        )
                continue
            node = _index(tgt["node"], n, f"{what} target node")
            samp = samplers[_index(ch.get("sampler"), len(samplers), f"{what} sampler")]
            if not isinstance(samp, dict):
                raise RigFormatError(f"{what} sampler is not an object")
            interp = samp.get("interpolation", "LINEAR")
            if interp not in ("LINEAR", "STEP", "CUBICSPLINE"):
                raise RigFormatError(f"{what} has unknown interpolation {interp!r}")
            times = acc.read(_int(samp.get("input"), f"{what} sampler input"))[:, 0].astype(np.float64)
            values = acc.read(_int(samp.get("output"), f"{what} sampler output")).astype(np.float64)
            keys_total += values.size + times.size
            if keys_total > limits.max_keyframes:
                raise RigLimitError(
                    f"the animations hold more than {limits.max_keyframes} key values (the limit)"
                )
            width = 4 if path == "rotation" else 3
            if values.shape[1] != width:
                raise RigFormatError(f"{what} output has {values.shape[1]} components, {path} needs {width}")
            if interp == "CUBICSPLINE":
                if len(values) != 3 * len(times):
                    raise RigFormatError(f"{what} CUBICSPLINE output must hold 3 values per key")
                values = values[1::3]
            elif len(values) != len(times):
                raise RigFormatError(f"{what} has {len(times)} times but {len(values)} values")
            if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
                raise RigFormatError(f"{what} contains NaN or infinite keys")
            if len(times) > 1 and np.any(np.diff(times) <= 0):
                warnings.append(
                    f"{what} times are not strictly increasing; keys were sorted and deduplicated"
                )
                times, uniq = np.unique(times, return_index=True)
                values = values[uniq]
            if path == "rotation":
                norms = np.linalg.norm(values, axis=1, keepdims=True)
                values = np.where(
                    norms > 1e-8, values / np.where(norms > 1e-8, norms, 1.0), [0.0, 0.0, 0.0, 1.0]
                )
            track = Track(times=times, values=values, interpolation=interp)
            {"rotation": anim.rotations, "translation": anim.translations, "scale": anim.scales}[path][
                node
            ] = track
        out[anim.name] = anim
    return out


def _weights_track(
    ch: dict[str, Any], samplers: list[Any], acc: AccessorReader, what: str, warnings: list[str]
) -> Track | None:
    """A morph weights channel as a track ``values (K, targets)`` (CUBICSPLINE: the value keys), or None with
    a warning when it is unreadable: morph weights never make a rig unusable."""
    try:
        samp = samplers[_index(ch.get("sampler"), len(samplers), f"{what} sampler")]
        interp = samp.get("interpolation", "LINEAR")
        times = acc.read(int(samp["input"]))[:, 0].astype(np.float64)
        values = acc.read(int(samp["output"]))[:, 0].astype(np.float64)
        per_key = 3 if interp == "CUBICSPLINE" else 1
        if len(times) == 0 or len(values) % (per_key * len(times)):
            raise ValueError(f"{len(values)} weights for {len(times)} keys")
        values = values.reshape(len(times), per_key, -1)[:, per_key // 2]
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(values))):
            raise ValueError("NaN or infinite keys")
    except (RigError, KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        warnings.append(f"{what} (morph weights) is unreadable and was ignored ({exc})")
        return None
    return Track(times=times, values=values, interpolation=str(interp))


def _vrm(gltf: dict[str, Any], n: int, warnings: list[str]) -> tuple[dict[str, int], str | None]:
    """VRM humanoid bone map and version: ``VRMC_vrm`` (1.0), ``VRM`` (0.x); a ``.vrma`` animation's
    ``VRMC_vrm_animation`` map is returned too (VRM 1.0 names) with version None (it is not an avatar)."""
    ext = gltf.get("extensions")
    if not isinstance(ext, dict):
        return {}, None
    for key, version in (("VRMC_vrm", "1.0"), ("VRM", "0.x"), ("VRMC_vrm_animation", None)):
        block = ext.get(key)
        if not isinstance(block, dict):
            continue
        humanoid = block.get("humanoid")
        hb = humanoid.get("humanBones") if isinstance(humanoid, dict) else None
        pairs: list[tuple[Any, Any]] = []
        if isinstance(hb, dict):  # 1.0 and VRMA: {bone: {"node": i}}
            pairs = [(bone, spec.get("node")) for bone, spec in hb.items() if isinstance(spec, dict)]
        elif isinstance(hb, list):  # 0.x: [{"bone": name, "node": i}]
            pairs = [(spec.get("bone"), spec.get("node")) for spec in hb if isinstance(spec, dict)]
        bones = {str(b)[:64]: _vrm_node(node, n, b, warnings) for b, node in pairs if isinstance(b, str)}
        return {k: v for k, v in bones.items() if v >= 0}, version
    return {}, None


def _vrm_node(v: Any, n: int, bone: Any, warnings: list[str]) -> int:
    if isinstance(v, int) and not isinstance(v, bool) and 0 <= v < n:
        return v
    warnings.append(f"VRM humanoid bone {str(bone)[:64]!r} points to an invalid node; it was ignored")
    return -1
