"""The upper body where the shape says (issue 15): shoulders and head.

:func:`~autorig_warp.place.place_joints` puts the shoulder ball (the upper
arm's joint) at the template's offset from the chest, scaled by the body's
height, and the head joint at the neck's narrowest point. Both are priors
from a human of the template's proportions; on artist characters they were
the worst joints (RiggedFigure's shoulders 8 % of the height off, sitting
on the corners of its box head; every artist's head joint 2-5 % low). This
pass runs after the placement and moves them to where the body itself puts
them, re-laying what hangs off them:

* :func:`shoulder_inside`: a bone lies inside the body. Where the
  template's offset puts the shoulder joint outside the arm (on a box
  head's corner, above a robot's thin arm: the bone to the elbow 40-57 %
  outside the solid; inside on every anny body), the prior is wrong for
  this body and the joint goes onto the arm's skeleton, which runs in the
  middle of the arm's root.
* :func:`head_base`: where the head sits on its neck abruptly (a toon's or
  a robot's head overhanging a thin neck tube), the head joint goes to the
  head's lowest cross-section: the artists put it there, at the top of the
  neck, not half-way up the tube where the narrowest point falls. A human
  neck widens gradually into the jaw; there the narrowest point stays.

Everything is in grid coordinates (voxel units, +Y up, facing +Z), as in
:mod:`autorig_warp.paths`, so nothing depends on the mesh's unit or position.
The head's thresholds were read from the neck profiles of all five artist
humanoids and of dev00, dev03, dev08 and dev09 (nothing of them is held out:
the anny bodies, whose pass is silent, are the check); the shoulder's rule
has no tuned constant (:data:`BONE_OUTSIDE` is a voxel staircase).
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .fit import _subtree
from .paths import arc, extend_tip, height_voxels, outward, rotation, smooth, to_grid, to_world
from .tree import _parents, tree_path
from .types import Chains, Landmarks, Rig, SkeletonGraph, VoxelGrid

__all__ = ["refine_upper", "shoulder_inside", "outside_share", "head_base", "section_areas", "BONE_OUTSIDE",
           "NECK_REACH", "HEAD_REACH", "NECK_TUBE", "HEAD_JUMP", "HEAD_RISE"]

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


def _path(fit: dict, b: int) -> np.ndarray:
    """The skeleton path from the chest to point b continued to the limb's
    tip, as the placement lays it (:meth:`autorig_warp.place._Fit.path`)."""
    graph, solid, height = fit["graph"], fit["solid"], fit["height"]
    pts = outward(graph.points[tree_path(graph, fit["chest"], b, parents=fit["parents"])] + 0.5)
    return smooth(np.vstack([pts, extend_tip(pts, solid, height)]))


def _section(solid: np.ndarray, point: np.ndarray, half: int) -> tuple:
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
    return np.array([_section(solid, p, half)[0] for p in pts])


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


def _nearest_on(path: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The point of the polyline ``path`` nearest to ``p``."""
    a, b = path[:-1], path[1:]
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-12)
    t = np.clip(((p - a) * d).sum(axis=1) / dd, 0, 1)
    q = a + t[:, None] * d
    return q[int(np.argmin(np.linalg.norm(q - p, axis=1)))]


def shoulder_inside(solid: np.ndarray, path: np.ndarray, shoulder: np.ndarray, elbow: np.ndarray) -> np.ndarray | None:
    """The shoulder joint on the arm's skeleton where the upper-arm bone
    leaves the body.

    Parameters
    ----------
    solid : (X, Y, Z) bool
    path : (k, 3) float
        The arm's skeleton path from the chest to the hand (grid coordinates).
    shoulder, elbow : (3,) float
        The placed upper-arm and forearm joints.

    Returns
    -------
    (3,) float64 or None
        None when the bone shoulder -> elbow is inside the solid (at most
        :data:`BONE_OUTSIDE` of it outside); else the point of ``path``
        nearest to ``shoulder``: the template's offset is wrong for this
        body, and the skeleton runs in the middle of the arm's root.
    """
    if outside_share(solid, shoulder, elbow) <= BONE_OUTSIDE:
        return None
    return _nearest_on(path, shoulder)


def _carry(points: np.ndarray, joints, a_old, b_old, a_new, b_new) -> None:
    """Move ``points[joints]`` by the similarity taking a_old -> b_old to
    a_new -> b_new (in place)."""
    vo, vn = b_old - a_old, b_new - a_new
    no, nn = float(np.linalg.norm(vo)), float(np.linalg.norm(vn))
    if no == 0 or nn == 0:
        return
    rot = rotation(vo, vn) * (nn / no)
    for j in joints:
        if np.isfinite(points[j]).all():
            points[j] = a_new + rot @ (points[j] - a_old)


