"""Bones of a rig as line segments, for binding.

A rig here is joints only; the bone that joint ``j`` moves runs from ``j`` to
its children. Ours, since the bind papers take bones as given: which segments
stand for which joint.
"""

from __future__ import annotations

import numpy as np

from ..types import Rig, VoxelGrid

__all__ = ["bone_segments", "segment_distances", "segment_flags", "joint_excess", "LEAF_REACH"]

#: A leaf joint without an end site gets a bone along its parent's direction
#: to where the solid ends, at most this fraction of the grid's height long (a
#: head's joint often sits low at the top of a short neck bone, yet its bone
#: must reach the crown).
LEAF_REACH = 0.25


def _leaf_tip(rig: Rig, j: int, grid: VoxelGrid | None) -> np.ndarray:
    """Where the bone of leaf joint ``j`` ends: its end site when the rig has
    one; else along its parent's direction until the solid ends (at most
    ``LEAF_REACH`` of the grid's height; a head, a finger tip or a toe reaches
    its part's end); else the joint itself (a point)."""
    head = rig.positions[j]
    if np.all(np.isfinite(rig.end_sites[j])):
        return rig.end_sites[j]
    parent = rig.parents[j]
    if parent < 0 or grid is None:
        return head
    direction = head - rig.positions[parent]
    length = float(np.linalg.norm(direction))
    if length <= 0:
        return head
    direction /= length
    step = 0.5 * grid.pitch
    n = max(1, int(np.ceil(LEAF_REACH * (grid.shape[1] - 2) * grid.pitch / step)))
    samples = head + np.outer(np.arange(1, n + 1) * step, direction)
    idx = np.floor((samples - grid.origin) / grid.pitch).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.array(grid.shape)), axis=1)
    solid = np.zeros(n, bool)
    solid[inside] = grid.solid[tuple(idx[inside].T)]
    stop = int(np.argmin(solid)) if not solid.all() else n
    return head + direction * step * stop


def main_child(rig: Rig, j: int, kids: list) -> int:
    """The child that continues joint ``j``'s bone: the one most in line with
    the parent-to-``j`` direction (+Y for the root), as a spine continues
    into the neck rather than a shoulder."""
    p = rig.parents[j]
    up = rig.positions[j] - rig.positions[p] if p >= 0 else np.array([0.0, 1.0, 0.0])
    best, score = kids[0], -np.inf
    for c in kids:
        d = rig.positions[c] - rig.positions[j]
        n = float(np.linalg.norm(d)) * float(np.linalg.norm(up))
        cos = float(d @ up) / n if n > 0 else -1.0
        if cos > score:
            best, score = c, cos
    return best


def bone_segments(rig: Rig, weighted: np.ndarray, grid: VoxelGrid | None = None, branches: str = "all") -> tuple:
    """The segments that stand for each weighted joint's bone.

    Joint ``j``'s bone is the segments from ``j`` to each of its weighted
    children (a hip joint with a spine and two legs has three); a joint with
    no weighted child gets one segment to its leaf tip (:func:`_leaf_tip`).

    Parameters
    ----------
    rig : Rig
    weighted : (j,) bool
        Joints that may receive weight.
    grid : VoxelGrid, optional
        Used to end leaf bones where the solid ends.
    branches : {"all", "main"}
        A segment to every weighted child, or only to :func:`main_child`
        (Blender's bones: a head and one tail).

    Returns
    -------
    seg_a, seg_b : (s, 3) float64
        Segment ends.
    seg_bone : (s,) int64
        Joint index of each segment.
    """
    a, b, owner = [], [], []
    for j in np.flatnonzero(weighted):
        kids = [c for c in rig.children(int(j)) if weighted[c]]
        if branches == "main" and len(kids) > 1:
            kids = [main_child(rig, int(j), kids)]
        tips = [rig.positions[c] for c in kids] or [_leaf_tip(rig, int(j), grid)]
        for tip in tips:
            a.append(rig.positions[j])
            b.append(tip)
            owner.append(int(j))
    return np.array(a, np.float64).reshape(-1, 3), np.array(b, np.float64).reshape(-1, 3), np.array(owner, np.int64)


