"""The hand's grid for the finger pass (:mod:`autorig_warp.hands`).

The mesh around each wrist is cut out and closed (:func:`box_faces`,
:func:`crop_hand`), voxelized (§2) at the hand's finer pitch
(:func:`hand_grid`), and the grids of all the hands are thinned (§3) in one
call (:func:`thin_apart`), each hand's skeleton the one it has alone.
:func:`tube_aspects` measures how flat a finger is across, in that grid.
"""

from __future__ import annotations

import numpy as np

from .paths import arc
from .types import Mesh, VoxelGrid

__all__ = ["box_faces", "crop_hand", "hand_grid", "thin_apart", "tube_aspects"]

# The box cut out around a hand, in fractions of the body height, along the
# forearm's direction from the wrist and across it. The hand is 0.108 H long
# and 0.055 H broad (Drillis and Contini 1966); the thumb reaches up to about
# 0.07 H off the forearm's line. A short piece of forearm is kept so that the
# wrist lies inside the solid.
_BACK = 0.02
_AHEAD = 0.14
_RADIUS = 0.085
# Largest hand grid, voxels (a low-poly mesh's big triangles can stretch the
# box); a larger one is reported as fused with the reason.
_MAX_VOXELS = 8_000_000
# Half the window of a finger's cross-section (tube_aspects), a fraction of
# the height: a finger is about 0.01 H across, four side by side 0.045 H.
_SECTION = 0.02


def box_faces(mesh: Mesh, arms: list, height: float) -> list:
    """Per hand (wrist, unit forearm axis), the faces with a corner in its
    box (a cylinder along the forearm from the wrist). The corners of every
    face are looked up once for all the hands (a bit per hand), not once per
    hand: on a body that lookup is most of the cost of a crop.

    Parameters
    ----------
    mesh : Mesh
        The whole body.
    arms : list of ((3,) float64, (3,) float64)
        Per hand, its wrist and the forearm's unit direction.
    height : float
        The body's height (the box is in fractions of it).

    Returns
    -------
    list of (m_k, 3) int64
        Per hand, the rows of ``mesh.faces`` with a corner in its box.
    """
    found = []
    for first in range(0, len(arms), 8):  # eight hands to a byte
        code = np.zeros(len(mesh.vertices), np.uint8)
        for k, (wrist, axis) in enumerate(arms[first:first + 8]):
            v = mesh.vertices - wrist
            t = v @ axis
            r2 = np.einsum("ij,ij->i", v, v) - t * t
            inside = (t > -_BACK * height) & (t < _AHEAD * height) & (r2 < (_RADIUS * height) ** 2)
            code |= inside.astype(np.uint8) << k
        corners = code[mesh.faces]
        hit = corners[:, 0] | corners[:, 1] | corners[:, 2]
        found += [mesh.faces[(hit >> k) & 1 != 0] for k in range(len(arms[first:first + 8]))]
    return found


