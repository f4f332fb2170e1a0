"""Skin weights: bind a mesh to a rig (the paper's §7 future work).

:func:`bind` returns a :class:`~autorig_warp.types.Skin`: for each vertex of
the mesh (its own order) up to ``max_influences`` joints and weights, rows
summing to 1, sorted by weight. Methods are registered by name in
:data:`BINDERS`:

- ``"geodesic"`` (default): geodesic voxel binding, after Dionne and de Lasa,
  "Geodesic Voxel Binding for Production Character Meshes" (SCA 2013), the
  method Maya ships. Bones are rasterized into the solid voxel grid, the
  distance from each bone through the solid is spread by Warp kernels
  (:mod:`autorig_warp.skin.geodesic`), a falloff turns distances into
  weights, each vertex reads the voxels around it, the weights are smoothed
  over the mesh and the ``max_influences`` largest kept.
- ``"nearest"``: each vertex to its nearest bone segment with weight 1, the
  baseline every benchmark shows beside.

Which choices are the paper's and which are ours:

- paper: distances through the solid voxels only (not through the air
  between the legs), from voxels the bones pass through; the falloff
  ``w = (1 / ((1 - alpha) d + alpha d^2))^2``; the largest
  ``max_influences`` weights kept and normalised; a smoothing pass.
- ours: the solid is the voxelizer's (``voxelize(fill="auto")``: parts,
  inner shells, open meshes and intersecting pieces made one solid); each
  voxel keeps its 8 nearest bones instead of one field per bone; seeds start
  at their exact distance to the bone; a leaf joint's bone runs along its
  parent's direction to the end of its part; ``d`` is measured in hundredths
  of the mesh's height (so ``alpha`` means the same at any scale, as
  centimetres on a 1 m figure); a vertex reads the 2 x 2 x 2 voxels around
  it; a vertex past a bone's child joint (or before its parent joint), along
  the bone's axis, has that excess added ``joint_penalty`` times to its
  distance (a plain distance ties at every joint: a chin is as far from the
  neck's end as from the head's start); each distance is then multiplied by
  ``1 + facing * (1 - c) / 2``, ``c`` the cosine between the vertex's inward
  normal and the direction to the bone's nearest point (the normal term of
  bone glow, Wareham and Lasenby, AMDO 2008: a bone behind the surface owns
  it more than one beside it, as the torso under an A-pose arm belongs to
  the spine, not to the arm's shoulder end), and by
  ``(0.7 / phi) ** span`` where the bone spans an angle ``phi`` under 0.7
  radians from the vertex (bone glow integrates along the bone: a short bone
  seen from afar, a neck seen from the chin, a clavicle from the chest,
  reaches less far than its long neighbours; leaf bones, whose length is
  ours, are left alone); the paper's weight is raised to
  ``power`` (2: sharper blends, as artists paint them); weights below
  ``prune`` of a vertex's largest are dropped before smoothing; the smoothing
  is a Laplacian over the mesh's edges, as many steps as spread weight over
  ``smooth_length`` of the height (none on a coarse mesh, at most 20); a
  bone outside the solid is seeded at its nearest solid voxel; a part no
  bone reaches (a prop) follows its nearest bone rigidly, and a vertex
  outside the solid takes the weights of the nearest vertex of its part that
  has some. The option values were chosen on the two posed anny bodies and
  the artist characters of the benchmark (benchmarks/bench_skin.py);
  ``facing`` and ``span`` (and the span's 0.7 rad) on the two posed bodies
  (dev00, dev08) and CesiumMan only, the other bodies and characters held
  out.
"""

from __future__ import annotations

import numbers

import numpy as np

from .errors import InputError
from .skin.bones import bone_segments, segment_distances
from .types import Mesh, Rig, Skin, VoxelGrid

__all__ = ["bind", "BINDERS", "DEFAULT_RESOLUTION", "GEODESIC_DEFAULTS"]

#: Voxels along the height of the binding grid by default: the fit's (R = 200
#: and 260 measured no better on the posed anny bodies; benchmarks/bench_skin.py).
DEFAULT_RESOLUTION = 150

#: Options of the geodesic method: falloff ``alpha`` (the paper's), and ours:
#: ``power`` on the paper's weight, relative cut ``prune``, Laplacian smoothing
#: over ``smooth_length`` of the height in steps of ``smooth_step``,
#: ``joint_penalty``, ``facing`` and ``span`` (see the module docstring; 0
#: turns each off), and ``branches``: a joint's bone runs to all its children
#: ("all") or to the one that continues it
#: ("main", Blender's one tail per bone; measured better on CesiumMan and
#: KayKitMannequin, worse on RiggedFigure and MaleBaseMesh).
GEODESIC_DEFAULTS = {"alpha": 0.5, "power": 2.0, "prune": 0.02, "smooth_length": 0.02, "smooth_step": 0.5,
                     "joint_penalty": 3.0, "facing": 1.0, "span": 1.0,
                     "branches": "all"}

#: Maximum influences allowed per vertex.
MAX_INFLUENCES = 8

BINDERS = {}


def _register(name: str):
    def deco(fn):
        BINDERS[name] = fn
        return fn

    return deco