def segment_distances(points, seg_a, seg_b, *, chunk: int = 65536) -> np.ndarray:
    """Euclidean distance from each point to each segment.

    Parameters
    ----------
    points : (v, 3) float
    seg_a, seg_b : (s, 3) float

    Returns
    -------
    (v, s) float64
    """
    points = np.asarray(points, np.float64)
    ab = seg_b - seg_a
    den = np.einsum("si,si->s", ab, ab)
    safe = np.where(den > 0, den, 1.0)
    out = np.empty((len(points), len(seg_a)))
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk, None, :] - seg_a[None]
        t = np.clip(np.einsum("vsi,si->vs", p, ab) / safe, 0.0, 1.0) * (den > 0)
        out[start : start + chunk] = np.linalg.norm(p - t[..., None] * ab, axis=2)
    return out


def segment_flags(rig: Rig, weighted, seg_b, seg_bone) -> tuple:
    """Per segment: whether its end is a weighted child joint of its bone, and
    whether its bone has a weighted parent. Returns two (s,) bool arrays."""
    child_end = np.array([any(weighted[c] and np.allclose(seg_b[s], rig.positions[c]) for c in rig.children(int(seg_bone[s])))
                          for s in range(len(seg_bone))], bool)
    parent = rig.parents[seg_bone]
    parent_start = (parent >= 0) & np.asarray(weighted)[np.maximum(parent, 0)]
    return child_end, parent_start


def joint_excess(points, bones, seg_a, seg_b, seg_bone, rig: Rig, weighted) -> np.ndarray:
    """How far past its bone's joints each point lies, for the given bones.

    For a point and a bone, on each of the bone's segments: the distance
    along the segment's axis beyond its end when the end is a weighted
    child joint (that side is the child's), or before its start when the
    joint has a weighted parent (that side is the parent's), on the bone's
    segment nearest the point (the first of equally near ones; the least
    over the segments would let a root's segment up the spine excuse the
    root everywhere below it). Zero for a point between its bone's joints.
    Ours: it breaks the tie a plain distance leaves at every joint (a chin
    is as far from the neck's end as from the head's start). The bind adds
    it in its Warp kernel (``kernels.skin.joint_excess``); this is the
    reference the tests hold it to.

    Parameters
    ----------
    points : (v, 3) float
    bones : (v, s) int
        Joint ids (-1 ignored: excess 0).
    seg_a, seg_b, seg_bone : the segments of :func:`bone_segments`.

    Returns
    -------
    (v, s) float64
    """
    points = np.asarray(points, np.float64)
    ab = seg_b - seg_a
    length = np.linalg.norm(ab, axis=1)
    unit = ab / np.where(length > 0, length, 1.0)[:, None]
    child_end, parent_start = segment_flags(rig, weighted, seg_b, seg_bone)
    # segments of each bone, padded with -1
    per_bone = [np.flatnonzero(seg_bone == j) for j in range(len(rig))]
    width = max(1, max(len(p) for p in per_bone))
    table = np.full((len(rig) + 1, width), -1, np.int64)
    for j, rows in enumerate(per_bone):
        table[j, : len(rows)] = rows
    out = np.zeros(bones.shape)
    for k in range(bones.shape[1]):
        segs = table[np.where(bones[:, k] >= 0, bones[:, k], len(rig))]  # (v, width)
        valid = segs >= 0
        s = np.maximum(segs, 0)
        along = np.einsum("vwi,vwi->vw", points[:, None, :] - seg_a[s], unit[s])
        past = np.where(child_end[s], np.maximum(along - length[s], 0.0), 0.0)
        before = np.where(parent_start[s], np.maximum(-along, 0.0), 0.0)
        excess = np.where(valid & (length[s] > 0), past + before, 0.0)
        t = np.clip(along / np.where(length[s] > 0, length[s], 1.0), 0.0, 1.0) * (length[s] > 0)
        gap = np.linalg.norm(points[:, None, :] - (seg_a[s] + (t * length[s])[..., None] * unit[s]), axis=2)
        nearest = np.argmin(np.where(valid, gap, np.inf), axis=1)
        out[:, k] = excess[np.arange(len(points)), nearest]
    return out
