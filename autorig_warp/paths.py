"""Geometry of skeleton paths, in voxel units.

The articulated placement (:mod:`autorig_warp.place`) lays rig chains along
paths of the skeleton tree. Everything here works in *grid coordinates*: a
point ``g`` stands for the world point ``origin + g * pitch``, so voxel ``i``
has its centre at ``i + 0.5``. The skeleton's points are integer voxel
indices, so a path's geometry (its directions, where a march along it leaves
the solid) is computed from exact numbers and does not depend on where the
body stands or on its unit: translating or scaling a mesh gives the same
grid and so the same placement, mapped back (issue 10; world coordinates
near 1e4 lose the last bits of ``point - origin`` and used to move a limb's
tip by one voxel).

The body's height in voxels is the grid's Y layers less its empty margins
(:data:`autorig_warp.voxelize.MARGIN`, where the convention is stated).
"""

from __future__ import annotations

import numpy as np

from .types import VoxelGrid
from .voxelize import height_voxels as _rows

__all__ = [
    "height_voxels",
    "to_grid",
    "to_world",
    "arc",
    "project",
    "at_fraction",
    "smooth",
    "outward",
    "extend_tip",
    "narrowest",
    "inside",
    "rotation",
    "march_out",
]


def height_voxels(grid: VoxelGrid) -> int:
    """The body's height in voxels: the grid's Y layers less its margins
    (:func:`autorig_warp.voxelize.height_voxels`)."""
    return _rows(grid.shape)


def to_grid(points: np.ndarray, grid: VoxelGrid) -> np.ndarray:
    """(n, 3) float64: world points in grid coordinates (voxel i spans [i, i+1))."""
    return (np.asarray(points, np.float64) - grid.origin) / grid.pitch


def to_world(points: np.ndarray, grid: VoxelGrid) -> np.ndarray:
    """(n, 3) float64: grid coordinates back in world coordinates."""
    return grid.origin + np.asarray(points, np.float64) * grid.pitch