def crop_hand(mesh: Mesh, faces: np.ndarray, wrist: np.ndarray, height: float) -> tuple:
    """The triangles with a corner in the hand's box (``faces``, from
    :func:`box_faces`), closed: every loop of open edges the cut leaves
    (the forearm's section, a piece of thigh beside a hanging hand) is capped
    by a fan to its centroid, so that a flood fill finds the interior (a
    winding-number fill of the open cut costs ten times as much). Vertices
    are welded first, so seams of a file's unwelded vertices are not taken
    for cuts. The crop is in the wrist's frame (the wrist at the origin): a
    body far from the origin keeps its hand's coordinates small.

    Parameters
    ----------
    mesh : Mesh
        The whole body.
    faces : (m, 3) int64
        The faces in the hand's box.
    wrist : (3,) float64
    height : float

    Returns
    -------
    crop : Mesh or None
        The closed crop in the wrist's frame; None when ``faces`` is empty.
    shells : int
        Its number of connected shells (0 with no crop).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(faces) == 0:
        return None, 0
    # the corners used, in index order, and each corner's rank among them
    # (np.unique's result, by a table over the body's vertices: no sort)
    mark = np.zeros(len(mesh.vertices) + 1, np.int64)
    mark[faces.ravel() + 1] = 1
    rank = np.cumsum(mark)
    used = np.flatnonzero(mark[1:])
    local = rank[faces.ravel()]
    points = mesh.vertices[used] - wrist
    # weld coincident corners (to 1e-9 of the height): sort and compare
    q = np.round(points / (1e-9 * height)).astype(np.int64)
    order = np.lexsort(q.T[::-1])
    new = np.ones(len(q), bool)
    new[1:] = np.any(np.diff(q[order], axis=0) != 0, axis=1)
    weld = np.empty(len(q), np.int64)
    weld[order] = np.cumsum(new) - 1
    points = points[order[new]]
    n = len(points)
    tri = weld[local.reshape(-1, 3)]
    directed = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    keys = np.minimum(directed[:, 0], directed[:, 1]) * n + np.maximum(directed[:, 0], directed[:, 1])
    # an edge used once is open: unequal to both its neighbours once sorted
    order = np.argsort(keys)
    same = keys[order][1:] == keys[order][:-1]
    single = np.ones(len(keys), bool)
    single[1:] &= ~same
    single[:-1] &= ~same
    open_edges = directed[order[single]]
    if len(open_edges):
        graph = coo_matrix((np.ones(len(open_edges)), (open_edges[:, 0], open_edges[:, 1])), shape=(n, n))
        _, comp = connected_components(graph, directed=False)
        _, loop = np.unique(comp[open_edges[:, 0]], return_inverse=True)
        size = np.bincount(loop)
        centres = np.column_stack([np.bincount(loop, weights=points[open_edges[:, 0], d]) / size for d in range(3)])
        # each open edge reversed, so the cap's winding continues the surface's
        fan = np.column_stack([open_edges[:, 1], open_edges[:, 0], n + loop])
        points = np.vstack([points, centres])
        tri = np.vstack([tri, fan])
        directed = np.concatenate([directed, fan[:, [0, 2]]])
    graph = coo_matrix((np.ones(len(directed)), (directed[:, 0], directed[:, 1])), shape=(len(points),) * 2)
    shells = connected_components(graph, directed=False)[0]
    return Mesh(vertices=points, faces=tri, name=f"{mesh.name} (hand)"), int(shells)


def hand_grid(crop: Mesh, shells: int, pitch: float, wrist: np.ndarray, device) -> tuple:
    """The closed crop voxelized at about ``pitch`` (a flood fill; a hand of
    several shells by :func:`~autorig_warp.voxelize.voxelize`'s "auto" fill,
    which merges them), reduced to the solid piece that holds the wrist (a
    piece of thigh beside a hanging hand is another shell, so another piece).

    Parameters
    ----------
    crop : Mesh
        From :func:`crop_hand`.
    shells : int
        Its number of shells.
    pitch : float
        The voxel edge wanted (the grid's is within a voxel per crop height of it).
    wrist : (3,) float64
        The wrist in the crop's frame (the piece holding it is kept).
    device : str
        Warp device of the voxelization.

    Returns
    -------
    grid : VoxelGrid or None
    reason : str
        Why there is no grid ("" when there is).
    """
    from scipy import ndimage

    from .voxelize import RESOLUTION_RANGE, voxelize

    extent = np.ptp(crop.vertices, axis=0)
    resolution = int(np.clip(np.ceil(extent[1] / pitch), *RESOLUTION_RANGE))
    voxels = float(np.prod(np.ceil(extent / (extent[1] / resolution)) + 3))
    if voxels > _MAX_VOXELS:
        return None, f"the hand's box needs about {voxels:.3g} voxels at this pitch, more than {_MAX_VOXELS}"
    grid = voxelize(crop, resolution, fill="flood" if shells == 1 else "auto", device=device)
    if shells == 1:
        return grid, ""
    solid = grid.solid
    lab, n = ndimage.label(solid, structure=np.ones((3, 3, 3), bool))
    if n == 0:
        return None, "nothing solid in the hand's box"
    idx = np.argwhere(solid)
    at = np.floor((wrist - grid.origin) / grid.pitch)
    keep = lab[tuple(idx[np.argmin(np.abs(idx - at).sum(axis=1))])]
    labels = np.where(lab == keep, grid.labels, 0).astype(np.uint8)
    return VoxelGrid(labels=labels, origin=grid.origin, pitch=grid.pitch), ""


def thin_apart(grids: list, device) -> tuple:
    """The filled voxels of several hand grids thinned in ONE call
    (:func:`~autorig_warp.thin.thin_mask`): the grids are laid side by side
    along X in one lattice, two empty voxels apart. Each voxel's test reads
    only its 26 neighbours, which then never hold another hand's voxel, and
    the re-test order (the coordinate along the sub-iteration's direction,
    then the flat index, i.e. x, y, z lexicographically) is unchanged by
    the shift, so each hand's skeleton is the one it has thinned alone; the
    kernel launches (12 per iteration, the iterations set by the thickest
    hand) are shared.

    Parameters
    ----------
    grids : list of VoxelGrid
        The hands' grids (their filled voxels are thinned, as
        :func:`~autorig_warp.thin.thin` does by default).
    device : str
        Warp device of the thinning.

    Returns
    -------
    masks : list of (X_k, Y_k, Z_k) bool
        Each grid's skeleton, on its own lattice.
    iterations : int
        Thinning iterations run (the most any hand needed, plus the last
        that deleted nothing).
    """
    from .thin import thin_mask

    gap = 2
    shapes = np.array([g.shape for g in grids])
    starts = np.concatenate([[0], np.cumsum(shapes[:, 0] + gap)[:-1]])
    packed = np.zeros((int(starts[-1] + shapes[-1, 0]), int(shapes[:, 1].max()), int(shapes[:, 2].max())), bool)
    for g, x in zip(grids, starts):
        packed[x:x + g.shape[0], :g.shape[1], :g.shape[2]] = g.filled
    skeleton, iterations = thin_mask(packed, device=device)
    return [skeleton[x:x + g.shape[0], :g.shape[1], :g.shape[2]] for g, x in zip(grids, starts)], iterations


def tube_aspects(grid: VoxelGrid, filled: np.ndarray, routes: list, height: float) -> np.ndarray:
    """How flat the interior is across each finger's free part (its route
    from the tip, tip first): the least, at 20, 35 and 50 % of its length, of
    the cross-section's aspect (the square root of the ratio of the principal
    second moments of the filled piece, perpendicular to the route, that
    holds the route's point). A free finger is a tube (about 1) at least
    somewhere near its tip, even where it touches its neighbour nearer the
    web; the strands that thinning leaves in a plate of fingers pressed
    together, or in a mitten, are flat all along (3 or more for four fingers
    side by side). ``filled`` is the grid's interior, as the thinning sees
    it: fingers whose surface voxels touch across a gap narrower than a voxel
    are apart in it. A piece reaching the edge of the window (``_SECTION`` of
    the height) counts as infinitely wide. All the cross-sections are sampled
    and labelled at once.

    Parameters
    ----------
    grid : VoxelGrid
        The hand's grid (:func:`hand_grid`).
    filled : (X, Y, Z) bool
        Its interior (``grid.filled``).
    routes : list of (n_i, 3) float64
        Each finger's route from its tip, in the grid's frame.
    height : float
        The body's height (the window is ``_SECTION`` of it).

    Returns
    -------
    (len(routes),) float64
        Each finger's least aspect; inf where a route is too short to measure.
    """
    from scipy import ndimage

    at, owner = [], []
    for f, route in enumerate(routes):
        s = arc(route)
        if len(route) < 3 or s[-1] == 0:
            continue
        k = np.searchsorted(s, np.array([0.20, 0.35, 0.50]) * s[-1])
        at.append(np.stack([route[np.clip(k, 1, len(route) - 2) + j] for j in (-1, 0, 1)], axis=1))  # (3, 3, 3)
        owner += [f] * 3
    aspects = np.full(len(routes), np.inf)
    if not at:
        return aspects
    at = np.concatenate(at)  # (m, 3 points: before, at, after, 3)
    d = at[:, 2] - at[:, 0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # any unit vector across the route: from +X, or +Y where the route runs along X
    ref = np.where((np.abs(d[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = np.cross(d, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(d, u)
    centres = at[:, 1]
    half = int(np.ceil(_SECTION * height / grid.pitch))
    ab = np.arange(-half, half + 1) * grid.pitch
    pts = (centres[:, None, None] + ab[None, :, None, None] * u[:, None, None]
           + ab[None, None, :, None] * v[:, None, None])  # (m, n, n, 3): one plane per sample
    idx = np.floor((pts - grid.origin) / grid.pitch).astype(np.int64)
    ok = np.all((idx >= 0) & (idx < np.array(grid.shape)), axis=3)
    inside = np.zeros(ok.shape, bool)
    inside[ok] = filled[tuple(idx[ok].T)]
    plane = np.zeros((3, 3, 3), bool)
    plane[1] = ndimage.generate_binary_structure(2, 1)  # connected within a plane only
    lab, _ = ndimage.label(inside, structure=plane)
    mine = lab[:, half, half]
    piece = (lab == mine[:, None, None]) & (mine[:, None, None] > 0)
    wide = piece[:, 0].any(1) | piece[:, -1].any(1) | piece[:, :, 0].any(1) | piece[:, :, -1].any(1) | (mine == 0)
    count = np.maximum(piece.sum(axis=(1, 2)), 1)
    i, j = np.indices(piece.shape[1:])

    def mean(x):
        return (piece * x).sum(axis=(1, 2)) / count

    mi, mj = mean(i), mean(j)
    # second moments, + a sample's own spread (1/12)
    a, b, c = mean(i * i) - mi**2 + 1 / 12, mean(i * j) - mi * mj, mean(j * j) - mj**2 + 1 / 12
    root = np.sqrt(((a - c) / 2) ** 2 + b**2)
    value = np.sqrt(((a + c) / 2 + root) / ((a + c) / 2 - root))
    value = np.where(piece.sum(axis=(1, 2)) < 3, 1.0, value)  # thinner than the spacing: a thin tube
    value = np.where(wide, np.inf, value)
    np.minimum.at(aspects, np.array(owner), value)
    return aspects
