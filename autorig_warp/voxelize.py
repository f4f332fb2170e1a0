"""§2 Model voxelization: a triangle mesh to a labelled voxel grid.

The paper's three steps, one function each:

1. Space voxelization (:func:`grid_for`): a box around the mesh cut into cubic
   voxels, ``R`` of them along the height axis.
2. Mesh voxelization (Warp kernels in :mod:`autorig_warp.kernels.voxel`): every
   voxel a triangle passes through becomes surface (label 1). The paper paints
   triangles with a 3D midpoint-line algorithm; we use an exact triangle/box
   overlap test instead, which is conservative (no voxel a triangle crosses is
   missed) and still parallel per triangle.
3. Filling (:func:`fill_interior`): empty voxels the outside cannot reach become
   filled (label 2).

Precision: the kernels work in float64 grid coordinates. Float32 would put
grid coordinates of up to ~1026 on a lattice of 6e-5 voxel (its spacing between
512 and 1024), 60 times the surface tolerance, so whether a triangle near a
voxel face marks the voxel would depend on rounding; in float64 the rounding is
~1e-13 voxel and the tolerance alone decides. Float64 costs nothing on the CPU
and little on data-centre GPUs; the kernel is not the bottleneck either way.
"""

from __future__ import annotations

import numbers
from typing import NamedTuple

import numpy as np

from .errors import InputError
from .shells import NEAR_REACH, merge_shells, mesh_shells
from .types import Mesh, VoxelGrid

__all__ = ["voxelize", "grid_for", "fill_interior", "merge_shells", "mesh_shells", "estimate_bytes", "GridSpec", "FILLS"]

#: Allowed values of ``resolution`` (voxels along the height axis), inclusive.
RESOLUTION_RANGE = (16, 1024)

#: Largest memory (bytes) :func:`voxelize` may use; larger grids are refused.
MAX_BYTES = 4 * 2**30

#: A voxel is surface when a triangle meets its box grown by this much on every
#: side, in voxels (1e-6 of the pitch). It makes a triangle lying exactly on a
#: voxel face mark the voxels on both sides, whatever the rounding of its
#: coordinates (float64 rounding is ~1e-13 voxel), and it admits voxels the
#: surface misses by at most this distance.
SURFACE_TOL = 1e-6

# Launch dimensions are int32 in Warp.
_MAX_WORK_ITEMS = 2**31 - 1


class GridSpec(NamedTuple):
    """Where a voxel grid lies in the mesh's frame.

    Attributes
    ----------
    origin : (3,) float64
        World position of the corner of voxel (0, 0, 0).
    pitch : float
        Edge length of the cubic voxels.
    shape : tuple of 3 int
        Voxels along X, Y, Z, the one-voxel margin included.
    """

    origin: np.ndarray
    pitch: float
    shape: tuple


def _check_resolution(resolution) -> int:
    if isinstance(resolution, (bool, np.bool_)) or not isinstance(resolution, numbers.Integral):
        raise InputError(
            f"resolution must be an int in [{RESOLUTION_RANGE[0]}, {RESOLUTION_RANGE[1]}], "
            f"got {resolution!r} ({type(resolution).__name__})"
        )
    lo, hi = RESOLUTION_RANGE
    if not lo <= resolution <= hi:
        raise InputError(f"resolution must be in [{lo}, {hi}] voxels along the height, got {resolution}")
    return int(resolution)


