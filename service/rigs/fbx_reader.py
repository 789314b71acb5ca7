"""FBX reader: Debian's assimp (``assimp export … -fglb2``) in a sandboxed subprocess, then the glTF reader.

Why the CLI and not a binding: see docs/rigs.md ("FBX"). In short: assimp is the maintained converter the
fixtures were made with, a crash or hang in its C++ parser stays in a child process with a timeout and memory
cap, and the child runs in an empty temporary folder holding only the uploaded bytes.

After conversion, assimp's ``<name>_$AssimpFbx$_<Translation|PreRotation|Rotation|...>`` pivot nodes are
collapsed into the node they belong to (its rest transform becomes the product of the chain), so node names
are the artist's and node-local rotations are those of the original FBX node including its pre-rotation.
Units and the up axis come from the FBX ``GlobalSettings`` (``UnitScaleFactor`` is centimetres per unit).
"""

from __future__ import annotations

import os
import re
import shutil
import struct
import subprocess
import zlib
from typing import Any, Literal

import numpy as np

from service.core.scratch import temporary_folder
from service.rigs.errors import RigConversionError, RigFormatError, RigLimitError
from service.rigs.gltf_reader import read_gltf
from service.rigs.limits import DEFAULT_LIMITS, ReadLimits
from service.rigs.pivots import collapse_assimp_pivots
from service.rigs.scene import Scene

FBX_BINARY_MAGIC = b"Kaydara FBX Binary  \x00"
ASSIMP_MEMORY_BYTES = 4 * 1024**3


# ---------------------------------------------------------------------------------------------- entry points


def read_fbx(data: bytes, limits: ReadLimits = DEFAULT_LIMITS) -> Scene:
    """FBX bytes → Scene (pivots collapsed; ``unit_to_metres``/``up_axis`` from GlobalSettings)."""
    glb = convert_fbx(data, limits)
    raw = read_gltf(glb, limits, fmt="fbx")
    scene = collapse_assimp_pivots(raw)
    settings = fbx_global_settings(data)
    unit_cm = settings.get("UnitScaleFactor", 1.0)
    if not (np.isfinite(unit_cm) and unit_cm > 0):
        scene.warnings.append("FBX UnitScaleFactor is invalid; centimetres were assumed")
        unit_cm = 1.0
    scene.unit_to_metres = float(unit_cm) / 100.0
    scene.up_axis = _axis(settings.get("UpAxis", 1.0))
    original = settings.get("OriginalUpAxis")
    if original is not None and original >= 0 and _axis(original) != scene.up_axis:
        scene.warnings.append(
            f"the FBX was authored {_axis(original).upper()}-up and exported {scene.up_axis.upper()}-up; "
            f"coordinates are {scene.up_axis.upper()}-up"
        )
    scene.warnings = [w for w in scene.warnings if not w.startswith("image ")] + _image_note(scene.warnings)
    return scene


def _image_note(warnings: list[str]) -> list[str]:
    n = sum(w.startswith("image ") for w in warnings)
    return [f"{n} texture image(s) referenced by the FBX were not opened (textures are unused)"] if n else []


def _axis(v: float) -> Literal["y", "z"]:
    return "z" if int(v) == 2 else "y"


def assimp_available() -> bool:
    """True when the ``assimp`` command-line tool is installed."""
    return shutil.which("assimp") is not None


def convert_fbx(data: bytes, limits: ReadLimits = DEFAULT_LIMITS) -> bytes:
    """FBX bytes → GLB bytes with ``assimp export in.fbx out.glb -fglb2`` in an empty temporary folder.

    The child gets a timeout, a memory cap (when ``prlimit`` exists), no stdin, a minimal environment, and
    sees only the uploaded bytes. Its messages are never echoed (they could contain temporary paths).
    """
    if len(data) > limits.max_file_bytes:
        raise RigLimitError(f"the file is {len(data)} bytes; the limit is {limits.max_file_bytes}")
    if not (
        data.startswith(FBX_BINARY_MAGIC) or data.lstrip()[:1] == b";" or b"FBXHeaderExtension" in data[:4096]
    ):
        raise RigFormatError("not an FBX file (no binary FBX magic and no ASCII FBX header)")
    exe = shutil.which("assimp")
    if exe is None:
        raise RigConversionError("FBX support is not installed on this server (assimp is missing)")
    try:
        return _run_assimp(exe, data, limits)
    except OSError:
        raise RigConversionError("the FBX converter could not be run on this server") from None