def _move_head(fit: dict, chains: Chains, landmarks: Landmarks) -> None:
    """The head joint to the head's base where it sits on the neck abruptly;
    its neck joints re-laid below it, what hangs off it carried along."""
    rig, pos, ends, solid, height = fit["rig"], fit["pos"], fit["ends"], fit["solid"], fit["height"]
    idx = landmarks.index
    neck_up = _path(fit, idx["head"])
    head = chains.head
    # the placed head joint is at the neck's narrowest point
    k = int(np.argmin(np.linalg.norm(neck_up - pos[head], axis=1)))
    b = head_base(solid, height, neck_up, k)
    if b is None:
        return
    # in the middle of the head's base across, at the neck's depth (the
    # centroid's depth follows a face that juts forward: CesiumMan's 2 % off)
    _, centroid = _section(solid, neck_up[b], int(np.ceil(0.2 * height)))
    new = np.array([centroid[0], neck_up[b, 1], neck_up[b, 2]])
    old = pos[head].copy()
    n = len(rig)
    tip = ends[chains.head_tip - n] if chains.head_tip >= n else pos[chains.head_tip]
    below = [int(j) for j in _subtree(rig, head) if j != head and j != chains.head_tip]
    _carry(pos, below, old, tip, new, tip)
    _carry(ends, [j for j in _subtree(rig, head) if j + n != chains.head_tip], old, tip, new, tip)
    pos[head] = new
    # neck joints after the first keep their template fractions between it and the head
    neck = list(chains.neck)
    if len(neck) >= 2:
        t = fit["tpos"][neck + [head]]
        s = arc(t)
        if s[-1] > 0:
            f = s / s[-1]
            pos[neck[1:]] = pos[neck[0]] + np.outer(f[1:-1], new - pos[neck[0]])


def _move_shoulders(fit: dict, chains: Chains, landmarks: Landmarks) -> None:
    """Each shoulder joint where its upper-arm bone lies inside the body
    (:func:`shoulder_inside`); the twist joints on the upper arm back onto
    the bone at their template fractions."""
    rig, pos, solid, height = fit["rig"], fit["pos"], fit["solid"], fit["height"]
    idx = landmarks.index
    for side, limb in (("l", chains.arm_l), ("r", chains.arm_r)):
        path = _path(fit, idx[f"hand_{side}"])
        new = shoulder_inside(solid, path, pos[limb.upper], pos[limb.middle])
        if new is None:
            continue
        pos[limb.upper] = new
        line = [limb.middle]
        while line[-1] != limb.upper:
            line.append(int(rig.parents[line[-1]]))
        line = line[::-1]
        if len(line) > 2:
            s = arc(fit["tpos"][line])
            f = s / s[-1] if s[-1] > 0 else np.linspace(0, 1, len(line))
            pos[line[1:-1]] = new + np.outer(f[1:-1], pos[limb.middle] - new)


def refine_upper(fitted: Rig, template: Rig, graph: SkeletonGraph, grid: VoxelGrid, landmarks: Landmarks,
                 chains: Chains | None = None) -> Rig:
    """Move the shoulder and head joints of a placed rig to where the shape
    puts them (module notes): a pass after
    :func:`~autorig_warp.place.place_joints`.

    Parameters
    ----------
    fitted : Rig
        The placed rig (+Y up, the grid's frame).
    template : Rig
        The template it was placed from (its bone-length fractions re-lay
        the joints between two moved ones).
    graph : SkeletonGraph
    grid : VoxelGrid
        The skeleton and the grid the placement used.
    landmarks : Landmarks
        From :func:`~autorig_warp.tree.correspond_tree` (chest, head, hands).
    chains : Chains, optional
        The template's chains (default :func:`~autorig_warp.chains.find_chains`).

    Returns
    -------
    Rig
        The same rig with each upper-arm bone inside the body, the
        head joint at the head's base where it sits abruptly on the neck,
        and the joints that hang off them re-laid; every other joint as given.
    """
    from .chains import find_chains, template_points

    chains = chains or find_chains(template)
    if landmarks.chest is None:
        raise InputError("refine_upper() needs landmarks from correspond_tree() (with the chest)")
    chest = int(landmarks.index["chest"])
    fit = dict(rig=fitted, pos=to_grid(fitted.positions, grid), ends=to_grid(fitted.end_sites, grid),
               solid=grid.solid, height=float(height_voxels(grid)), tpos=template_points(template, chains),
               graph=graph, chest=chest, parents=_parents(graph, chest))  # one walk of the tree for the three paths
    _move_head(fit, chains, landmarks)
    _move_shoulders(fit, chains, landmarks)
    return fitted.replace(positions=to_world(fit["pos"], grid), end_sites=to_world(fit["ends"], grid))
