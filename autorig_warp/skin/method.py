"""The "geodesic" binding method (Dionne and de Lasa, SCA 2013), step by step.

See :mod:`autorig_warp.bind` for which choices are the paper's and which are
ours. Every step is a function of arrays so that the notebook and the tests
can look at it.
"""

from __future__ import annotations

import numpy as np

from ..bind import GEODESIC_DEFAULTS, _register, _top_k
from ..errors import InputError
from ..types import Mesh, VoxelGrid
from .bones import bone_segments, segment_distances, segment_flags
from .geodesic import solid_distances, vertex_distances

__all__ = ["falloff", "smooth_weights", "smoothing_iterations", "fill_missing", "vertex_adjacency", "vertex_normals",
           "OUTSIDE_REACH"]

#: Smoothing steps times vertices at most (see ``smoothing_iterations``):
#: 20 steps up to 100k vertices, fewer beyond.
SMOOTH_WORK = 2_000_000

#: A bone whose segment meets no solid voxel is seeded at its nearest solid
#: voxel when that lies within this fraction of the height (a joint just
#: outside the surface); farther (an IK target, a helper), it gets no weight.
OUTSIDE_REACH = 0.02


def falloff(dist: np.ndarray, height: float, alpha: float) -> np.ndarray:
    """The paper's falloff, ``w = (1 / ((1 - alpha) d + alpha d^2))^2``.

    Parameters
    ----------
    dist : (v, s) float
        Distances in mesh units; ``inf`` for empty slots.
    height : float
        The mesh's height: ``d`` is taken in hundredths of it (ours).
    alpha : float
        In [0, 1]: 0 falls off as ``d^-2``, 1 as ``d^-4``.

    Returns
    -------
    (v, s) float64
        Zero for empty slots; a distance of 0 counts as a hundredth of a
        percent of the height (no infinite weight).
    """
    d = np.maximum(dist / (0.01 * height), 1e-2)
    with np.errstate(over="ignore", invalid="ignore"):
        w = 1.0 / ((1.0 - alpha) * d + alpha * d * d) ** 2
    return np.where(np.isfinite(dist), w, 0.0)


def vertex_normals(mesh: Mesh) -> np.ndarray:
    """(v, 3) float64 area-weighted vertex normals, unit length (zero for a
    vertex of no face or of zero-area faces only).

    Outward where the faces wind counter-clockwise seen from outside; all
    turned when the faces enclose a negative volume about the vertices'
    centroid (an inside-out file: the facing term needs outward normals).
    Ours. Part by part would be finer, but a glTF mesh's parts are mostly
    patches cut at its UV seams, whose volumes say nothing.
    """
    tri = mesh.vertices[mesh.faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # twice the area, along the face normal
    out = np.zeros((len(mesh.vertices), 3))
    for k in range(3):
        out += np.stack([np.bincount(mesh.faces[:, k], cross[:, i], len(out)) for i in range(3)], axis=1)
    if len(mesh.faces) and np.einsum("fi,fi->", tri[:, 0] - mesh.vertices.mean(axis=0), cross) < 0:
        out = -out
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, norm, out=np.zeros_like(out), where=norm > 0)


def vertex_adjacency(mesh: Mesh):
    """(v, v) scipy CSR: 1 between the two ends of every mesh edge."""
    from scipy.sparse import coo_matrix

    f = mesh.faces
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    keep = a != b
    n = len(mesh.vertices)
    adj = coo_matrix((np.ones(2 * keep.sum(), np.float32), (np.concatenate([a[keep], b[keep]]), np.concatenate([b[keep], a[keep]]))), shape=(n, n)).tocsr()
    adj.data[:] = 1.0  # repeated edges count once
    return adj


