"""Where a limb's separate parts meet: the seams of a multi-part mesh.

A character built of separate shells (a mannequin, a robot, rigid game
parts) is cut by its artist at the articulations: the thigh and the shin
are two pieces that meet, or overlap, at the knee, and the joint the artist
rigs sits at the centre of where they meet. The shape of such a limb often
says nothing else (straight tubes: no narrowing, no bend, and proportions
far from the template's human prior). So where a limb's path crosses from
one shell into the next, the seam is the articulation
(:func:`seam_index`); a mesh of one shell has no seams, and its fit is
left as it was.

Beyond the paper (its §7 asks for joints at the articulations).
"""

from __future__ import annotations

import numpy as np

from .paths import arc, project
from .types import Mesh, VoxelGrid

__all__ = ["Shells", "mesh_parts", "seams_along", "seam_index", "SEAM_REACH", "SEAM_OVERLAP", "SEAM_SHORT", "SEAM_WINDOW",
           "SEAM_MIN_SHARE", "SEAM_OWN", "limb_parts", "part_top", "segment_of"]

#: How far from a limb's path (fraction of the body's height) a shell's
#: vertices count as on that limb: about a thick thigh's radius.
SEAM_REACH = 0.06
#: Two shells along a limb whose extents overlap by at least this much
#: (fraction of the height) are sleeved one into the other: the joint is at
#: the overlap's centre (KayKitMannequin's thigh and shin overlap by 0.04).
SEAM_OVERLAP = 0.015
#: The thigh's part whose top is the hip ball lies along its own leg: at
#: least this share of its vertices (a shell over both legs, or over the
#: hips too, such as trousers, is not a thigh).
SEAM_OWN = 0.8
#: A part along a limb shorter than this (fraction of the height), between
#: two others, is a ball or collar joint (RobotExpressive's elbows: 0.06).
SEAM_SHORT = 0.08
#: How far (fraction of the chain's arc length) from the template's
#: articulation a seam is taken as that articulation.
SEAM_WINDOW = 0.2
#: A shell counts on a limb only if this share of its vertices lies along
#: the path's inner part (a body shell that only caps the limb's top does
#: not; a shin part that carries the foot beyond the ankle still does).
SEAM_MIN_SHARE = 0.2


class Shells:
    """A multi-part mesh's vertices in grid coordinates and their shells.

    Attributes
    ----------
    points : (n, 3) float64
        Vertices in grid coordinates (voxel units, the grid's origin at 0).
    shell : (n,) int64
        Each vertex's shell (:func:`~autorig_warp.shells.mesh_shells`).
    count : int
        How many shells.
    """

    def __init__(self, points: np.ndarray, shell: np.ndarray, count: int):
        self.points, self.shell, self.count = points, shell, count


def mesh_parts(mesh: Mesh, grid: VoxelGrid) -> Shells | None:
    """The shells of ``mesh`` in ``grid``'s coordinates, or None for a mesh
    of one shell (nothing to find: its fit stays as it was). Every vertex a
    triangle uses takes that triangle's shell (triangles sharing a vertex
    are in one shell); vertices no triangle uses are left out.
    """
    from .shells import mesh_shells

    count, _, face_shell, _ = mesh_shells(mesh)
    if count < 2:
        return None
    shell = np.full(len(mesh.vertices), -1, np.int64)
    shell[mesh.faces.ravel()] = np.repeat(face_shell, 3)
    used = shell >= 0
    points = (np.asarray(mesh.vertices, np.float64)[used] - grid.origin) / grid.pitch
    return Shells(points, shell[used], int(count))


