"""Readings of the upper body's shape for :mod:`autorig_warp.upper` (issue 15).

Each says where the shape puts a joint, or is silent (None):

* :func:`head_base`: the head's lowest cross-section, where a head sits
  abruptly on a neck tube (:func:`section_areas`);
* :func:`shoulder_inside`: the shoulder joint at the arm's root on its
  skeleton, where the upper-arm bone leaves the body (:func:`outside_share`);
* :func:`elbow_step`: the elbow of an arm made of rigid parts, at the step
  in its thickness (:func:`thickness_along`).

Everything is in grid coordinates (voxel units, +Y up, facing +Z,
:mod:`autorig_warp.paths`), with the body's height in voxels. What each
threshold was read on is said at it.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .paths import arc, project

__all__ = ["head_base", "section", "section_areas", "shoulder_inside", "outside_share", "nearest_on", "elbow_step",
           "thickness_along", "ARM_ROOT", "BONE_OUTSIDE", "NECK_REACH", "HEAD_REACH", "NECK_TUBE", "HEAD_JUMP",
           "HEAD_RISE", "STEP_RATIO", "STEP_SIDE", "STEP_WINDOW", "STEP_FROM", "STEP_TOP", "STEP_REACH"]

#: Where the shoulder goes onto the arm's skeleton, it goes out to the arm's
#: root: the first point no thicker than this many times the upper arm's
#: middle (RobotExpressive's thin arms leave its torso within 1-2 voxels; the
#: same shoulders for 1.1-1.4 here).
ARM_ROOT = 1.25
#: The upper-arm bone (shoulder to elbow) may leave the solid for this share
#: of its length (voxel staircases) and still count as inside.
BONE_OUTSIDE = 0.02
#: How far above the neck's narrowest point (fraction of the height) the
#: neck's least cross-section is sought: a neck is 3-5 % of the height long.
NECK_REACH = 0.05
#: How far above the narrowest point (fraction of the height) the head's
#: base is sought: past the longest neck (twice a human's).
HEAD_REACH = 0.12
#: The neck tube ends where its horizontal cross-section grows past this
#: many times its least area.
NECK_TUBE = 1.5
#: The head sits on the neck abruptly when, within :data:`HEAD_RISE` of the
#: height above the tube's end, the cross-section reaches this many times
#: the neck's least area: 2.9-8 on the artist characters, at most 2.0 on the
#: anny bodies and MaleBaseMesh, whose necks widen gradually into the jaw.
HEAD_JUMP = 2.5
HEAD_RISE = 0.02
#: An arm whose thickness (the distance to the outside along its skeleton)
#: changes by this factor across an elbow (means over :data:`STEP_SIDE` of
#: the chain's length on either side) is made of rigid parts, and its elbow
#: is at that step: 2.0 on RobotExpressive's arms (a thin upper arm into a
#: forearm sleeve), at most 1.3 on the anny bodies, 1.4 on KayKitMannequin's
#: and 1.1 on the other artist characters' (read on all of them: no
#: character is held out for this threshold).
STEP_RATIO = 1.6
STEP_SIDE = 0.06
#: The step is sought within this much (fraction of the chain's length) of
#: the template's elbow.
STEP_WINDOW = 0.2
#: ... and never in the chain's first part (fraction of its length): a
#: shoulder ball or pad narrowing into the upper arm is a step too
#: (KayKitMannequin's, 1.7 at 0.14 of its arm; RobotExpressive's elbows are
#: at 0.23-0.25, the anny bodies' at 0.37).
STEP_FROM = 0.2
#: The elbow is where the thicker part reaches this share of its thickness
#: (its end nearest the step: the pivot inside the sleeve).
STEP_TOP = 0.9
#: The thickness is measured up to this fraction of the height (past an
#: arm's radius, 2-3 % on the anny bodies).
STEP_REACH = 0.04


def section(solid: np.ndarray, point: np.ndarray, half: int) -> tuple:
    """The piece of the horizontal slice of ``solid`` through ``point``
    (grid coordinates) that holds it, within ``half`` voxels across and in
    depth: its area (voxels; 0 outside the solid) and its centroid's
    (x, z), voxel centres (None outside)."""
    from scipy import ndimage

    i, y, k = np.clip(np.floor(point).astype(int), 0, np.array(solid.shape) - 1)
    x0, z0 = max(i - half, 0), max(k - half, 0)
    sl = solid[x0:i + half + 1, y, z0:k + half + 1]
    if not sl[i - x0, k - z0]:
        return 0.0, None
    lab, _ = ndimage.label(sl)
    piece = np.argwhere(lab == lab[i - x0, k - z0])
    return float(len(piece)), piece.mean(axis=0) + [x0 + 0.5, z0 + 0.5]


def section_areas(solid: np.ndarray, pts: np.ndarray, half: int) -> np.ndarray:
    """(k,) voxel counts: for each point (grid coordinates), the area of the
    piece of the horizontal slice of ``solid`` through it that holds it,
    within ``half`` voxels across and in depth (0 outside the solid)."""
    return np.array([section(solid, p, half)[0] for p in pts])


def head_base(solid: np.ndarray, height: float, neck_up: np.ndarray, k: int) -> int | None:
    """Index of ``neck_up`` (the path from the chest to the top of the head,
    grid coordinates) where the head joint goes when the head sits on its
    neck abruptly: the head's lowest cross-section, just above the neck
    tube. None where the neck widens gradually into the head (a human's
    jaw), or where the neck cannot be read: the placed joint stays.

    The neck's least cross-section is sought from ``k`` (where the head
    joint was placed: the neck's narrowest point,
    :func:`~autorig_warp.paths.narrowest`) up to :data:`NECK_REACH` of the
    height; the tube ends where the cross-section passes :data:`NECK_TUBE`
    times that least area (within :data:`HEAD_REACH` of the height above
    ``k``); the head starts there when the cross-section
    reaches :data:`HEAD_JUMP` times it within :data:`HEAD_RISE` of the
    height (:func:`section_areas`)."""
    up = np.arange(k, len(neck_up))
    up = up[neck_up[up, 1] <= neck_up[k, 1] + HEAD_REACH * height]
    area = section_areas(solid, neck_up[up], int(np.ceil(0.2 * height)))
    low = (neck_up[up, 1] <= neck_up[k, 1] + NECK_REACH * height) & (area > 0)
    if not low.any():
        return None
    m = int(np.argmin(np.where(low, area, np.inf)))
    above = np.flatnonzero((np.arange(len(up)) > m) & (area > NECK_TUBE * area[m]))
    if len(above) == 0:
        return None
    top = int(above[0])
    rise = neck_up[up[top:], 1] <= neck_up[up[top], 1] + HEAD_RISE * height
    if area[top:][rise].max() < HEAD_JUMP * area[m]:
        return None
    return int(up[top])


def outside_share(solid: np.ndarray, a: np.ndarray, b: np.ndarray, step: float = 0.25) -> float:
    """Share of the segment a -> b (grid coordinates) that lies outside
    ``solid``, sampled every ``step`` voxels."""
    n = int(np.ceil(np.linalg.norm(b - a) / step)) + 1
    pts = a + np.linspace(0, 1, n)[:, None] * (b - a)
    idx = np.floor(pts).astype(np.int64)
    ok = np.all((idx >= 0) & (idx < np.array(solid.shape)), axis=1)
    ok[ok] = solid[tuple(idx[ok].T)]
    return float(1 - ok.mean())


def nearest_on(path: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the polyline ``path`` nearest to ``p`` (:func:`~autorig_warp.paths.project`)."""
    return project(path, p)[1]