def _check_mesh(mesh) -> None:
    if not isinstance(mesh, Mesh):
        raise InputError(f"mesh must be an autorig_warp.types.Mesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise InputError(f"{mesh.name}: the mesh has no faces ({len(mesh.vertices)} vertices); nothing to voxelize")


#: Empty voxel layers around the mesh on every side of the grid. The grid
#: convention, stated once: a grid for ``R`` voxels of height has
#: ``R + 2 * MARGIN`` layers along Y, so the body's height in voxels is
#: ``shape[1] - 2 * MARGIN`` (:func:`height_voxels`).
MARGIN = 1


def height_voxels(shape) -> int:
    """The body's height in voxels of a grid of this shape (its Y layers less the margins)."""
    return int(shape[1]) - 2 * MARGIN


#: Heights a mesh may have, in its units: lengths whose cube (a volume, the
#: memory estimate) stays a finite, non-zero float64.
HEIGHT_RANGE = (1e-100, 1e100)
#: How far from the origin a mesh may lie, in multiples of its height: there
#: float64 still resolves a voxel to 1e-4 of its size at R = 1024
#: (2.2e-16 x 1e9 x 1024 ~ 2e-4); farther, nearby vertices merge.
MAX_OFFSET = 1e9


def _check_magnitude(mesh: Mesh, lo: np.ndarray, hi: np.ndarray, height: float) -> None:
    """Refuse, with the reason, a mesh whose numbers float64 cannot voxelize."""
    if not HEIGHT_RANGE[0] <= height <= HEIGHT_RANGE[1]:
        raise InputError(
            f"{mesh.name}: the mesh is {height:.3g} units tall, outside {HEIGHT_RANGE[0]:g}..{HEIGHT_RANGE[1]:g}: "
            "its voxels' volumes would not be finite floats; rescale the mesh"
        )
    far = float(np.max(np.abs(np.concatenate([lo, hi]))))
    if far > MAX_OFFSET * height:
        raise InputError(
            f"{mesh.name}: the mesh lies {far:.3g} units from the origin, more than {MAX_OFFSET:g} times its "
            f"height ({height:.3g}): float64 coordinates there cannot resolve its voxels; move it nearer the origin"
        )


def corners_of(points: np.ndarray, mask: np.ndarray | None = None) -> tuple:
    """(lo, hi), each (3,): the least and greatest coordinate of the (masked)
    rows of ``points`` (n, 3), column by column: the same numbers as
    ``points[mask].min(axis=0)`` and ``.max(axis=0)``, ten times faster (a
    reduction across the rows of an (n, 3) array runs three values at a time)."""
    if mask is not None and not mask.all():
        cols = [points[:, k][mask] for k in range(3)]
    else:
        cols = [points[:, k] for k in range(3)]
    return np.array([c.min() for c in cols]), np.array([c.max() for c in cols])


def grid_for(mesh: Mesh, resolution: int = 150) -> GridSpec:
    """The grid :func:`voxelize` uses for ``mesh`` (§2, step 1: space voxelization).

    The grid is the mesh's bounding box with one empty voxel of margin on
    every side. Voxels are cubes of ``pitch = height / resolution``, so exactly
    ``resolution`` voxels span the height (Y) and ``shape[1] == resolution + 2``.
    Along X and Z the box is rounded up to whole voxels (at least one) and the
    mesh is centred in it, so a left-right symmetric body gets a symmetric grid.

    Parameters
    ----------
    mesh : Mesh
        In the canonical +Y-up frame. Only vertices used by faces count.
    resolution : int
        Voxels along the height, in ``RESOLUTION_RANGE``.

    Returns
    -------
    GridSpec
        ``origin`` (3,) float64, ``pitch`` float, ``shape`` (3,) tuple of int.

    Raises
    ------
    InputError
        If ``resolution`` is not an int in range, the mesh has no faces, its
        height is zero or outside :data:`HEIGHT_RANGE`, or it lies farther
        than :data:`MAX_OFFSET` heights from the origin.

    Examples
    --------
    >>> import numpy as np
    >>> from autorig_warp.types import Mesh
    >>> tet = Mesh([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> spec = grid_for(tet, 16)
    >>> spec.shape, spec.pitch
    ((10, 18, 10), 0.125)
    """
    resolution = _check_resolution(resolution)
    _check_mesh(mesh)
    # = mesh.bounds, without its np.unique (4 ms on a 27k-face body)
    used = np.zeros(len(mesh.vertices), bool)
    used[mesh.faces.ravel()] = True
    lo, hi = corners_of(mesh.vertices, used)
    with np.errstate(over="ignore"):  # +-1e308 corners: an infinite height, refused below with the reason
        height = float(hi[1] - lo[1])
    if not height > 0:
        raise InputError(
            f"{mesh.name}: the mesh has zero height (all vertices at y = {lo[1]:g}); "
            "the grid is sized by the height along +Y"
        )
    _check_magnitude(mesh, lo, hi, height)
    pitch = height / resolution
    extent = (hi - lo) / pitch
    # the 1e-9 keeps an extent of a whole number of voxels from gaining one
    # through rounding; a mesh poking out by that little is clamped to the
    # interior by the kernels anyway
    inner = np.maximum(1, np.ceil(extent - 1e-9)).astype(np.int64)
    inner[1] = resolution
    origin = (lo + hi) / 2 - (inner / 2 + MARGIN) * pitch
    origin[1] = lo[1] - MARGIN * pitch
    shape = tuple(int(n) + 2 * MARGIN for n in inner)
    return GridSpec(origin=origin, pitch=pitch, shape=shape)


def estimate_bytes(shape, n_faces: int) -> int:
    """Peak memory :func:`voxelize` needs for a grid of ``shape`` and a mesh
    of ``n_faces`` triangles: :func:`autorig_warp.memory.voxelize_bytes`, the
    one place that counts a fit's memory (an InputError for a grid of no size)."""
    from .memory import voxelize_bytes

    return voxelize_bytes(shape, n_faces)


def fill_interior(labels: np.ndarray) -> np.ndarray:
    """Label 2 on every empty voxel the outside cannot reach (§2, step 3).

    The outside is the 6-connected component of empty voxels holding voxel
    (0, 0, 0); the margin guarantees it is empty and that the whole margin
    belongs to it. Every other empty voxel (the body's interior, and any
    closed pocket) becomes filled. Paths go through faces only (6-connected),
    so a surface that is closed in the 26-connected sense, as a conservative
    voxelization of a closed mesh is, keeps the outside out.

    Parameters
    ----------
    labels : (X, Y, Z) uint8
        0 empty, 1 surface. Modified in place (callers pass their own array).

    Returns
    -------
    (X, Y, Z) uint8
        ``labels``, with 2 on the interior.

    Notes
    -----
    When the grid's boundary layer is empty (the margin), the pieces of
    empty voxels are searched only among the voxels with a non-empty voxel
    on both sides along every axis (:func:`_fill_enclosed`): the others see
    the boundary along a row, so they are outside. The same voxels are
    filled as by labelling every empty voxel (``scipy.ndimage.label``, which
    the other grids still use), in about a quarter of the time on a body.
    """
    from scipy import ndimage  # deferred: importing scipy.ndimage costs ~0.1 s

    if labels.ndim == 3 and labels.dtype == np.uint8 and labels.flags.c_contiguous and _boundary_empty(labels):
        return _fill_enclosed(labels)
    components, _ = ndimage.label(labels == 0, structure=ndimage.generate_binary_structure(3, 1))
    outside = components[0, 0, 0]
    # component 0 is the surface; every other one but the outside is interior
    inside = components != outside
    inside &= components != 0
    np.copyto(labels, VoxelGrid.FILLED, where=inside)
    return labels


def _boundary_empty(labels: np.ndarray) -> bool:
    return not (labels[[0, -1]].any() or labels[:, [0, -1]].any() or labels[:, :, [0, -1]].any())


def _fill_enclosed(labels: np.ndarray) -> np.ndarray:
    """:func:`fill_interior` of a grid whose boundary layer is empty, by the
    Warp kernels :func:`~autorig_warp.kernels.voxel.column_ends` and
    :func:`~autorig_warp.kernels.voxel.fill_enclosed` on the CPU (``labels``
    is host memory, modified in place through a Warp view of it)."""
    import warp as wp

    from .kernels import voxel as kernels

    nx, ny, nz = labels.shape
    ends = []
    for shape in ((nx, ny), (nx, nz), (ny, nz)):
        e = np.empty(shape + (2,), np.int32)
        e[..., 0], e[..., 1] = 2**30, -1  # an empty column: first > last (no overflow at first + 1)
        ends.append(wp.array(e, dtype=wp.int32, device="cpu"))
    grid = wp.array(labels, dtype=wp.uint8, device="cpu", copy=False)
    walls = wp.array(np.flatnonzero(labels != 0), dtype=wp.int64, device="cpu")  # ascending
    wp.launch(kernels.column_ends, dim=1, inputs=[walls, ny, nz], outputs=ends, device="cpu")
    # the voxels strictly between a Z column's ends bound the search's queue
    span = ends[0].numpy()
    room = int(np.maximum(span[..., 1].astype(np.int64) - span[..., 0] - 1, 0).sum())
    queue = wp.empty(max(room, 1), dtype=wp.vec3i, device="cpu")
    wp.launch(kernels.fill_enclosed, dim=1, inputs=[*ends, wp.uint8(VoxelGrid.FILLED)], outputs=[grid, queue],
              device="cpu")
    return labels


def _shell_solids(corners: np.ndarray, face_shell: np.ndarray, open_shell: np.ndarray, shape: tuple,
                  mark, wind) -> tuple:
    """Each shell voxelized and filled on its own, in its own bounding box
    (one voxel of margin): a closed shell by flood fill, an open one by its
    winding number. Returns (interiors, near) for :func:`merge_shells`."""
    from scipy import ndimage

    six = ndimage.generate_binary_structure(3, 1)
    interiors = np.zeros(shape, bool)
    near = np.zeros(shape, np.uint8)
    order = np.argsort(face_shell, kind="stable")
    bounds = np.flatnonzero(np.diff(face_shell[order])) + 1
    for faces in np.split(order, bounds):
        tri = corners[faces]
        lo = np.maximum(np.floor(tri.reshape(-1, 3).min(axis=0)).astype(int) - 1, 0)
        hi = np.minimum(np.ceil(tri.reshape(-1, 3).max(axis=0)).astype(int) + 2, shape)
        sub_shape = tuple(int(n) for n in hi - lo)
        box = tuple(slice(a, b) for a, b in zip(lo, hi))
        sub = wind(tri - lo, sub_shape) if open_shell[face_shell[faces[0]]] else fill_interior(mark(tri - lo, sub_shape))
        interiors[box] |= sub == VoxelGrid.FILLED
        near[box] += ndimage.binary_dilation(sub == VoxelGrid.FILLED, structure=six, iterations=NEAR_REACH).astype(np.uint8)
    return interiors, near


FILLS = ("auto", "flood", "winding")

#: Voxels by which walls are thickened to find the voxels that the winding
#: number must decide (see ``voxelize``): holes up to about twice this wide
#: are sealed for that search.
WINDING_SEAL = 3


def _per_triangle(device) -> bool:
    """Whether the surface is marked by one thread per triangle, all of its
    columns (:func:`~autorig_warp.kernels.voxel.mark_surface_serial`): on the
    CPU, where threads run in turn, this saves counting, scanning and
    searching the work items that keep a GPU's threads even."""
    return bool(device.is_cpu)


def _thicken(mask: np.ndarray, voxels: int) -> np.ndarray:
    from scipy import ndimage

    return ndimage.binary_dilation(mask, structure=np.ones((3, 3, 3), bool), iterations=voxels)


def _reached_from_margin(free: np.ndarray) -> np.ndarray:
    """Voxels of ``free`` 6-connected to voxel (0, 0, 0) (the margin)."""
    from scipy import ndimage

    free = free.copy()
    free[0, :, :] = free[-1, :, :] = free[:, 0, :] = free[:, -1, :] = free[:, :, 0] = free[:, :, -1] = True
    lab, _ = ndimage.label(free, structure=ndimage.generate_binary_structure(3, 1))
    return lab == lab[0, 0, 0]


def voxelize(mesh: Mesh, resolution: int = 150, *, fill: str = "auto", device="cpu") -> VoxelGrid:
    """Voxelize a closed triangle mesh into surface and interior voxels (§2).

    Surface (label 1): every voxel that a triangle meets, tested exactly with
    the separating-axis theorem (Akenine-Möller) on the voxel's box grown by
    ``SURFACE_TOL`` (1e-6 voxel): none that a triangle crosses is missed, none
    farther than that from the surface is marked, and a triangle lying exactly
    on a voxel face marks the voxels on both sides (except margin voxels, which
    stay empty). Zero-area triangles mark the voxels their segment or point
    meets.

    Interior (label 2): the empty voxels not reachable from the margin through
    empty voxels (6-connected, :func:`fill_interior`); closed pockets inside
    the mesh are filled too. On a mesh with a hole the result depends on the
    hole's width: a hole narrower than a voxel is sealed by the surface voxels
    of its rim (every voxel over the hole also touches the rim), and the
    interior fills as if the mesh were closed; a hole wide enough for a voxel
    to pass through untouched (two voxels or more, depending on where it falls
    on the lattice) lets the outside in, and the interior stays empty.

    Meshes that are not one closed shell (``fill="auto"``, see
    :func:`mesh_shells`): each shell is also filled on its own, in its
    bounding box, a closed one by flood fill and one with open edges (holes)
    by its winding number (a voxel centre the surface winds around more than
    half a turn is inside; Warp's BVH query), which a hole does not break;
    then :func:`merge_shells` makes one solid of them (label 3 on inner
    surfaces).

    Parameters
    ----------
    mesh : Mesh
        Triangle mesh in the canonical +Y-up frame; not modified.
    resolution : int, default 150
        Voxels along the height (Y); the paper finds 121-149 best. In
        ``RESOLUTION_RANGE`` (16-1024).
    fill : {"auto", "flood", "winding"}
        Interior by flood fill from the margin (the paper's), by winding
        number, or chosen from the mesh (default).
    device : str or warp.context.Device, default "cpu"
        Where the kernels run ("cpu", "cuda:0", ...).

    Returns
    -------
    VoxelGrid
        ``labels`` (X, Y, Z) uint8 with ``Y == resolution + 2`` (0 empty,
        1 surface, 2 filled), ``origin`` (3,) float64 (corner of voxel
        (0, 0, 0)), ``pitch`` float (``mesh.height / resolution``). See
        :func:`grid_for`.

    Raises
    ------
    InputError
        If ``mesh`` is not a :class:`Mesh`, has no faces or zero height, if
        ``resolution`` is not an int in range, or if the grid would need more
        than ``MAX_BYTES`` of memory (the message names the estimate).

    Examples
    --------
    >>> from autorig_warp.types import Mesh
    >>> tet = Mesh([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    >>> grid = voxelize(tet, 16)
    >>> grid.shape
    (10, 18, 10)
    >>> bool(grid.surface.any() and grid.filled.any())
    True
    """
    import warp as wp  # deferred: initialising Warp is the first-call cost

    from .kernels import voxel as kernels

    if fill not in FILLS:
        raise InputError(f"fill must be one of {FILLS}, got {fill!r}")
    spec = grid_for(mesh, resolution)
    n_faces = len(mesh.faces)
    need = estimate_bytes(spec.shape, n_faces)
    if need > MAX_BYTES:
        raise InputError(
            f"{mesh.name}: a {spec.shape[0]} x {spec.shape[1]} x {spec.shape[2]} grid at resolution "
            f"{resolution} needs about {need / 2**30:.2f} GiB, more than the limit of "
            f"{MAX_BYTES / 2**30:.2f} GiB (autorig_warp.voxelize.MAX_BYTES); lower the resolution"
        )

    device = wp.get_device(device)
    corners = (mesh.vertices - spec.origin) / spec.pitch  # grid coordinates, a new array
    tris_all = np.take(corners, mesh.faces, axis=0)  # (m, 3, 3); = corners[mesh.faces], 5x faster

    def mark(tris_grid: np.ndarray, grid_shape: tuple):
        """Surface voxels (label 1) of triangles in grid coordinates, on a
        Warp array of ``grid_shape``."""
        n = len(tris_grid)
        shape_i = wp.vec3i(*grid_shape)
        tol = wp.float64(SURFACE_TOL)
        tris = wp.array(tris_grid, dtype=wp.vec3d, device=device)
        if _per_triangle(device):
            out = wp.zeros(grid_shape, dtype=wp.uint8, device=device)
            wp.launch(kernels.mark_surface_serial, dim=n, inputs=[tris, shape_i, tol], outputs=[out], device=device)
            return out
        counts = wp.empty(n, dtype=wp.int64, device=device)
        wp.launch(kernels.count_items, dim=n, inputs=[tris, shape_i, tol], outputs=[counts], device=device)
        ends = wp.empty(n, dtype=wp.int64, device=device)
        wp.utils.array_scan(counts, ends, inclusive=True)
        work = int(ends[n - 1 :].numpy()[0])
        if work > _MAX_WORK_ITEMS:
            raise InputError(
                f"{mesh.name}: the triangles need {work} work items at resolution {resolution}, "
                f"more than one launch can hold ({_MAX_WORK_ITEMS}); lower the resolution"
            )
        out = wp.zeros(grid_shape, dtype=wp.uint8, device=device)
        if work:
            wp.launch(kernels.mark_surface, dim=work, inputs=[tris, ends, shape_i, tol], outputs=[out], device=device)
        return out

    def wind(tris_grid: np.ndarray, grid_shape: tuple) -> np.ndarray:
        """Surface and winding-number interior of triangles, on the host."""
        out = mark(tris_grid, grid_shape)
        points = tris_grid.reshape(-1, 3).astype(np.float32)
        wmesh = wp.Mesh(
            points=wp.array(points, dtype=wp.vec3, device=device),
            indices=wp.array(np.arange(len(points), dtype=np.int32), dtype=wp.int32, device=device),
            support_winding_number=True,
        )
        # Most voxels are plainly outside: those a flood fill reaches even
        # past walls thickened by WINDING_SEAL voxels (a hole narrower than
        # twice that is sealed). Only the rest are queried; if the hole is
        # wider (nothing left to query), every voxel is.
        surface = out.numpy() != 0
        sealed = _thicken(surface, WINDING_SEAL)
        candidates = ~_reached_from_margin(~sealed)
        if not (candidates & ~surface).any():
            candidates[:] = True
        cand = wp.array(candidates.astype(np.uint8), dtype=wp.uint8, device=device)
        wp.launch(kernels.fill_by_winding, dim=grid_shape, inputs=[wmesh.id, wp.vec3i(*grid_shape), cand, out],
                  outputs=[out], device=device)
        return out.numpy()

    if fill == "winding":
        host = wind(tris_all, spec.shape)
    else:
        # numpy() synchronises; on the CPU it is a view of Warp's memory, which
        # fill_interior may modify: nobody else holds that array
        host = fill_interior(mark(tris_all, spec.shape).numpy())
    if fill == "auto":
        shells, open_edges, face_shell, open_shell = mesh_shells(mesh)
        if shells > 1 or open_edges:

            def surface_only(tris_grid, grid_shape):
                return mark(tris_grid, grid_shape).numpy()

            interiors, near = _shell_solids(tris_all, face_shell, open_shell, spec.shape, surface_only, wind)
            merge_shells(host, interiors, near)
    return VoxelGrid(labels=host, origin=spec.origin, pitch=spec.pitch)
