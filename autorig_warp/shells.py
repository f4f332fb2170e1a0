"""How many shells a mesh is made of, and which are open (for §2's fill).

:func:`mesh_shells` tells :func:`~autorig_warp.voxelize.voxelize` whether a
mesh is one closed surface (one flood fill does) or needs each shell filled
on its own, and :func:`merge_shells` then makes one solid of them;
:func:`~autorig_warp.pipeline.detach_props` uses the shells too.
"""

from __future__ import annotations

import numpy as np

from .types import Mesh, VoxelGrid

__all__ = ["mesh_shells", "merge_shells", "NEAR_REACH"]

#: Two shells' interiors closer than this many voxels (through surface voxels
#: only, away from the outside) touch: the surface between them is merged.
NEAR_REACH = 2


# the last mesh asked about and its answer: the voxelization asks, and the
# fit's detach_props may ask again about the same (immutable) record
_LAST: tuple = (None, None)


def mesh_shells(mesh: Mesh) -> tuple:
    """How many separate shells a mesh has, and how many open (boundary) edges.

    Vertices at the same position are welded first (to 1e-9 of the mesh's
    extent), so a mesh whose triangles do not share vertices, or that repeats
    them, counts as the surface it draws. The answer for the last mesh asked
    about is kept (a :class:`~autorig_warp.types.Mesh` cannot change), so
    asking twice costs nothing; its arrays are read-only.

    Returns
    -------
    shells : int
        Connected components of the welded triangles.
    open_edges : int
        Edges used by exactly one triangle (0 for a closed mesh).
    face_shell : (m,) int64
        The shell of each triangle, numbered from 0.
    open_shell : (shells,) bool
        Whether each shell has open edges.
    """
    import weakref

    global _LAST
    ref, kept = _LAST
    if ref is not None and ref() is mesh:
        return kept
    found = _count_shells(mesh)
    for array in found[2:]:
        array.setflags(write=False)
    _LAST = (weakref.ref(mesh, _forget), found)  # dropped with the mesh (face_shell is a face's worth of int64)
    return found


def _forget(ref) -> None:
    global _LAST
    if _LAST[0] is ref:
        _LAST = (None, None)


def _count_shells(mesh: Mesh) -> tuple:
    """:func:`mesh_shells`, computed."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if _closed_and_connected(mesh.faces, len(mesh.vertices)):
        # welding merges vertices only: the welded mesh is one shell too, and
        # every edge it has is used by an even number of triangles (each of its
        # unwelded edges was), so none once
        return 1, 0, np.zeros(len(mesh.faces), np.int64), np.zeros(1, bool)
    v = mesh.vertices
    extent = float(np.ptp(v, axis=0).max()) or 1.0
    # from the low corner: coordinates far from the origin would overflow int64
    q = np.round((v - v.min(axis=0)) / (1e-9 * extent)).astype(np.int64)
    # weld by sorting the quantised positions (lexsort and diff: ~20x faster than unique(axis=0))
    order = np.lexsort(q.T[::-1])
    new = np.ones(len(q), bool)
    new[1:] = np.any(np.diff(q[order], axis=0) != 0, axis=1)
    weld = np.empty(len(q), np.int64)
    weld[order] = np.cumsum(new) - 1
    n = int(weld.max()) + 1 if len(weld) else 0
    f = weld[mesh.faces]
    a = np.minimum(f, f[:, [1, 2, 0]]).ravel()
    b = np.maximum(f, f[:, [1, 2, 0]]).ravel()
    real = a != b
    a, b = a[real], b[real]
    keys = a * n + b
    keys.sort()
    starts = np.flatnonzero(np.concatenate([[True], keys[1:] != keys[:-1], [True]]))
    counts = np.diff(starts)
    edges = np.column_stack([a, b])
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    first = comp[f[:, 0]]
    if (first == first[0]).all():  # the common case, one shell: no sort needed
        shell_ids, face_shell = first[:1], np.zeros(len(f), np.int64)
    else:
        shell_ids, face_shell = np.unique(first, return_inverse=True)
    single = keys[starts[:-1][counts == 1]]
    open_shell = np.zeros(len(shell_ids), bool)
    open_shell[np.searchsorted(shell_ids, comp[single // max(n, 1)])] = True
    return int(len(shell_ids)), int((counts == 1).sum()), face_shell.astype(np.int64).ravel(), open_shell


def _closed_and_connected(faces: np.ndarray, n: int) -> bool:
    """Whether the triangles, as indexed (no welding), use every edge an
    even number of times and are all connected: the common case of a
    welded, closed body, decided without the weld's sort of the vertices
    (about a third of :func:`mesh_shells`' time on a body). The connection
    by union-find over the edges in one Warp thread
    (:func:`~autorig_warp.kernels.shells.all_connected`)."""
    import warp as wp

    from .kernels import shells as kernels

    if len(faces) == 0 or n == 0 or n >= 2**31:
        return False
    turned = faces[:, [1, 2, 0]]
    a, b = np.minimum(faces, turned).ravel(), np.maximum(faces, turned).ravel()
    real = a != b
    keys = a[real] * n + b[real]
    keys.sort()
    starts = np.flatnonzero(np.concatenate([[True], keys[1:] != keys[:-1], [True]]))
    if len(keys) == 0 or (np.diff(starts) % 2).any():
        return False
    edges = keys[starts[:-1]]
    parent = wp.array(np.arange(n, dtype=np.int32), dtype=wp.int32, device="cpu")
    connected = wp.zeros(1, dtype=wp.int32, device="cpu")
    wp.launch(kernels.all_connected, dim=1, device="cpu",
              inputs=[wp.array(edges // n, dtype=wp.int64, device="cpu"), wp.array(edges % n, dtype=wp.int64, device="cpu"),
                      wp.array(np.ascontiguousarray(faces[:, 0]), dtype=wp.int64, device="cpu")],
              outputs=[parent, connected])
    return bool(connected.numpy()[0])


def merge_shells(labels: np.ndarray, interiors: np.ndarray, near: np.ndarray) -> np.ndarray:
    """Make one solid of a mesh's several shells.

    A mesh made of several shells (eyes, teeth, clothes, a body built of
    separate limbs, rigid robot parts) has surfaces inside the body, and parts
    that only touch. Left as surface, those would cut the interior into
    pieces and cavities, and the skeleton would break up. So:

    * empty voxels inside some shell become filled (label 2): a shell with a
      hole lets the global flood fill in, its own winding number does not;
    * surface voxels inside another shell, or between the interiors of two
      shells that touch (within :data:`NEAR_REACH` voxels of both, away from
      the outside), become inner surface (label 3, which counts as
      filled, as labels > 1 do in the paper).

    A shell's own outer surface stays surface: a single closed body is
    unchanged, and parts that are apart stay apart.

    Parameters
    ----------
    labels : (X, Y, Z) uint8
        After the global fill; modified in place.
    interiors : (X, Y, Z) bool
        Voxels strictly inside at least one shell.
    near : (X, Y, Z) uint8
        For each voxel, how many shells' interiors lie within
        :data:`NEAR_REACH` voxels of it.
    """
    from scipy import ndimage

    np.copyto(labels, VoxelGrid.FILLED, where=(labels == VoxelGrid.EMPTY) & interiors)
    touching = ndimage.binary_dilation(labels == VoxelGrid.EMPTY, structure=ndimage.generate_binary_structure(3, 1))
    inner = (labels == VoxelGrid.SURFACE) & (interiors | ((near >= 2) & ~touching))
    np.copyto(labels, VoxelGrid.INNER_SURFACE, where=inner)
    return labels