def limb_parts(parts: Shells, path: np.ndarray, height: float) -> list:
    """The shells along a limb's path and their extents along it.

    Each shell's vertices within :data:`SEAM_REACH` of the path, and
    projecting inside it (not past its ends), give the shell's extent along
    the path; a shell with less than :data:`SEAM_MIN_SHARE` of its vertices
    there is not one of the limb's parts.

    Parameters
    ----------
    parts : Shells
    path : (k, 3) float64
        A limb's path, grid coordinates.
    height : float
        The body's height in voxels.

    Returns
    -------
    list of (float, float, int, float)
        Each part's start and end (voxels of arc length from ``path[0]``),
        its shell, and the share of the shell's vertices on the limb.
    """
    from scipy.spatial import cKDTree

    s = arc(path)
    if len(path) < 2 or s[-1] == 0:
        return []
    # the path resampled at a tenth of a voxel: a vertex's nearest sample is its projection
    fine = np.interp(np.linspace(0, s[-1], max(2, int(10 * s[-1]) + 1)), s, np.arange(len(path)))
    lo = np.floor(fine).astype(int).clip(0, len(path) - 2)
    t = (fine - lo)[:, None]
    samples = (1 - t) * path[lo] + t * path[lo + 1]
    along = np.interp(fine, np.arange(len(path)), s)
    reach = SEAM_REACH * height
    # only the vertices in the path's box, widened by the reach, can be on it
    box = np.all((parts.points >= samples.min(axis=0) - reach) & (parts.points <= samples.max(axis=0) + reach), axis=1)
    near = np.full(len(parts.points), -1)
    dist, near[box] = cKDTree(samples).query(parts.points[box], distance_upper_bound=reach)
    on = np.zeros(len(parts.points), bool)
    on[box] = np.isfinite(dist)
    on &= (near > 0) & (near < len(samples) - 1)
    # per shell by counts, not a scan of every vertex per shell (hair cards, bolts: thousands of shells)
    sizes = np.bincount(parts.shell, minlength=parts.count)
    hits = np.bincount(parts.shell[on], minlength=parts.count)
    kept = np.flatnonzero(hits >= np.maximum(3, SEAM_MIN_SHARE * sizes))
    if len(kept) == 0:
        return []
    a, shell = along[near[on]], parts.shell[on]
    first, last = np.full(parts.count, np.inf), np.full(parts.count, -np.inf)
    np.minimum.at(first, shell, a)
    np.maximum.at(last, shell, a)
    return [(float(first[k]), float(last[k]), int(k), float(hits[k] / sizes[k])) for k in kept]


def seams_along(parts: Shells, path: np.ndarray, height: float) -> np.ndarray:
    """Arc-length positions (voxels from ``path[0]``) of the seams the path
    crosses: where one shell along it ends and the next begins
    (:func:`limb_parts`, :func:`_meeting_points`).

    Parameters
    ----------
    parts : Shells
    path : (k, 3) float64
        A limb's path, grid coordinates.
    height : float
        The body's height in voxels.

    Returns
    -------
    (m,) float64
        Seam positions, ascending.
    """
    return _meeting_points([e[:2] for e in limb_parts(parts, path, height)], height)  # no parts: no seams


def part_top(parts: Shells, path: np.ndarray, height: float, joint: np.ndarray) -> np.ndarray | None:
    """The upper end of the limb part that carries ``joint`` (a knee on
    ``path``, the leg's path from the pelvis), centred across the part: where
    a multi-part leg's hip ball is (the top of its thigh part), or None where
    the leg is not in parts there.

    The part is the one about the joint that reaches highest up the path,
    the leg's own (at least :data:`SEAM_OWN` of its vertices along it),
    with another part meeting it below (overlapping it, or within
    :data:`SEAM_SHORT` of its end). Its top is its farthest vertex from the
    joint toward the path's start, and the centre across is the middle of
    its vertices' spread perpendicular to the part's axis (the path's
    direction along the part's lower half).
    """
    s = arc(path)
    if len(path) < 3 or s[-1] == 0:
        return None
    at = s[_nearest_on(path, joint)]
    found = limb_parts(parts, path, height)
    tol = 0.01 * height
    holding = [e for e in found if e[0] - tol <= at <= e[1] + tol]
    if not holding:
        return None
    lo, hi, k, share = min(holding)
    if any(o[0] < lo - tol and o[3] >= SEAM_OWN for o in found):
        return None  # a part of this leg lies above: the one about the joint is not the thigh (a knee laid below its seam)
    if share < SEAM_OWN:
        return None  # a part shared with more (trousers over both legs): its top is not this hip
    if not any(o[0] > lo and o[1] > hi and o[0] <= hi + SEAM_SHORT * height for o in found):
        return None  # nothing meets it below: the whole leg is one part
    pts = parts.points[parts.shell == k]
    # the part's axis: the path along its lower half (at its top the path
    # bends in toward the pelvis; its vertices' spread leans where they are dense)
    up = path[np.searchsorted(s, 0.5 * (lo + hi))] - path[min(np.searchsorted(s, hi), len(path) - 1)]
    if np.linalg.norm(up) == 0:
        return None
    up = up / np.linalg.norm(up)
    rel = pts - joint
    centre = np.asarray(joint, np.float64)
    for axis in (up, *_perpendicular(up)):
        x = rel @ axis
        # along the axis: the part's top; across it: the middle of its spread
        centre = centre + (x.max() if axis is up else 0.5 * (x.min() + x.max())) * axis
    return centre


