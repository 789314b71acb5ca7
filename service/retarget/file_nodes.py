"""Rotations on the uploaded file's own nodes ↔ rotations on the rig's node tree (FBX pivots collapsed).

On a rig converted from FBX by assimp (FBX uploads, and glTF/GLB files such a conversion produced), each
node's file parent may be a chain of ``<name>_$AssimpFbx$_<Kind>`` pivot nodes. The service reads the rig
with those chains folded into the nodes (:func:`service.rigs.pivots.collapse_assimp_pivots`); the user
poses the file's nodes, whose parents are still the pivots. For a node whose pivots have the rotation ``r``
(:class:`~service.rigs.scene.Pivots`):

    q_tree = r ⊗ q_file          t_tree = t_pivots + r · (s_pivots ⊙ t_file)

The worker task converts a wire motion (the source file's node-local rotations) onto the tree before the
pipeline (:func:`motion_on_tree`) and the result back onto the target file's nodes (:func:`result_on_file`).
Motions read from the source file's stored animations are already on the tree (the reader composes their
tracks with the chains), and the GLB writer poses the file's own nodes itself: neither is converted here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from service.retarget.motion import Motion
from service.retarget.pipeline import RetargetResult
from service.retarget.rig import Rig

Array = NDArray[np.float64]

STALE = (
    "the {which} rig was registered before the service kept its FBX pivot nodes: its rotations are "
    "relative to its node tree with the pivots collapsed, not to the uploaded file's nodes; delete the rig "
    "and upload it again"
)


def motion_on_tree(rig: Rig, motion: Motion) -> Motion:
    """``motion`` (node-local rotations of ``rig``'s uploaded file) as rotations on ``rig``'s node tree.

    Only nodes with collapsed pivots change; names the tree lacks are left for the pipeline to refuse.
    """
    if rig.pivots is None:
        return motion
    rotations = _convert(rig, motion.rotations, rig.pivots.scene_rotations)
    return dataclasses.replace(motion, rotations=rotations)


def result_on_file(result: RetargetResult, target: Rig, source: Rig | None = None) -> RetargetResult:
    """``result`` (rotations and translations on ``target``'s node tree) as node-local values of the target's
    uploaded file, in a new result. A rig whose record predates the pivots (``Rig.stale``) is left as it is,
    with a warning (``source``: the same for the motion's rig)."""
    warnings = list(result.warnings)
    for which, rig in (("source", source), ("target", target)):
        if rig is not None and rig.stale:
            warnings.append(STALE.format(which=which))
    if target.pivots is None:
        return dataclasses.replace(result, warnings=warnings)
    return dataclasses.replace(
        result,
        rotations=_convert(target, result.rotations, target.pivots.file_rotations),
        translations=_convert(target, result.translations, target.pivots.file_translations),
        warnings=warnings,
    )


def _convert(
    rig: Rig, tracks: dict[str, Array], convert: Callable[[NDArray[np.int64], Array], Array]
) -> dict[str, Array]:
    """``tracks`` (name → (T, C), one T) with those of the nodes under collapsed pivots converted, all in one
    call; the others, and names ``rig`` lacks, as they are (the order kept)."""
    assert rig.pivots is not None
    index = rig.node_index
    names = [name for name in tracks if index.get(name, -1) in rig.pivots.moved]
    if not names:
        return dict(tracks)
    nodes = np.array([index[name] for name in names], dtype=np.int64)
    converted = convert(nodes, np.stack([tracks[name] for name in names]))
    return {**tracks, **dict(zip(names, converted, strict=True))}
