"""§3 Skeleton extraction: sequential, topology-preserving, directional thinning.

The paper follows Palágyi et al. (IPMI 2001): six sub-iterations per iteration,
one per direction; in each, the deletion candidates of that direction are
collected, then re-tested one by one against the current volume and deleted if
they still pass. The paper adds one change: the candidates are sorted before
the sequential pass. Here the collection runs as a parallel Warp kernel and the
ordered re-test as a one-thread Warp kernel with a loop.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .errors import InputError
from .kernels import thin as K
from .types import SkeletonVoxels, VoxelGrid

__all__ = ["thin", "thin_mask", "point_tests", "DIRECTIONS", "ORDERS"]

#: The six sub-iteration directions, in the order they run: (name, axis, sign).
#: Axis 1 is up (+Y), axis 2 the front (+Z), axis 0 the character's left (+X).
DIRECTIONS = (
    ("up", 1, +1),
    ("down", 1, -1),
    ("north", 2, +1),
    ("south", 2, -1),
    ("east", 0, +1),
    ("west", 0, -1),
)

ORDERS = ("paper", "distance")
SOURCES = ("filled", "solid")


def thin(
    grid: VoxelGrid,
    *,
    order: str = "paper",
    source: str = "filled",
    max_iterations: int | None = None,
    device: str = "cpu",
) -> SkeletonVoxels:
    """Thin the voxels of a grid to a one-voxel-thin curve skeleton (§3).

    Sequential 6-sub-iteration thinning with (26, 6) adjacency, after Palágyi
    et al. (2001), with the sort the paper adds. In each sub-iteration (up,
    down, north, south, east, west):

    1. a Warp kernel tests every object voxel in parallel and flags the
       deletion candidates of that direction: border voxels whose neighbour in
       that direction is background, that are simple points and are not curve
       end points (exactly one object 26-neighbour);
    2. the candidates are taken in a fixed order (below);
    3. one sequential pass, in that order, deletes each candidate that is still
       simple and still not an end point in the current volume.

    Iterations repeat until a whole iteration deletes nothing. Deleting one
    simple point at a time preserves the number of object components, of
    cavities and of tunnels, hence the Euler number.

    Orders
    ------
    ``"paper"``: the paper says "the first positions of the deletion candidate
    list will be filled with highest delete direction value voxels" (§3, last
    paragraph). We read the *delete direction value* of a voxel as its
    coordinate along the sub-iteration's deletion direction: in the "up"
    sub-iteration its y index, in "down" minus its y index, in "east" its x
    index, and so on. Candidates are re-tested from the highest value down, so
    the voxels outermost in the direction being peeled go first; ties are
    broken by flat voxel index (C order), which makes the result deterministic.

    ``"distance"``: candidates nearest to the background first (Euclidean
    distance transform of the input object), ties by flat index; the same order
    in every direction. This keeps the skeleton closer to the medial axis when
    two candidates compete for the same neighbourhood.

    Parameters
    ----------
    grid : VoxelGrid
        The voxelized mesh. It is not modified.
    order : {"paper", "distance"}
        Order of the sequential re-test, see above.
    source : {"filled", "solid"}
        Thin only the filled voxels (label > 1, the paper's choice, so that
        limbs closer than one voxel stay apart) or every non-empty voxel.
    max_iterations : int, optional
        Stop after this many full iterations (to show thinning progress); by
        default run until nothing changes.
    device : str
        Warp device the kernels run on.

    Returns
    -------
    SkeletonVoxels
        ``mask`` (X, Y, Z) bool on the grid's lattice, with its origin and pitch.

    References
    ----------
    K. Palágyi, E. Sorantin, E. Balogh, A. Kuba, C. Halmai, B. Erdőhelyi,
    K. Hausegger: A Sequential 3D Thinning Algorithm and Its Medical
    Applications. IPMI 2001, pp. 409-415.

    Examples
    --------
    >>> import numpy as np
    >>> from autorig_warp.types import VoxelGrid
    >>> labels = np.zeros((9, 30, 9), np.uint8); labels[2:7, 2:28, 2:7] = 2
    >>> skel = thin(VoxelGrid(labels, origin=np.zeros(3), pitch=1.0))
    >>> int(skel.mask.sum()) >= 20
    True
    """
    if not isinstance(grid, VoxelGrid):
        raise InputError(f"thin() needs a VoxelGrid, got {type(grid).__name__}")
    if source not in SOURCES:
        raise InputError(f"source must be one of {SOURCES}, got {source!r}")
    mask = grid.filled if source == "filled" else grid.solid
    out, iterations = thin_mask(mask, order=order, max_iterations=max_iterations, device=device)
    return SkeletonVoxels(mask=out, origin=grid.origin, pitch=grid.pitch, iterations=iterations)


def _order_keys(flat: np.ndarray, order: str, volume: np.ndarray) -> list:
    """For each direction, the object voxels' flat indices in re-test order.

    ``flat`` is ascending (C order), so a stable sort by the order's key
    alone breaks ties by flat index (= ``np.lexsort((flat, key))``); the
    coordinate keys are small integers, which numpy sorts by radix."""
    if order == "distance":
        from scipy.ndimage import distance_transform_edt

        dist = distance_transform_edt(volume).ravel()[flat]
        perm = flat[np.argsort(dist, kind="stable")]
        return [perm] * len(DIRECTIONS)
    _, py, pz = volume.shape
    coords = (flat // (py * pz), flat // pz % py, flat % pz)
    dtype = np.int16 if max(volume.shape) < 2**15 else np.int32
    perms = []
    for _, axis, sign in DIRECTIONS:
        # highest value along the direction first: ascending -sign * coordinate
        key = coords[axis].astype(dtype) if sign < 0 else -coords[axis].astype(dtype)
        perms.append(flat[np.argsort(key, kind="stable")])
    return perms


def thin_mask(
    mask: np.ndarray,
    *,
    order: str = "paper",
    max_iterations: int | None = None,
    device: str = "cpu",
) -> tuple:
    """Thin a boolean volume; the array form of :func:`thin`.

    Parameters
    ----------
    mask : (X, Y, Z) bool
        Object voxels. Not modified.
    order, max_iterations, device
        As in :func:`thin`.

    Returns
    -------
    skeleton : (X, Y, Z) bool
    iterations : int
        Full iterations run (the last one deleted nothing, unless stopped by
        ``max_iterations``).
    """
    mask = np.asarray(mask)
    if mask.ndim != 3:
        raise InputError(f"mask must be a 3-D array, got shape {mask.shape}")
    if order not in ORDERS:
        raise InputError(f"order must be one of {ORDERS}, got {order!r}")
    if max_iterations is not None and (isinstance(max_iterations, bool) or int(max_iterations) != max_iterations or max_iterations < 0):
        raise InputError(f"max_iterations must be a non-negative integer or None, got {max_iterations!r}")
    # one voxel of background around the volume: kernels then need no bounds checks
    volume = np.zeros(tuple(n + 2 for n in mask.shape), np.uint8)
    volume[1:-1, 1:-1, 1:-1] = mask.astype(bool, copy=False)
    if volume.size >= 2**31:
        raise InputError(f"volume of {volume.size} voxels is too large for 32-bit voxel indices")
    px, py, pz = volume.shape
    sx, sy = py * pz, pz
    flat = np.flatnonzero(volume.view(bool)).astype(np.int32)  # C order, ascending (a bool view: 8x faster)
    if len(flat) == 0:
        return np.zeros(mask.shape, bool), 0
    perms = _order_keys(flat, order, volume)
    offsets = [(sx, sy, 1)[axis] * sign for _, axis, sign in DIRECTIONS]

    with wp.ScopedDevice(device):
        result, iterations = _thin_launches(volume, perms, offsets, sx, sy, max_iterations)
    return result[1:-1, 1:-1, 1:-1].astype(bool), iterations


def _thin_launches(volume, perms, offsets, sx, sy, max_iterations) -> tuple:
    """The thinning loop as two launches per sub-iteration (§3): the
    directional deletion candidates found in parallel, one thread per object
    voxel, then the sequential recheck in one thread. On the CPU, Warp runs a
    launch's threads one after another, so one kernel for the whole loop
    would save about 5 ms a body; the parallel form is kept on every device
    (it is the design's, and what a GPU runs). Returns (volume, iterations)."""
    vol = wp.array(volume.ravel(), dtype=wp.uint8)
    deleted = wp.zeros(1, dtype=wp.int32)
    flag = wp.empty(len(perms[0]), dtype=wp.uint8)
    orders = [wp.array(p, dtype=wp.int32) for p in perms]
    iterations = 0
    last = 0
    while max_iterations is None or iterations < max_iterations:
        for d in range(len(DIRECTIONS)):
            n = orders[d].shape[0]
            wp.launch(K.find_candidates, dim=n, inputs=[vol, orders[d], offsets[d], sx, sy], outputs=[flag])
            wp.launch(K.delete_sequential, dim=1, inputs=[orders[d], flag, n, sx, sy], outputs=[vol, deleted])
        iterations += 1
        total = int(deleted.numpy()[0])
        if total == last:
            break
        last = total
        # drop deleted voxels from the orders: later launches test only what is left
        alive = vol.numpy()
        orders = [wp.array(p[alive[p] != 0], dtype=wp.int32) for p in (o.numpy() for o in orders)]
    return vol.numpy().reshape(volume.shape), iterations


def point_tests(neighbourhoods, *, device: str = "cpu") -> tuple:
    """Evaluate the kernels' simple-point and end-point tests.

    Parameters
    ----------
    neighbourhoods : (n,) uint32 or (n, 3, 3, 3) bool
        Packed 3x3x3 neighbourhoods (bit ``(dx+1)*9 + (dy+1)*3 + (dz+1)``) or
        the cubes themselves.

    Returns
    -------
    simple : (n,) bool
    end : (n,) bool
    """
    nbs = np.asarray(neighbourhoods)
    if nbs.ndim == 4:
        if nbs.shape[1:] != (3, 3, 3):
            raise InputError(f"neighbourhood cubes must be (n, 3, 3, 3), got {nbs.shape}")
        weights = (np.uint32(1) << np.arange(27, dtype=np.uint32)).reshape(3, 3, 3)
        nbs = (nbs.astype(bool) * weights).reshape(len(nbs), -1).sum(axis=1).astype(np.uint32)
    nbs = nbs.astype(np.uint32).ravel()
    with wp.ScopedDevice(device):
        a = wp.array(nbs, dtype=wp.uint32)
        simple = wp.empty(len(nbs), dtype=wp.uint8)
        end = wp.empty(len(nbs), dtype=wp.uint8)
        wp.launch(K.simple_and_end, dim=len(nbs), inputs=[a], outputs=[simple, end])
        return simple.numpy().astype(bool), end.numpy().astype(bool)
