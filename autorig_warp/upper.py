"""The upper body where the shape says (issue 15): shoulders, elbows, head.

:func:`~autorig_warp.place.place_joints` puts the shoulder ball at the
template's offset from the skeleton's chest point, scaled by the height,
each elbow by the template's bone lengths (or where the arm bends or
narrows) and the head joint at the neck's narrowest point: priors from a
human in the template's T pose. On the artist characters they were the
worst joints (RiggedFigure's shoulders 8 % of the height off, on the corners
of its box head; RobotExpressive's elbows 8 %; every artist's head 2-5 %
low). This pass, after the placement, moves them where the body puts them
and re-lays what hangs off them (twist joints on their bones, the head's
children with the head):

* the shoulders and clavicles sit either side of the centred spine joint
  (:func:`_centre_shoulders`), the girdle turns with the arm's pose
  (:func:`girdle_turn`), and an upper-arm bone that leaves the body puts
  its shoulder onto the arm's skeleton at the arm's root
  (:func:`shoulder_inside`);
* an arm of rigid parts bends at the step in its thickness
  (:func:`elbow_step`);
* a head that sits abruptly on a neck tube has its joint at the head's
  base (:func:`head_base`), and the head joint keeps the neck's depth.

Each reading is silent where the shape does not speak. Everything is in
grid coordinates (voxel units, +Y up, facing +Z, :mod:`autorig_warp.paths`),
so nothing depends on the mesh's unit or position. The thresholds were read
from all five artist humanoids and the anny dev bodies (none held out for
them; what they were measured on is said at each); :data:`GIRDLE_SHARE` is
the anatomical ratio, :data:`BONE_OUTSIDE` a voxel staircase.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .errors import InputError
from .fit import _subtree
from .paths import arc, extend_tip, height_voxels, outward, rotation, smooth, to_grid, to_world
from .tree import _parents, tree_path
from .types import Chains, Landmarks, Rig, SkeletonGraph, VoxelGrid

__all__ = ["refine_upper", "girdle_turn", "shoulder_inside", "outside_share", "head_base", "section_areas",
           "elbow_step", "GIRDLE_SHARE", "ARM_ROOT", "BONE_OUTSIDE", "NECK_REACH", "HEAD_REACH", "NECK_TUBE",
           "HEAD_JUMP", "HEAD_RISE", "NECK_DEPTH", "STEP_RATIO", "STEP_SIDE", "STEP_WINDOW", "STEP_FROM", "STEP_TOP",
           "STEP_REACH"]

#: The share of an arm's turn down (or up) from the template's pose that the
#: shoulder girdle takes: the scapulohumeral rhythm, 2 : 1 between the
#: shoulder ball and the girdle (Inman, Saunders and Abbott 1944). Anny's
#: A-pose bodies and the A-pose artist characters have their shoulder joints
#: 1.5-4 voxels lower than the template's T-pose offset puts them. A body
#: posed by skinning with its clavicles kept still (the posed dev set's
#: armsDown60 and armsUp60) has its shoulders where its rest pose had them:
#: there the turn costs its upper arms 0.3-2.4 % of the height.
GIRDLE_SHARE = 1 / 3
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
#: The head joint's depth is the median depth of the neck's skeleton over
#: this fraction of the height below it.
NECK_DEPTH = 0.03
#: An arm whose thickness (the distance to the outside along its skeleton)
#: changes by this factor across an elbow (means over :data:`STEP_SIDE` of
#: the chain's length on either side) is made of rigid parts, and its elbow
#: is at that step: 2.0 on RobotExpressive's arms (a thin upper arm into a
#: forearm sleeve), at most 1.3 on the anny bodies, 1.4 on KayKitMannequin's
#: and 1.1 on the other artist characters' (read on all of them: no
#: character is held out for this threshold).
STEP_RATIO = 1.6
RECENTRE = 2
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


def _path(fit: dict, b: int) -> np.ndarray:
    """The skeleton path from the chest to point b continued to the limb's
    tip, as the placement lays it (:meth:`autorig_warp.place._Fit.path`);
    made once per point."""
    if b not in fit["paths"]:
        graph = fit["graph"]
        pts = outward(graph.points[tree_path(graph, fit["chest"], b, parents=fit["parents"])] + 0.5)
        fit["paths"][b] = smooth(np.vstack([pts, extend_tip(pts, fit["solid"], fit["height"])]))
    return fit["paths"][b]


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
    near = _nearest_on(path, shoulder)
    i0 = int(np.argmin(np.linalg.norm(path - near, axis=1)))
    ie = int(np.argmin(np.linalg.norm(path - elbow, axis=1)))
    if ie - i0 < 5:
        return near
    way = path[i0:ie + 1]
    r, s = _radius(solid, height, way), arc(way)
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
    return offs[order], dist[order]


def _radius(solid: np.ndarray, height: float, pts: np.ndarray) -> np.ndarray:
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

    The thickness profile (:func:`_radius`, smoothed over 3 points) is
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
    r[near] = ndimage.uniform_filter1d(_radius(solid, height, path[near]), 3, mode="nearest")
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


def _chain(rig: Rig, limb) -> list:
    """upper, the twists and middle, end: the limb's joints in order."""
    line = [limb.end]
    while line[-1] != limb.upper:
        line.append(int(rig.parents[line[-1]]))
    return line[::-1]


