"""Collapse the pivot nodes that assimp inserts when it converts FBX (``<name>_$AssimpFbx$_<Kind>``).

assimp turns each FBX transform component (Translation, RotationOffset, RotationPivot, PreRotation, Rotation,
PostRotation, Scaling, GeometricTranslation, ...) into an extra parent node. We fold each chain into the real
node below it so that node names are the artist's and world rest transforms are unchanged. Used for FBX
uploads and for glTF/GLB files that such a conversion produced.

The uploaded file keeps its pivot nodes, and so does every node tree a user's engine imports from it: the
collapsed scene records, per node, the chain it absorbed (:class:`~service.rigs.scene.Pivots`), so that
node-local rotations can be given and answered on the file's own nodes (``service.retarget.file_nodes``,
``service.rigs.writer``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from service.geometry.quat import quat_mul
from service.rigs._transforms import decompose
from service.rigs.scene import Animation, Pivots, Scene, Skin, SkinnedMesh, Track

PIVOT_MARK = "_$AssimpFbx$_"
COLLAPSED = "FBX converter pivot nodes ($AssimpFbx$) into their nodes"
"""The end of the warning a collapsing read adds (``collapsed <n> ...``): a rig record says so even when it
was stored before records kept the pivots."""


def _pivot_base(name: str) -> str | None:
    return name.split(PIVOT_MARK, 1)[0] if PIVOT_MARK in name else None


def collapse_assimp_pivots(scene: Scene) -> Scene:
    """Remove assimp's FBX pivot nodes, folding each chain into the real node below it.

    A pivot node ``X_$AssimpFbx$_*`` is removed when it has exactly one child that is either the node ``X``
    or another removable pivot of ``X``, and it is neither a skin joint nor animated. The kept node's rest
    transform becomes ``inverse(world[new parent]) @ world[node]`` (world transforms do not change), and its
    animation tracks are composed with the (static) chain. The result's ``pivots`` hold each kept node's
    chain (identity for the others); a scene with nothing to collapse is returned as it is.
    """
    n = len(scene.names)
    base = [_pivot_base(nm) for nm in scene.names]
    skin_joints = {int(j) for s in scene.skins for j in s.joints}
    animated = {k for a in scene.animations.values() for k in a.tracks}
    kids = [scene.children(i) for i in range(n)]
    removable = np.zeros(n, dtype=bool)
    # decide bottom-up: a pivot is removable if its single child is the real node or a removable pivot
    for i in reversed(scene.topological_order()):
        b = base[i]
        if b is None or len(kids[i]) != 1 or i in skin_joints or i in animated:
            continue
        c = kids[i][0]
        if scene.names[c] == b or (base[c] == b and removable[c]):
            removable[i] = True
    if not removable.any():
        return scene
    keep = np.flatnonzero(~removable)
    new_index = np.full(n, -1, dtype=np.int64)
    new_index[keep] = np.arange(len(keep))

    def kept_ancestor(i: int) -> int:
        p = int(scene.parents[i])
        while p >= 0 and removable[p]:
            p = int(scene.parents[p])
        return p

    parents = np.full(len(keep), -1, dtype=np.int64)
    chain_local = np.tile(np.eye(4), (len(keep), 1, 1))  # (chain product) for each kept node
    local = scene.local_matrices()
    t = scene.rest_translation[keep].copy()
    r = scene.rest_rotation[keep].copy()
    s = scene.rest_scale[keep].copy()
    pivots = Pivots.identity(len(keep))
    warnings = list(scene.warnings)
    for k, i in enumerate(keep.tolist()):
        pa = kept_ancestor(i)
        parents[k] = -1 if pa < 0 else new_index[pa]
        if int(scene.parents[i]) < 0 or not removable[int(scene.parents[i])]:
            continue
        m = np.eye(4)
        p = int(scene.parents[i])
        while p >= 0 and removable[p]:
            m = local[p] @ m
            p = int(scene.parents[p])
        chain_local[k] = m
        pivots.translation[k], pivots.rotation[k], pivots.scale[k], _ = decompose(m)
        ti, ri, si, resid = decompose(m @ local[i])
        if resid > 1e-6 * max(1.0, float(np.abs(m[:3, 3]).max())):
            warnings.append(f"node {scene.names[i]!r}: collapsed FBX pivots leave shear; approximated")
        t[k], r[k], s[k] = ti, ri, si

    world = scene.world_rest[keep].copy()
    meshes = [
        SkinnedMesh(
            name=m.name,
            node=int(new_index[m.node]),
            vertices=m.vertices,
            faces=m.faces,
            joints=new_index[m.joints],
            weights=m.weights,
            normals=m.normals,
            skin=m.skin,
        )
        for m in scene.meshes
    ]
    skins = [
        Skin(name=sk.name, joints=new_index[sk.joints], inverse_bind=sk.inverse_bind) for sk in scene.skins
    ]
    animations = {
        name: _remap_animation(a, new_index, chain_local, warnings) for name, a in scene.animations.items()
    }
    warnings.append(f"collapsed {int(removable.sum())} {COLLAPSED}")
    source = (scene.source_node if scene.source_node is not None else np.arange(n))[keep]
    out = Scene(
        format=scene.format,
        names=[scene.names[i] for i in keep.tolist()],
        parents=parents,
        rest_translation=t,
        rest_rotation=r,
        rest_scale=s,
        world_rest=world,
        meshes=meshes,
        skins=skins,
        animations=animations,
        vrm_humanoid={k: int(new_index[v]) for k, v in scene.vrm_humanoid.items() if new_index[v] >= 0},
        vrm_version=scene.vrm_version,
        unit_to_metres=scene.unit_to_metres,
        up_axis=scene.up_axis,
        warnings=warnings,
        source_node=source.astype(np.int64),
        pivots=pivots,
    )
    return out


def _remap_animation(
    a: Animation, new_index: NDArray[np.int64], chain: NDArray[np.float64], warnings: list[str]
) -> Animation:
    out = Animation(name=a.name)
    for node, tr in a.rotations.items():
        k = int(new_index[node])
        _, cq, _, _ = decompose(chain[k])
        out.rotations[k] = Track(tr.times, quat_mul(cq, tr.values), tr.interpolation)
    for node, tr in a.translations.items():
        k = int(new_index[node])
        vals = tr.values @ chain[k][:3, :3].T + chain[k][:3, 3]
        out.translations[k] = Track(tr.times, vals, tr.interpolation)
    for node, tr in a.scales.items():
        k = int(new_index[node])
        lin = chain[k][:3, :3]
        uniform = np.allclose(tr.values, tr.values[:, :1], rtol=1e-6, atol=1e-9)
        if not (np.allclose(lin @ lin.T, np.eye(3), atol=1e-6) and uniform):
            warnings.append(f"animation {a.name!r}: a scale track under collapsed FBX pivots was dropped")
            continue
        out.scales[k] = tr
    for node, tr in a.weights.items():
        if new_index[node] >= 0:
            out.weights[int(new_index[node])] = tr
    return out