def smoothing_iterations(mesh: Mesh, adjacency, length: float, step: float, most: int = 20) -> int:
    """Laplacian iterations that spread weights over about ``length`` on the
    surface: a step moves weight by about one edge, so n steps of size
    ``step`` spread it over ``edge * sqrt(n * step)``; n from the median edge
    length (ours: a fixed count would smooth a coarse mesh over a whole limb).
    At most ``most``, and at most ``SMOOTH_WORK`` vertex-steps (a step costs
    one pass over every vertex and joint; a fine mesh, whose vertices read a
    voxel field that is already smooth at the voxel's scale, gets fewer).
    """
    if length <= 0 or adjacency.nnz == 0:
        return 0
    row = np.repeat(np.arange(adjacency.shape[0]), np.diff(adjacency.indptr))
    upper = row < adjacency.indices  # each edge once
    edge = float(np.median(np.linalg.norm(mesh.vertices[row[upper]] - mesh.vertices[adjacency.indices[upper]], axis=1)))
    if edge <= 0:
        return 0
    return int(min(most, SMOOTH_WORK // max(len(mesh.vertices), 1), round((length / edge) ** 2 / step)))


def smooth_weights(dense: np.ndarray, adjacency, iterations: int, step: float) -> np.ndarray:
    """Laplacian smoothing of per-vertex weights over the mesh's edges (ours;
    the paper smooths too): ``w <- (1 - step) w + step * mean(neighbours' w)``,
    one sparse product per step. Isolated vertices keep theirs. Rows stay
    normalised if they were."""
    from scipy.sparse import csr_matrix

    if iterations <= 0:
        return dense
    n = adjacency.shape[0]
    degree = np.diff(adjacency.indptr)  # the adjacency's entries are all 1
    has = degree > 0
    row = np.repeat(np.arange(n), degree)
    # one operator: (1 - step) on the diagonal, step / degree to each neighbour
    data = np.concatenate([np.where(has, step / np.maximum(degree, 1), 0.0)[row], np.where(has, 1.0 - step, 1.0)])
    operator = csr_matrix((data.astype(np.float32), (np.concatenate([row, np.arange(n)]),
                                                     np.concatenate([adjacency.indices, np.arange(n)]))), shape=(n, n))
    out = np.ascontiguousarray(dense, dtype=np.float32)
    for _ in range(int(iterations)):
        out = operator @ out
    return out


def fill_missing(dense: np.ndarray, missing: np.ndarray, mesh: Mesh, adjacency, seg_dist) -> np.ndarray:
    """Weights for vertices that got none (ours).

    A vertex outside the solid, or in a solid piece no bone reaches, takes
    the weights of the nearest vertex (along mesh edges) of its own part that
    has some; a part where no vertex has any (a prop apart from the body)
    follows its nearest bone rigidly: the joint whose segment comes closest
    to any of its vertices, weight 1.

    Parameters
    ----------
    dense : (v, j) float32
        Weights, zero rows where missing; modified and returned.
    missing : (v,) bool
    seg_dist : callable
        ``seg_dist(points) -> (p, j)`` Euclidean distance of points to each
        joint's bone (inf for joints without weight).
    """
    from scipy.sparse.csgraph import connected_components, dijkstra

    if not missing.any():
        return dense
    _, part = connected_components(adjacency, directed=False)
    has = ~missing
    lost_parts = np.unique(part[missing])
    sources = np.flatnonzero(has & np.isin(part, lost_parts))
    if len(sources):
        # multi-source shortest path over the mesh edges, lengths as weights
        coo = adjacency.tocoo()
        length = np.linalg.norm(mesh.vertices[coo.row] - mesh.vertices[coo.col], axis=1) + 1e-12
        from scipy.sparse import csr_matrix

        graph = csr_matrix((length, (coo.row, coo.col)), shape=adjacency.shape)
        _, _, source = dijkstra(graph, directed=False, indices=sources, min_only=True, return_predecessors=True)
        reached = missing & (source >= 0)
        dense[reached] = dense[source[reached]]
    rigid = missing & ~(dense.sum(axis=1) > 0)
    for p in np.unique(part[rigid]):
        members = np.flatnonzero(rigid & (part == p))
        joint = int(np.argmin(seg_dist(mesh.vertices[members]).min(axis=0)))
        dense[members] = 0.0
        dense[members, joint] = 1.0
    return dense


def _seed_outside(grid: VoxelGrid, seg_a, seg_b, seg_bone, height: float) -> tuple:
    """Segments standing for bones that meet no solid voxel: one from the
    bone's nearest solid voxel centre to itself when within OUTSIDE_REACH of
    the height, so that the seed kernel finds it. Returns the widened arrays
    and the joints left without any seed."""
    from scipy.spatial import cKDTree

    shape = np.array(grid.shape)
    solid = grid.solid
    tree = centres = None
    extra_a, extra_b, extra_bone, unseeded = [], [], [], []
    for bone in np.unique(seg_bone):
        rows = np.flatnonzero(seg_bone == bone)
        # points every half voxel: one in a solid voxel is within SEED_RADIUS of that voxel's centre
        samples = np.concatenate([
            np.linspace(seg_a[r], seg_b[r], max(2, int(np.ceil(2 * np.linalg.norm(seg_b[r] - seg_a[r]) / grid.pitch)) + 1))
            for r in rows])
        idx = np.floor((samples - grid.origin) / grid.pitch).astype(np.int64)
        inside = np.all((idx >= 0) & (idx < shape), axis=1)
        if solid[tuple(idx[inside].T)].any():
            continue
        if tree is None:  # built only when some bone is outside the solid
            centres = grid.centers(np.argwhere(solid))
            tree = cKDTree(centres)
        d, k = tree.query(samples)
        best = int(np.argmin(d))
        if d[best] <= OUTSIDE_REACH * height:
            extra_a.append(centres[k[best]])
            extra_b.append(centres[k[best]])
            extra_bone.append(bone)
        else:
            unseeded.append(int(bone))
    if extra_a:
        seg_a = np.concatenate([seg_a, extra_a])
        seg_b = np.concatenate([seg_b, extra_b])
        seg_bone = np.concatenate([seg_bone, extra_bone])
    return seg_a, seg_b, seg_bone, unseeded


@_register("geodesic")
def bind_geodesic(mesh, rig, weighted, *, max_influences, grid=None, resolution=150, device="cpu", **options):
    """Geodesic voxel binding (see :mod:`autorig_warp.bind`); returns (index, weight)."""
    from ..voxelize import voxelize

    unknown = sorted(set(options) - set(GEODESIC_DEFAULTS))
    if unknown:
        raise InputError(f"unknown options for method 'geodesic': {unknown}; known: {sorted(GEODESIC_DEFAULTS)}")
    opts = {**GEODESIC_DEFAULTS, **options}
    if not 0.0 <= float(opts["alpha"]) <= 1.0:
        raise InputError(f"alpha must be in [0, 1], got {opts['alpha']!r}")
    for key in ("facing", "span"):
        if not float(opts[key]) >= 0.0:
            raise InputError(f"{key} must be >= 0, got {opts[key]!r}")
    if grid is None:
        grid = voxelize(mesh, resolution, device=device)
    height = max(float(mesh.height), grid.pitch)
    if opts["branches"] not in ("all", "main"):
        raise InputError(f"branches must be 'all' or 'main', got {opts['branches']!r}")
    seg_a, seg_b, seg_bone = bone_segments(rig, weighted, grid, branches=opts["branches"])
    joint_seg = seg_bone.copy()
    seg_a, seg_b, seg_bone, unseeded = _seed_outside(grid, seg_a, seg_b, seg_bone, height)
    if len(unseeded) == len(np.unique(joint_seg)):
        raise InputError(
            f"{mesh.name}: no bone of the rig lies inside or within {OUTSIDE_REACH:.0%} of the height of the mesh's "
            "solid; is the rig in the mesh's frame and units?"
        )
    solid = solid_distances(grid, seg_a, seg_b, seg_bone, device=device)
    n_real = len(joint_seg)  # the segments of the bones, without the seeds of bones outside the solid
    flags = segment_flags(rig, weighted, seg_b[:n_real], joint_seg)
    facing = float(opts["facing"])
    adjacency = vertex_adjacency(mesh)
    dist, bone, found = vertex_distances(mesh.vertices, grid, solid, device=device, penalty=float(opts["joint_penalty"]),
                                         segments=(seg_a[:n_real], seg_b[:n_real], joint_seg, *flags),
                                         normals=vertex_normals(mesh) if facing > 0 else None, facing=facing,
                                         span=float(opts["span"]))

    dense, columns, missing = _dense_weights(dist, bone, height, float(opts["alpha"]), float(opts["power"]),
                                             float(opts["prune"]))
    if missing.any():  # fill_missing may hand a vertex to any joint: all columns
        full = np.zeros((len(dense), len(rig)), np.float32)
        full[:, columns] = dense
        dense, columns = full, np.arange(len(rig))


    def seg_dist(points):
        per_seg = segment_distances(points, seg_a[: len(joint_seg)], seg_b[: len(joint_seg)])
        out = np.full((len(points), len(rig)), np.inf)
        for s, j in enumerate(joint_seg):
            out[:, j] = np.minimum(out[:, j], per_seg[:, s])
        return out

    dense = fill_missing(dense, missing, mesh, adjacency, seg_dist)
    step = float(opts["smooth_step"])
    dense = smooth_weights(dense, adjacency, smoothing_iterations(mesh, adjacency, float(opts["smooth_length"]) * height, step), step)
    index, weight = _top_k(dense, max_influences)
    return np.where(weight > 0, columns[index], 0).astype(np.int32), weight


def _dense_weights(dist, bone, height: float, alpha: float, power: float, prune: float) -> tuple:
    """Each vertex's weights from its bone list: the falloff raised to
    ``power``, entries under ``prune`` of the vertex's largest dropped (ours:
    they only blur), rows normalised.

    Parameters
    ----------
    dist, bone : (v, s) float, int
        From :func:`~autorig_warp.skin.geodesic.vertex_distances` (distinct
        bones per row, -1 and inf in empty slots).

    Returns
    -------
    dense : (v, c) float32
        Rows summing to 1, zero rows where a vertex got no weight.
    columns : (c,) int
        The joint of each column: the joints that got weight somewhere (a
        dense matrix over all the rig's joints would be mostly zero columns
        to smooth and sort).
    missing : (v,) bool
        Vertices without weight.
    """
    w = falloff(dist, height, alpha) ** power
    w[w < prune * w.max(axis=1, keepdims=True)] = 0.0
    total = w.sum(axis=1)
    missing = ~(total > 0)
    r, k = np.nonzero((bone >= 0) & (w > 0))
    columns = np.unique(bone[r, k])
    dense = np.zeros((len(w), len(columns)), np.float32)
    dense[r, np.searchsorted(columns, bone[r, k])] = w[r, k] / total[r]  # one entry per bone in a row: no sums
    return dense, columns, missing