def _relay(pos: np.ndarray, tpos: np.ndarray, line: list) -> None:
    """The joints strictly inside ``line`` onto the straight bone between
    its ends, at their template arc-length fractions (in place)."""
    if len(line) < 3:
        return
    s = arc(tpos[line])
    f = s / s[-1] if s[-1] > 0 else np.linspace(0, 1, len(line))
    pos[line[1:-1]] = pos[line[0]] + np.outer(f[1:-1], pos[line[-1]] - pos[line[0]])


def _carry(points: np.ndarray, joints, a_old, b_old, a_new, b_new) -> None:
    """Move ``points[joints]`` by the similarity taking a_old -> b_old to
    a_new -> b_new (in place). Where the far point is unknown (a head with
    children keeps no crown end site) they stay: they were laid by the
    face's shape (eyes, jaw), which the joint's move does not change (moved
    with the anny rig's head, its eyes were 0.4 % of the height farther off)."""
    vo, vn = b_old - a_old, b_new - a_new
    no, nn = float(np.linalg.norm(vo)), float(np.linalg.norm(vn))
    if not (np.isfinite(no) and np.isfinite(nn) and no > 0 and nn > 0):
        return
    rot = rotation(vo, vn) * (nn / no)
    for j in joints:
        if np.isfinite(points[j]).all():
            points[j] = a_new + rot @ (points[j] - a_old)


def _move_head(fit: dict, chains: Chains, landmarks: Landmarks) -> None:
    """The head joint to the head's base where it sits on the neck abruptly,
    and at the neck's depth; its neck joints re-laid below it, what hangs
    off it carried along."""
    rig, pos, ends, solid, height = fit["rig"], fit["pos"], fit["ends"], fit["solid"], fit["height"]
    neck_up = _path(fit, landmarks.index["head"])
    head = chains.head
    old = pos[head].copy()
    # the placed head joint is at the neck's narrowest point
    k = int(np.argmin(np.linalg.norm(neck_up - old, axis=1)))
    b = head_base(solid, height, neck_up, k)
    new = old.copy()
    if b is not None:  # in the middle of the head's base across
        _, centroid = _section(solid, neck_up[b], int(np.ceil(0.2 * height)))
        new[:2] = centroid[0], neck_up[b, 1]
    # the skeleton wanders forward where it enters the head (a loop cut in
    # the face: the narrowest point can fall there, up to 2.5 voxels in front
    # of the anny rig's head joint); the joint keeps the neck's own depth
    neck = neck_up[(neck_up[:, 1] < new[1]) & (neck_up[:, 1] >= new[1] - NECK_DEPTH * height)]
    if len(neck):
        new[2] = float(np.median(neck[:, 2]))
    if np.allclose(new, old):
        return
    n = len(rig)
    tip = ends[chains.head_tip - n] if chains.head_tip >= n else pos[chains.head_tip]
    below = [int(j) for j in _subtree(rig, head) if j != head and j != chains.head_tip]
    _carry(pos, below, old, tip, new, tip)
    _carry(ends, [j for j in _subtree(rig, head) if j + n != chains.head_tip], old, tip, new, tip)
    pos[head] = new
    # neck joints after the first keep their template fractions between it and the head
    joints = list(chains.neck)
    if len(joints) >= 2:
        s = arc(fit["tpos"][joints + [head]])
        if s[-1] > 0:
            pos[joints[1:]] = pos[joints[0]] + np.outer((s / s[-1])[1:-1], new - pos[joints[0]])


def _centre_shoulders(pos: np.ndarray, chains: Chains) -> None:
    """The shoulder joints and clavicles of both arms moved across (X), as
    one, so that the shoulders lie either side of the spine joint they
    leave from.

    The placement puts each shoulder ball at the template's offset from the
    skeleton's chest point, which thinning can leave a voxel or two to one
    side of the body's middle (anny dev00 and dev04-06 by 1.5-2 voxels at
    R=150); the spine joints are centred on their cross-sections
    (:func:`~autorig_warp.anatomy.centre_across`), and an artist's or the
    anny rig's shoulders are symmetric about the spine."""
    arms = (chains.arm_l, chains.arm_r)
    shift = pos[chains.branch, 0] - 0.5 * (pos[arms[0].upper, 0] + pos[arms[1].upper, 0])
    for limb in arms:
        pos[[limb.upper, *limb.base], 0] += shift