def shoulder_inside(solid: np.ndarray, height: float, path: np.ndarray, shoulder: np.ndarray,
                    elbow: np.ndarray) -> np.ndarray | None:
    """The shoulder joint on the arm's skeleton, at the arm's root, where
    the upper-arm bone leaves the body.

    Parameters
    ----------
    solid : (X, Y, Z) bool
    height : float
        The body's height in voxels.
    path : (k, 3) float
        The arm's skeleton path from the chest to the hand (grid coordinates).
    shoulder, elbow : (3,) float
        The placed upper-arm and forearm joints.

    Returns
    -------
    (3,) float64 or None
        None when the bone shoulder -> elbow is inside the solid (at most
        :data:`BONE_OUTSIDE` of it outside). Else the template's offset is
        wrong for this body and the joint goes onto ``path``: from the point
        nearest to ``shoulder`` out to the first where the arm is no thicker
        than :data:`ARM_ROOT` times its upper arm's middle (the median over
        30-70 % of the way to the elbow: a robot's thin arm leaving its
        torso), when that is within the first half of the way; else at that
        nearest point (the skeleton runs in the middle of the arm's root).
    """
    if outside_share(solid, shoulder, elbow) <= BONE_OUTSIDE:
        return None
    near = nearest_on(path, shoulder)
    i0 = int(np.argmin(np.linalg.norm(path - near, axis=1)))
    ie = int(np.argmin(np.linalg.norm(path - elbow, axis=1)))
    if ie - i0 < 5:
        return near
    way = path[i0:ie + 1]
    r, s = thickness_along(solid, height, way), arc(way)
    middle = r[(s >= 0.3 * s[-1]) & (s <= 0.7 * s[-1])]
    thin = np.flatnonzero(r <= ARM_ROOT * np.median(middle)) if len(middle) else []
    if len(thin) == 0 or thin[0] == 0 or s[thin[0]] > 0.5 * s[-1]:
        return near
    return way[thin[0]]