def segment_of(path: np.ndarray, q: np.ndarray) -> int:
    """j such that ``q`` (a point laid on ``path``) lies between path points
    j - 1 and j (1 <= j < len(path); :func:`~autorig_warp.paths.project`)."""
    return project(path, q)[0] + 1


def _nearest_on(path: np.ndarray, q: np.ndarray) -> int:
    """Index of the path point nearest ``q``."""
    return int(np.argmin(np.linalg.norm(path - q, axis=1)))


def _perpendicular(u: np.ndarray) -> tuple:
    """Two unit vectors perpendicular to the unit ``u`` and to each other."""
    a = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(u, a)


def _meeting_points(extents: list, height: float) -> np.ndarray:
    """Seams from the parts' extents along a limb (``(start, end)`` pairs,
    voxels): a short part between two others overlapping both (a ball or
    collar joint) is the joint, at its centre; two parts that overlap by at
    least :data:`SEAM_OVERLAP` (one sleeved into the other) meet at the
    centre of the overlap. Parts that only abut say nothing: a rigid part's
    joint may lie well inside its end (RobotExpressive's knee is 0.03 of its
    height above where its thigh and shin parts touch)."""
    extents = sorted(extents)
    # a part inside another along the limb (a bolt, a hip ball in its socket) is a detail
    extents = [e for e in extents if not any(o != e and o[0] <= e[0] and e[1] <= o[1] for o in extents)]
    seams, ball = [], set()
    for i in range(1, len(extents) - 1):
        (a0, a1), (b0, b1), (c0, c1) = extents[i - 1: i + 2]
        if b1 - b0 <= SEAM_SHORT * height and b0 < a1 and c0 < b1:
            seams.append(0.5 * (b0 + b1))
            ball.update((i - 1, i))  # the pairs (i-1, i) and (i, i+1) are this joint
    for i, ((a0, a1), (b0, b1)) in enumerate(zip(extents[:-1], extents[1:])):
        if i not in ball and b1 > a1 and a1 - b0 >= SEAM_OVERLAP * height:
            seams.append(0.5 * (b0 + a1))
    return np.sort(np.asarray(seams, np.float64))


def seam_index(parts: Shells | None, path: np.ndarray, height: float, fraction: float) -> int | None:
    """Index of ``path`` at the seam nearest the template's articulation at
    ``fraction`` of the path's arc length, within :data:`SEAM_WINDOW`; None
    where no seam is there (one shell, or the limb is one part there)."""
    if parts is None:
        return None
    s = arc(path)
    if len(path) < 3 or s[-1] == 0:
        return None
    seams = seams_along(parts, path, height)
    if len(seams) == 0:
        return None
    best = seams[np.argmin(np.abs(seams / s[-1] - fraction))]
    if abs(best / s[-1] - fraction) > SEAM_WINDOW:
        return None
    k = int(np.argmin(np.abs(s - best)))
    return k if 0 < k < len(path) - 1 else None