def girdle_turn(shoulder: np.ndarray, elbow: np.ndarray, t_shoulder: np.ndarray, t_elbow: np.ndarray) -> float:
    """The angle (radians, positive down) the shoulder girdle turns by in
    the frontal plane: :data:`GIRDLE_SHARE` of how much lower the fitted
    upper arm points (shoulder -> elbow, its angle below the horizontal
    plane: an arm swung forward keeps its elevation) than the template's."""
    def below(a, b):
        d = b - a
        return float(np.arctan2(-d[1], np.hypot(d[0], d[2])))

    return GIRDLE_SHARE * (below(shoulder, elbow) - below(t_shoulder, t_elbow))


def _turn_girdle(pos: np.ndarray, tpos: np.ndarray, chains: Chains, limb) -> None:
    """The shoulder joint and the clavicle joints after the first turned
    down about the first (the sternoclavicular end) in the frontal plane by
    :func:`girdle_turn` (in place): the template's offsets hold for its own
    arm pose."""
    pivot = pos[limb.base[0]] if limb.base else pos[chains.branch]
    turn = girdle_turn(pos[limb.upper], pos[limb.middle], tpos[limb.upper], tpos[limb.middle])
    for j in (*limb.base[1:], limb.upper):
        v = pos[j, :2] - pivot[:2]
        side = 1.0 if v[0] >= 0 else -1.0
        r, angle = float(np.hypot(*v)), float(np.arctan2(v[1], abs(v[0]))) - turn
        pos[j, :2] = pivot[:2] + [side * r * np.cos(angle), r * np.sin(angle)]


def _move_shoulders(fit: dict, chains: Chains, landmarks: Landmarks) -> None:
    """Each shoulder girdle turned with its arm's pose (:func:`girdle_turn`),
    then each shoulder joint where its upper-arm bone lies inside the body
    (:func:`shoulder_inside`); the twist joints on the upper arm back onto
    the bone at their template fractions."""
    rig, pos, solid, height = fit["rig"], fit["pos"], fit["solid"], fit["height"]
    idx = landmarks.index
    for side, limb in (("l", chains.arm_l), ("r", chains.arm_r)):
        _turn_girdle(pos, fit["tpos"], chains, limb)
        new = shoulder_inside(solid, height, _path(fit, idx[f"hand_{side}"]), pos[limb.upper], pos[limb.middle])
        if new is not None:
            pos[limb.upper] = new
        line = _chain(rig, limb)
        _relay(pos, fit["tpos"], line[:line.index(limb.middle) + 1])


def _move_elbows(fit: dict, chains: Chains, landmarks: Landmarks) -> None:
    """Each elbow to the step between an arm's rigid parts
    (:func:`elbow_step`), the twist joints on its two bones re-laid; the
    hand stays."""
    rig, pos, tpos = fit["rig"], fit["pos"], fit["tpos"]
    for side, limb in (("l", chains.arm_l), ("r", chains.arm_r)):
        path = _path(fit, landmarks.index[f"hand_{side}"])
        path = path[int(np.argmin(np.linalg.norm(path - pos[limb.upper], axis=1))):]
        line = _chain(rig, limb)
        s = arc(tpos[line + [limb.tip]])
        if s[-1] == 0:
            continue
        k = elbow_step(fit["solid"], fit["height"], path, s[line.index(limb.middle)] / s[-1])
        if k is None:
            continue
        pos[limb.middle] = path[k]
        m = line.index(limb.middle)
        _relay(pos, tpos, line[:m + 1])
        _relay(pos, tpos, line[m:])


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
        The same rig with the shoulders symmetric about the spine and
        turned with the arms' pose, each upper-arm bone inside the body, an
        arm of rigid parts bent at its step (:func:`elbow_step`), the head
        joint at the neck's depth and at the head's base where it sits
        abruptly on the neck, and the joints that hang off them re-laid;
        every other joint as given.
    """
    from .chains import find_chains, template_points

    chains = chains or find_chains(template)
    if landmarks.chest is None:
        raise InputError("refine_upper() needs landmarks from correspond_tree() (with the chest)")
    chest = int(landmarks.index["chest"])
    fit = dict(rig=fitted, pos=to_grid(fitted.positions, grid), ends=to_grid(fitted.end_sites, grid),
               solid=grid.solid, height=float(height_voxels(grid)), tpos=template_points(template, chains),
               graph=graph, chest=chest, parents=_parents(graph, chest), paths={})  # one walk of the tree, three paths
    _move_head(fit, chains, landmarks)
    _centre_shoulders(fit["pos"], chains)
    _move_elbows(fit, chains, landmarks)
    _move_shoulders(fit, chains, landmarks)
    return fitted.replace(positions=to_world(fit["pos"], grid), end_sites=to_world(fit["ends"], grid))
