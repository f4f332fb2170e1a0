"""Geodesic distance from bones through a voxel solid, by Warp kernels.

The distance part of geodesic voxel binding (Dionne and de Lasa, "Geodesic
Voxel Binding for Production Character Meshes", SCA 2013, §3-4): bones are
rasterized into the solid voxel grid and distances spread from them through
solid voxels only, so that a thigh does not reach the other thigh through the
air between the legs. The paper computes one distance field per bone; we keep
each voxel's ``SLOTS`` nearest bones instead (see
:mod:`autorig_warp.kernels.skin`), which costs the same whatever the number of
bones.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..types import VoxelGrid

__all__ = ["SolidDistances", "solid_distances", "vertex_distances", "SEED_RADIUS", "MAX_PASSES"]

#: A voxel is a seed of a bone when the bone's segment passes within this many
#: voxels of its centre (half the voxel's diagonal: the segment crosses or
#: grazes the voxel). Ours; the paper marks the voxels a bone's line crosses.
SEED_RADIUS = 0.5 * 3**0.5

#: Relaxation passes at most (each pass one forward or backward sweep on the
#: CPU, one Jacobi step elsewhere); a pass limit this high is never reached on a
#: character: the count is reported.
MAX_PASSES = 4096

#: Bones farther than this many times a voxel's nearest bone distance (plus
#: two voxels) are not carried (see ``relax_lists``). At twice the distance a
#: bone's falloff weight is far under the prune cut: 2 gave the same weights
#: as 4 on the benchmark's bodies and artist characters but RobotExpressive
#: (mean 1.80 -> 1.77 % of the height) in two thirds of the relaxation time.
BAND = 2.0


class SolidDistances(NamedTuple):
    """Each solid voxel's nearest bones and their distances through the solid.

    Attributes
    ----------
    coords : (n, 3) int32
        Indices of the solid voxels, in C order.
    index_map : (X, Y, Z) int32
        Row in ``coords`` of each voxel, -1 where not solid.
    dist : (n, SLOTS) float32
        Distances in voxels (multiply by the pitch for mesh units), sorted;
        ``FAR`` in empty slots.
    bone : (n, SLOTS) int32
        Bone ids of the entries, -1 in empty slots.
    passes : int
        Relaxation passes run until nothing changed.
    """

    coords: np.ndarray
    index_map: np.ndarray
    dist: np.ndarray
    bone: np.ndarray
    passes: int


def _seed_candidates(index_map: np.ndarray, seg_a, seg_b) -> np.ndarray:
    """Rows of the solid voxels that may lie within SEED_RADIUS of a segment
    (grid coordinates): the 3 x 3 x 3 blocks around points every half voxel
    along each segment. A centre within SEED_RADIUS (< 0.9) of a segment is
    within 0.9 of one of those points in every axis, so in the block around
    that point's voxel; the seed kernel then tests only these, not every
    solid voxel against every segment."""
    shape = np.array(index_map.shape)
    pts = [np.linspace(a, b, max(2, int(np.ceil(2.0 * np.linalg.norm(b - a))) + 1)) for a, b in zip(seg_a, seg_b)]
    if not pts:
        return np.zeros(0, np.int32)
    base = np.unique(np.floor(np.concatenate(pts)).astype(np.int64), axis=0)
    offsets = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3)
    cand = (base[:, None, :] + offsets[None]).reshape(-1, 3)
    cand = cand[np.all((cand >= 0) & (cand < shape), axis=1)]
    rows = index_map[tuple(cand.T)]
    return np.unique(rows[rows >= 0]).astype(np.int32)


def _seed_lists(grid: VoxelGrid, w_coords, index_map, seg_a, seg_b, seg_bone, device, serial: bool) -> tuple:
    """The voxels' lists before relaxation (the seeds' bones at their exact
    distance, others empty) and their stamps (``relax_lists``: seeds -1 and
    empty lists -3 for serial sweeps, 0 and -1 for Jacobi ones; an empty list
    has nothing to pass on yet), as Warp arrays on ``device``."""
    import warp as wp

    from ..kernels import skin as kernels

    n = len(w_coords)
    to_grid = lambda p: ((np.asarray(p, np.float64) - grid.origin) / grid.pitch).astype(np.float32)  # noqa: E731
    seg_a_g, seg_b_g = to_grid(seg_a), to_grid(seg_b)
    rows = _seed_candidates(index_map, seg_a_g, seg_b_g)
    dist = wp.array(np.full((n, kernels.SLOTS), kernels.FAR, np.float32), dtype=kernels.vecsf, device=device)
    bone = wp.array(np.full((n, kernels.SLOTS), -1, np.int32), dtype=kernels.vecsi, device=device)
    if len(rows):
        wp.launch(
            kernels.seed_bones,
            dim=len(rows),
            inputs=[
                w_coords,
                wp.array(rows, dtype=wp.int32, device=device),
                wp.array(seg_a_g, dtype=wp.vec3, device=device),
                wp.array(seg_b_g, dtype=wp.vec3, device=device),
                wp.array(np.asarray(seg_bone, np.int32), dtype=wp.int32, device=device),
                float(SEED_RADIUS),
            ],
            outputs=[dist, bone],
            device=device,
        )
    seed, empty = (-1, -3) if serial else (0, -1)
    stamp = wp.array(np.where(bone.numpy()[:, 0] >= 0, seed, empty).astype(np.int64), dtype=wp.int64, device=device)
    return dist, bone, stamp


def solid_distances(grid: VoxelGrid, seg_a, seg_b, seg_bone, *, device="cpu", sweep: str = "auto",
                    band: float = BAND) -> SolidDistances:
    """Distance from bone segments to every solid voxel, through the solid.

    Parameters
    ----------
    grid : VoxelGrid
        Every non-empty voxel (surface, filled, inner surface) is solid.
    seg_a, seg_b : (s, 3) float
        Ends of the bone segments, in mesh units (the grid's frame).
    seg_bone : (s,) int
        Bone id of each segment (a bone may have several, one per child).
    device : str, default "cpu"
    sweep : {"auto", "gauss-seidel", "jacobi"}
        In-place sweeps (right only where threads run in order: the CPU) or
        two buffers (any device); "auto" picks by the device.
    band : float, default BAND
        Bones farther than ``band`` times a voxel's nearest (plus two voxels)
        are not carried.

    Returns
    -------
    SolidDistances
        Bones reached from no voxel of a solid component leave that
        component's lists empty (the caller falls back).
    """
    import warp as wp

    from ..kernels import skin as kernels

    solid = grid.solid
    coords = np.argwhere(solid).astype(np.int32)
    n = len(coords)
    if n == 0:
        raise InputError("the voxel grid has no solid voxel; nothing to bind")
    index_map = np.full(grid.shape, -1, np.int32)
    index_map[tuple(coords.T)] = np.arange(n, dtype=np.int32)
    # the voxelizer keeps a one-voxel empty margin, so neighbours of solid
    # voxels are always in bounds; a grid made elsewhere may not have it
    if solid[0].any() or solid[-1].any() or solid[:, 0].any() or solid[:, -1].any() or solid[:, :, 0].any() or solid[:, :, -1].any():
        raise InputError("the voxel grid must have an empty one-voxel margin (as voxelize() makes)")
    if sweep not in ("auto", "gauss-seidel", "jacobi"):
        raise InputError(f"sweep must be 'auto', 'gauss-seidel' or 'jacobi', got {sweep!r}")
    device = wp.get_device(device)
    if sweep == "gauss-seidel" and not device.is_cpu:
        raise InputError(f"in-place (gauss-seidel) sweeps need a device that runs threads in order (the CPU), not {device}")
    w_coords = wp.array(coords, dtype=wp.vec3i, device=device)
    w_map = wp.array(index_map, dtype=wp.int32, device=device)
    serial = device.is_cpu if sweep == "auto" else sweep == "gauss-seidel"
    dist, bone, stamp = _seed_lists(grid, w_coords, index_map, seg_a, seg_b, seg_bone, device, serial)
    changed = wp.zeros(1, dtype=wp.int32, device=device)
    if not serial:
        dist2, bone2 = wp.clone(dist), wp.clone(bone)
    passes = 0
    while passes < MAX_PASSES:
        changed.zero_()
        if serial:  # in place, alternating sweep direction (Gauss-Seidel)
            src_d, src_b, out_d, out_b = dist, bone, dist, bone
        else:  # ping-pong buffers (Jacobi)
            src_d, src_b, out_d, out_b = dist, bone, dist2, bone2
        wp.launch(
            kernels.relax_lists,
            dim=n,
            inputs=[w_coords, w_map, src_d, src_b, passes % 2, passes + 1, float(band), int(serial)],
            outputs=[out_d, out_b, stamp, changed],
            device=device,
        )
        passes += 1
        if not serial:
            dist, bone, dist2, bone2 = dist2, bone2, dist, bone
        if int(changed.numpy()[0]) == 0:
            break
    return SolidDistances(coords, index_map, dist.numpy().copy(), bone.numpy().copy(), passes)


def _bone_table(segments, to_grid, width: int) -> tuple:
    """The segments in grid coordinates sorted by bone, their (child end,
    parent start) flags, and ``bone_first``: bone ``b``'s segments are rows
    ``bone_first[b]`` to ``bone_first[b + 1]``. Placeholders when
    ``segments`` is None (no per-bone term is asked for)."""
    if segments is None:
        return np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32), np.zeros((1, 2), np.int32), np.zeros(width, np.int32)
    seg_a, seg_b, seg_bone, child_end, parent_start = segments
    order = np.argsort(seg_bone, kind="stable")
    bone_first = np.searchsorted(seg_bone[order], np.arange(int(seg_bone.max()) + 2)).astype(np.int32)
    flags = np.stack([child_end[order], parent_start[order]], axis=1).astype(np.int32)
    return to_grid(seg_a[order]), to_grid(seg_b[order]), flags, bone_first


def vertex_distances(points, grid: VoxelGrid, solid: SolidDistances, *, segments=None, penalty: float = 0.0,
                     normals=None, facing: float = 0.0, span: float = 0.0, device="cpu") -> tuple:
    """Each point's nearest bones, read from the voxels around it.

    A bone's distance at a point is the smallest, over the (up to eight)
    solid voxels whose centres surround the point, of the voxel's distance
    plus the Euclidean distance from its centre to the point (ours: the paper
    reads the voxel a vertex lies in; the eight neighbours make the distance
    continuous across voxel faces).

    Parameters
    ----------
    points : (v, 3) float
        In mesh units.
    grid : VoxelGrid
    solid : SolidDistances
    segments : (seg_a, seg_b, seg_bone, child_end, parent_start), optional
        The bones' segments in mesh units and, per segment, whether its end
        is a weighted child joint and whether its bone has a weighted parent;
        needed when ``penalty`` or ``facing`` > 0.
    penalty : float, default 0
        Times the joint excess added to each distance (see
        ``kernels.skin.joint_excess``; ours).
    normals : (v, 3) float, optional
        Outward normals at the points (any length; zero: no preference);
        needed when ``facing`` > 0.
    facing : float, default 0
        Each distance (with its penalty) times ``1 + facing * (1 - c) / 2``,
        ``c`` the cosine between the inward normal and the direction to the
        bone's nearest point (``kernels.skin.bone_view``; after bone glow).
    span : float, default 0
        Each distance also times ``(SPAN_ANGLE / phi) ** span`` where the
        bone's nearest segment spans an angle ``phi`` below ``SPAN_ANGLE``
        from the point (``kernels.skin.bone_view``): a short bone seen from
        afar reaches less far (after bone glow's integral along the bone).

    Returns
    -------
    dist : (v, SLOTS) float64
        In mesh units, sorted; ``inf`` in empty slots.
    bone : (v, SLOTS) int32
        -1 in empty slots.
    found : (v,) bool
        False where no solid voxel surrounds the point.
    """
    import warp as wp

    from ..kernels import skin as kernels

    device = wp.get_device(device)
    v = len(points)
    to_grid = lambda p: ((np.asarray(p, np.float64) - grid.origin) / grid.pitch).astype(np.float32)  # noqa: E731
    grid_points = to_grid(points)
    if facing > 0 and (normals is None or np.shape(normals) != (v, 3)):
        raise InputError(f"facing > 0 needs (v, 3) normals for the {v} points, got {None if normals is None else np.shape(normals)}")
    seg_a, seg_b, flags, bone_first = _bone_table(segments if penalty > 0 or facing > 0 or span > 0 else None, to_grid,
                                                  int(solid.bone.max()) + 2)
    out_d = wp.empty(v, dtype=kernels.vecsf, device=device)
    out_b = wp.empty(v, dtype=kernels.vecsi, device=device)
    found = wp.empty(v, dtype=wp.int32, device=device)
    if v:
        wp.launch(
            kernels.vertex_lists,
            dim=v,
            inputs=[
                wp.array(grid_points, dtype=wp.vec3, device=device),
                wp.array(solid.index_map, dtype=wp.int32, device=device),
                wp.array(solid.dist, dtype=kernels.vecsf, device=device),
                wp.array(solid.bone, dtype=kernels.vecsi, device=device),
                wp.array(seg_a, dtype=wp.vec3, device=device),
                wp.array(seg_b, dtype=wp.vec3, device=device),
                wp.array(flags, dtype=wp.vec2i, device=device),
                wp.array(bone_first, dtype=wp.int32, device=device),
                float(penalty),
                wp.array(np.zeros((v, 3), np.float32) if normals is None or facing <= 0 else np.asarray(normals, np.float32),
                         dtype=wp.vec3, device=device),
                float(facing),
                float(span),
            ],
            outputs=[out_d, out_b, found],
            device=device,
        )
    bone = out_b.numpy().reshape(v, kernels.SLOTS).copy()
    dist = out_d.numpy().reshape(v, kernels.SLOTS).astype(np.float64) * grid.pitch
    dist[bone < 0] = np.inf
    return dist, bone, found.numpy().astype(bool)