def _check(mesh, rig, method, max_influences, joints, grid) -> np.ndarray:
    """Validate the inputs; return the (j,) bool mask of joints that may get weight."""
    if not isinstance(mesh, Mesh):
        raise InputError(f"mesh must be an autorig_warp.types.Mesh, got {type(mesh).__name__}")
    if not isinstance(rig, Rig) or len(rig) == 0:
        raise InputError(f"rig must be an autorig_warp.types.Rig with joints, got {type(rig).__name__}")
    if method not in BINDERS:
        raise InputError(f"method must be one of {sorted(BINDERS)}, got {method!r}")
    if isinstance(max_influences, (bool, np.bool_)) or not isinstance(max_influences, numbers.Integral) or not 1 <= max_influences <= MAX_INFLUENCES:
        raise InputError(f"max_influences must be an int in [1, {MAX_INFLUENCES}], got {max_influences!r}")
    if len(mesh.faces) == 0:
        raise InputError(f"{mesh.name}: the mesh has no faces ({len(mesh.vertices)} vertices); nothing to bind")
    if grid is not None and not isinstance(grid, VoxelGrid):
        raise InputError(f"grid must be a VoxelGrid (from voxelize) or None, got {type(grid).__name__}")
    weighted = np.ones(len(rig), bool)
    if joints is not None:
        names = [joints] if isinstance(joints, str) else list(joints)
        missing = [n for n in names if n not in rig.names]
        if missing or not names:
            raise InputError(f"joints must name joints of the rig; unknown: {missing[:5] or 'none given'}")
        weighted[:] = False
        weighted[[rig.index(n) for n in names]] = True
    return weighted


def bind(
    mesh: Mesh,
    rig: Rig,
    *,
    method: str = "geodesic",
    max_influences: int = 4,
    grid: VoxelGrid | None = None,
    resolution: int = DEFAULT_RESOLUTION,
    joints=None,
    device="cpu",
    **options,
) -> Skin:
    """Skin weights binding ``mesh`` to ``rig``.

    Parameters
    ----------
    mesh : Mesh
        In the rig's frame and units; not modified.
    rig : Rig
        Its rest pose is the mesh's pose.
    method : {"geodesic", "nearest"}
        See the module docstring.
    max_influences : int, default 4
        Joints per vertex at most, 1 to 8.
    grid : VoxelGrid, optional
        The solid to measure distances in (geodesic); default
        ``voxelize(mesh, resolution)``. It must cover the mesh: vertices
        outside it are treated as outside the solid.
    resolution : int, default DEFAULT_RESOLUTION
        Voxels along the height when ``grid`` is not given.
    joints : sequence of str, optional
        The joints that may receive weight (default all: pass the deforming
        ones of a rig with helper or IK joints).
    device : str, default "cpu"
        Where the Warp kernels run.
    **options
        Method options (``GEODESIC_DEFAULTS`` for "geodesic").

    Returns
    -------
    Skin
        ``joints`` the rig's names; ``index`` (v, k) int32 and ``weight``
        (v, k) float32 with ``k == max_influences``, rows summing to 1,
        sorted by weight (unused slots index 0, weight 0); every vertex has
        weight.

    Raises
    ------
    InputError
        Bad arguments, a mesh without faces, or no weighted bone inside or
        near the mesh's solid.

    Examples
    --------
    >>> import autorig_warp as ar  # doctest: +SKIP
    >>> skin = ar.bind(mesh, result.rig)  # doctest: +SKIP
    >>> skin.weight.sum(axis=1)  # doctest: +SKIP
    array([1., 1., ...], dtype=float32)
    """
    weighted = _check(mesh, rig, method, max_influences, joints, grid)
    index, weight = BINDERS[method](mesh, rig, weighted, max_influences=int(max_influences), grid=grid,
                                    resolution=resolution, device=device, **options)
    return Skin(joints=rig.names, index=index, weight=weight, method=method)


def _top_k(dense: np.ndarray, k: int) -> tuple:
    """The ``k`` largest weights of each row of ``dense`` (v, j), normalised,
    largest first; unused slots index 0 weight 0."""
    k_eff = min(k, dense.shape[1])
    part = np.argpartition(-dense, k_eff - 1, axis=1)[:, :k_eff]
    vals = np.take_along_axis(dense, part, axis=1)
    order = np.argsort(-vals, axis=1, kind="stable")
    part = np.take_along_axis(part, order, axis=1)
    vals = np.take_along_axis(vals, order, axis=1)
    total = vals.sum(axis=1, keepdims=True)
    if np.any(total <= 0):
        raise AssertionError("a vertex lost all its weight; callers assign every vertex first")
    vals = vals / total
    index = np.zeros((len(dense), k), np.int32)
    weight = np.zeros((len(dense), k), np.float32)
    index[:, :k_eff] = np.where(vals > 0, part, 0)
    weight[:, :k_eff] = vals
    return index, weight


@_register("nearest")
def _bind_nearest(mesh, rig, weighted, *, max_influences, grid=None, resolution=DEFAULT_RESOLUTION, device="cpu", **options):
    """Each vertex to the joint whose bone segment is nearest (Euclidean), weight 1.

    The bones are the geodesic method's (:func:`~autorig_warp.skin.bones.bone_segments`):
    the solid is voxelized too, so that a leaf bone (a head, a toe) reaches
    the end of its part as it does there; without it a head would go to the
    neck, whose bone ends at the head's joint."""
    from .voxelize import voxelize

    if options:
        raise InputError(f"method 'nearest' takes no options, got {sorted(options)}")
    if grid is None:
        grid = voxelize(mesh, resolution, device=device)
    seg_a, seg_b, seg_bone = bone_segments(rig, weighted, grid)
    nearest = seg_bone[np.argmin(segment_distances(mesh.vertices, seg_a, seg_b), axis=1)]
    index = np.zeros((len(mesh.vertices), max_influences), np.int32)
    weight = np.zeros((len(mesh.vertices), max_influences), np.float32)
    index[:, 0] = nearest
    weight[:, 0] = 1.0
    return index, weight


from .skin import method as _geodesic_method  # noqa: E402,F401  (registers "geodesic")