def _run_assimp(exe: str, data: bytes, limits: ReadLimits) -> bytes:
    with temporary_folder("fbx") as tmp:
        src = os.path.join(tmp, "in.fbx")
        dst = os.path.join(tmp, "out.glb")
        with open(src, "wb") as fh:
            fh.write(data)
        cmd = [exe, "export", "in.fbx", "out.glb", "-fglb2"]
        prlimit = shutil.which("prlimit")
        if prlimit is not None:
            cmd = [prlimit, f"--as={ASSIMP_MEMORY_BYTES}", "--", *cmd]
        try:
            proc = subprocess.run(
                cmd,
                cwd=tmp,
                stdin=subprocess.DEVNULL,
                capture_output=True,
                timeout=limits.fbx_timeout_s,
                env={"PATH": "/usr/bin:/bin", "HOME": tmp, "TMPDIR": tmp, "LC_ALL": "C"},
                check=False,
            )
        except subprocess.TimeoutExpired:
            raise RigConversionError(
                f"the FBX converter did not finish within {limits.fbx_timeout_s:g} s; the file was refused"
            ) from None
        if proc.returncode != 0 or not os.path.exists(dst):
            raise RigConversionError(
                "the FBX converter could not read the file (corrupt, truncated or an unsupported FBX version)"
            )
        size = os.path.getsize(dst)
        if size > limits.max_file_bytes:
            raise RigLimitError(f"the converted FBX is {size} bytes; the limit is {limits.max_file_bytes}")
        with open(dst, "rb") as fh:
            return fh.read()


# ------------------------------------------------------------------------------------------- GlobalSettings


def fbx_global_settings(data: bytes) -> dict[str, float]:
    """Numeric ``GlobalSettings`` properties (``UnitScaleFactor``, ``UpAxis``, ...) of a binary or ASCII FBX.

    Malformed structure gives an empty dict (the converter is the judge of validity); never raises.
    """
    try:
        if data.startswith(FBX_BINARY_MAGIC):
            return _binary_settings(data)
        return _ascii_settings(data)
    except (struct.error, ValueError, IndexError, zlib.error, UnicodeDecodeError, RecursionError):
        return {}


_ASCII_P = re.compile(rb'P:\s*"(\w+)"\s*,\s*"[^"]*"\s*,\s*"[^"]*"\s*,\s*"[^"]*"\s*,\s*([-+0-9.eE]+)')


def _ascii_settings(data: bytes) -> dict[str, float]:
    start = data.find(b"GlobalSettings:")
    if start < 0:
        return {}
    block = data[start : start + 20000]
    out: dict[str, float] = {}
    for m in _ASCII_P.finditer(block):
        try:
            out[m.group(1).decode()] = float(m.group(2))
        except ValueError:
            continue
    return out


def _binary_settings(data: bytes) -> dict[str, float]:
    version = struct.unpack_from("<I", data, 23)[0]
    wide = version >= 7500
    pos = 27
    for _ in range(100_000):
        rec = _read_record_header(data, pos, wide)
        if rec is None:
            break
        end, _, plen, name, props_at = rec
        if name == b"GlobalSettings":
            return _settings_from_children(data, props_at + plen, end, wide)
        if end <= pos:
            break
        pos = end
    return {}


def _read_record_header(data: bytes, pos: int, wide: bool) -> tuple[int, int, int, bytes, int] | None:
    fmt = "<QQQ" if wide else "<III"
    size = struct.calcsize(fmt)
    if pos + size + 1 > len(data):
        return None
    end, nprops, plen = struct.unpack_from(fmt, data, pos)
    if end == 0:
        return None
    nlen = data[pos + size]
    name = data[pos + size + 1 : pos + size + 1 + nlen]
    props_at = pos + size + 1 + nlen
    if end > len(data) or end <= pos or props_at + plen > end:
        raise ValueError("bad FBX record")
    return int(end), int(nprops), int(plen), bytes(name), props_at


def _settings_from_children(data: bytes, pos: int, end: int, wide: bool) -> dict[str, float]:
    out: dict[str, float] = {}
    while pos < end:
        rec = _read_record_header(data, pos, wide)
        if rec is None:
            break
        cend, _, cplen, cname, cprops = rec
        if cname == b"Properties70":
            p = cprops + cplen
            while p < cend:
                prec = _read_record_header(data, p, wide)
                if prec is None:
                    break
                pend, pn, _, pname, pprops = prec
                if pname == b"P":
                    vals = _read_props(data, pprops, pn)
                    if len(vals) >= 5 and isinstance(vals[0], str) and isinstance(vals[4], int | float):
                        out[vals[0]] = float(vals[4])
                p = pend
        pos = cend
    return out


def _read_props(data: bytes, pos: int, n: int) -> list[Any]:
    vals: list[Any] = []
    scalar = {b"Y": "<h", b"C": "<?", b"I": "<i", b"F": "<f", b"D": "<d", b"L": "<q"}
    for _ in range(min(n, 64)):
        code = data[pos : pos + 1]
        pos += 1
        if code in scalar:
            f = scalar[code]
            vals.append(struct.unpack_from(f, data, pos)[0])
            pos += struct.calcsize(f)
        elif code in (b"S", b"R"):
            ln = struct.unpack_from("<I", data, pos)[0]
            raw = data[pos + 4 : pos + 4 + ln]
            vals.append(raw.decode("utf-8", "replace") if code == b"S" else raw)
            pos += 4 + ln
        elif code in (b"f", b"d", b"l", b"i", b"b"):
            _, _, clen = struct.unpack_from("<III", data, pos)
            vals.append(None)
            pos += 12 + clen
        else:
            raise ValueError("unknown FBX property type")
    return vals