def arc(points: np.ndarray) -> np.ndarray:
    """(k,) float64: cumulative arc length along a polyline, 0 at its start."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def project(points: np.ndarray, q: np.ndarray) -> tuple:
    """The point of the polyline ``points`` (k >= 2) nearest ``q``.

    Returns
    -------
    j : int
        Its segment: it lies between ``points[j]`` and ``points[j + 1]``.
    (3,) float64
        The point.
    """
    a, b = points[:-1], points[1:]
    d = b - a
    t = np.clip(np.einsum("ij,ij->i", q - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0, 1)
    on = a + t[:, None] * d
    j = int(np.argmin(np.linalg.norm(on - q, axis=1)))
    return j, on[j]


def at_fraction(points: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """(m, 3) float64: points at the given fractions of a polyline's arc length
    (clipped to [0, 1]; a polyline of zero length gives its start)."""
    s = arc(points)
    fractions = np.asarray(fractions, np.float64)
    if s[-1] == 0:
        return np.repeat(points[:1], len(fractions), axis=0)
    t = np.clip(fractions, 0, 1) * s[-1]
    return np.column_stack([np.interp(t, s, points[:, a]) for a in range(3)])


def smooth(points: np.ndarray, width: int = 2) -> np.ndarray:
    """Moving average along a voxel path (ends kept): voxel staircases would
    otherwise count diagonal steps as longer than they are."""
    n = len(points)
    if n < 3 or width < 1:
        return points
    c = np.vstack([np.zeros((1, 3)), np.cumsum(points, axis=0)])
    i = np.arange(n)
    lo, hi = np.maximum(i - width, 0), np.minimum(i + width + 1, n)
    out = (c[hi] - c[lo]) / (hi - lo)[:, None]
    out[0], out[-1] = points[0], points[-1]
    return out


def outward(points: np.ndarray) -> np.ndarray:
    """Keep the points of a path that are farther from its start than every
    point before them: detours that turn back (half of a loop cut in the
    face, a curl at a tip) would otherwise lengthen the limb."""
    d = np.linalg.norm(points - points[0], axis=1)
    keep = d >= np.maximum.accumulate(d)
    return points[keep]


def march_out(start: np.ndarray, direction: np.ndarray, solid: np.ndarray, *, limit: float | None = None) -> np.ndarray:
    """The last point inside ``solid`` on the ray from ``start`` (grid
    coordinates) along ``direction``, in half-voxel steps.

    In grid coordinates a ray from a voxel centre along an axis lands on
    voxel faces; the numbers there are the same whatever the mesh's position
    or unit (they come from the skeleton's integer points), so the face is
    always counted the same way, which world coordinates could not promise.

    Parameters
    ----------
    start : (3,) float
    direction : (3,) float
        Need not be a unit vector; a zero vector returns ``start``.
    solid : (X, Y, Z) bool
    limit : float, optional
        Longest march, in voxels (default: the grid's diagonal).

    Returns
    -------
    (3,) float64
    """
    norm = float(np.linalg.norm(direction))
    if norm == 0:
        return np.asarray(start, np.float64)
    unit = np.asarray(direction, np.float64) / norm
    shape = np.array(solid.shape)
    limit = float(np.linalg.norm(shape)) if limit is None else float(limit)
    steps = 0.5 * np.arange(1, int(2 * limit) + 1)
    steps = steps[steps <= limit]
    pts = start + steps[:, None] * unit
    idx = np.floor(pts).astype(np.int64)
    ok = np.all((idx >= 0) & (idx < shape), axis=1)
    ok[ok] = solid[tuple(idx[ok].T)]
    out = np.flatnonzero(~ok)
    last = (out[0] if len(out) else len(steps)) - 1
    return np.asarray(start, np.float64) if last < 0 else pts[last]


def extend_tip(points: np.ndarray, solid: np.ndarray, height: float, *, back: float = 0.1) -> np.ndarray:
    """Where a limb really ends: from a skeleton path's last point, march on in
    the direction the path took over its last ``back`` x height, until the
    solid is left.

    Thinning stops short of the extremities (by half a limb's width or more:
    the top of the head, the finger tips, the toes); the template's end sites
    sit at the extremities, so the chain needs this point.

    Parameters
    ----------
    points : (k, 3) float
        The path in grid coordinates, from its anchor to the limb's end point.
    solid : (X, Y, Z) bool
    height : float
        The body's height in voxels (:func:`height_voxels`).
    back : float
        Fraction of the height over which the direction is taken.

    Returns
    -------
    (3,) float64
    """
    start = points[-1]
    along = np.linalg.norm(points - start, axis=1)
    before = np.flatnonzero(along >= back * height)
    direction = start - (points[before[-1]] if len(before) else points[0])
    return march_out(start, direction, solid)


def narrowest(points: np.ndarray, solid: np.ndarray, window: tuple) -> int | None:
    """Index of the path point (grid coordinates), within ``window``
    (fractions of arc length), where the solid is narrowest: the smallest
    distance to the outside, from a distance transform of the solid around
    the path. Among the points within a third of a voxel of that smallest
    distance, the first, so that a flat profile does not make the choice
    jump. None when the path is too short to hold a window."""
    from scipy import ndimage

    s = arc(points)
    if s[-1] == 0:
        return None
    sel = np.flatnonzero((s >= window[0] * s[-1]) & (s <= window[1] * s[-1]))
    if len(sel) < 3:
        return None
    idx = np.floor(points).astype(int)
    margin = 3 + int(0.06 * _rows(solid.shape))  # past the neck's sides (its radius is ~0.04 x height)
    lo = np.maximum(idx.min(axis=0) - margin, 0)
    hi = np.minimum(idx.max(axis=0) + margin + 1, solid.shape)
    sub = solid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    depth = ndimage.distance_transform_edt(np.pad(sub, 1))[1:-1, 1:-1, 1:-1]
    at = np.clip(idx[sel] - lo, 0, np.array(sub.shape) - 1)
    radius = depth[tuple(at.T)]
    near = np.flatnonzero(radius <= radius.min() + 1 / 3)
    return int(sel[near[0]])


def inside(points: np.ndarray, solid: np.ndarray, *, reach: int = 12) -> np.ndarray:
    """Move points (grid coordinates) outside the solid to the nearest
    non-empty voxel centre, searched within ``reach`` voxels; farther, the
    point stays. Returns a new (n, 3) array."""
    idx = np.floor(points).astype(int)
    shape = np.array(solid.shape)
    valid = np.all((idx >= 0) & (idx < shape), axis=1)
    ok = np.zeros(len(points), bool)
    ok[valid] = solid[tuple(idx[valid].T)]
    out = np.array(points, np.float64)
    for i in np.flatnonzero(~ok):
        lo = np.clip(idx[i] - reach, 0, shape)
        hi = np.clip(idx[i] + reach + 1, 0, shape)
        near = np.argwhere(solid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]])
        if len(near):
            centres = near + lo + 0.5
            out[i] = centres[np.argmin(np.linalg.norm(centres - points[i], axis=1))]
    return out


def rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) float64: the smallest rotation taking direction ``a`` to ``b``
    (Rodrigues' formula; half a turn about a normal when they are opposite)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-9:  # a dimensionless cosine, unit vectors
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)