@lru_cache(maxsize=8)
def _shells(reach: int) -> tuple:
    """The voxel offsets within ``reach`` (a cube) in order of distance, and
    their distances."""
    offs = np.stack(np.meshgrid(*[np.arange(-reach, reach + 1)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    dist = np.sqrt((offs ** 2).sum(axis=1))
    order = np.argsort(dist, kind="stable")
    offs, dist = offs[order], dist[order]
    offs.setflags(write=False)  # shared by every caller through the cache
    dist.setflags(write=False)
    return offs, dist


def thickness_along(solid: np.ndarray, height: float, pts: np.ndarray) -> np.ndarray:
    """(k,) the Euclidean distance (voxels) from each point's voxel to the
    nearest empty one (outside the grid counts as empty), sought within
    :data:`STEP_REACH` of the height (farther counts as that far).

    Euclidean, not the chamfer :func:`~autorig_warp.anatomy.thickness`: a
    thin arm's 2-voxel radius must not round to the same value as 3. The
    voxels about the points are read in order of distance, a few hundred
    at a time, until each point has met an empty one: a distance transform
    of the arm's box took 5-15 ms an arm."""
    offs, dist = _shells(max(2, int(np.ceil(STEP_REACH * height))))
    centre = np.floor(pts).astype(np.int64)
    shape = np.array(solid.shape)
    out = np.full(len(pts), float(dist[-1]))
    todo = np.arange(len(pts))
    for start in range(0, len(offs), 256):
        idx = centre[todo][:, None, :] + offs[None, start:start + 256]
        ok = np.all((idx >= 0) & (idx < shape), axis=2)
        full = np.zeros(ok.shape, bool)
        full[ok] = solid[tuple(idx[ok].T)]
        hit = ~full.all(axis=1)
        out[todo[hit]] = dist[start + np.argmin(full[hit], axis=1)]
        todo = todo[~hit]
        if len(todo) == 0:
            break
    return out


def elbow_step(solid: np.ndarray, height: float, path: np.ndarray, fraction: float) -> int | None:
    """Index of ``path`` (an arm's chain path from the shoulder joint to the
    finger tips, grid coordinates) where its elbow is when the arm is made
    of rigid parts of different thickness, or None (a human arm).

    The thickness profile (:func:`thickness_along`, smoothed over 3 points) is
    compared on either side of each point within :data:`STEP_WINDOW` of
    ``fraction`` (the template's elbow); where the means over
    :data:`STEP_SIDE` of the length differ the most, by :data:`STEP_RATIO`
    or more, the elbow is at the thicker part's end nearest the step: the
    first point from there where the profile reaches :data:`STEP_TOP` of
    the way from the thin side's thickness to the thick side's.
    :func:`~autorig_warp.anatomy.articulation` finds the dips and bends of
    the same window; a step is neither."""
    from scipy import ndimage

    s = arc(path)
    if len(path) < 5 or s[-1] == 0:
        return None
    w = STEP_SIDE * s[-1]
    # the profile is only needed about the window
    near = np.flatnonzero(np.abs(s / s[-1] - fraction) <= STEP_WINDOW + 2 * STEP_SIDE)
    r = np.full(len(path), np.nan)
    r[near] = ndimage.uniform_filter1d(thickness_along(solid, height, path[near]), 3, mode="nearest")
    # mean thickness over w before and after each point of the window (sums along the profile)
    win = np.flatnonzero((np.abs(s / s[-1] - fraction) <= STEP_WINDOW) & (s >= STEP_FROM * s[-1]))
    c = np.concatenate([[0.0], np.cumsum(np.nan_to_num(r))])
    lo, hi = np.searchsorted(s, s[win] - w, "left"), np.searchsorted(s, s[win] + w, "right")
    n_l, n_r = win - lo, hi - win - 1
    ok = (n_l >= 2) & (n_r >= 2) & np.isfinite(r[lo]) & np.isfinite(r[np.maximum(hi - 1, 0)])
    if not ok.any():
        return None
    a = (c[win] - c[lo])[ok] / n_l[ok]
    b = (c[hi] - c[win + 1])[ok] / n_r[ok]
    q = np.maximum(a, b) / np.maximum(np.minimum(a, b), 1e-9)
    j = int(np.argmax(q))
    if q[j] < STEP_RATIO:
        return None
    at, a, b = int(win[ok][j]), float(a[j]), float(b[j])
    level = min(a, b) + STEP_TOP * abs(b - a)
    way = np.arange(at, len(path)) if b > a else np.arange(at, -1, -1)
    reach = way[r[way] >= level]
    return int(reach[0]) if len(reach) else None
