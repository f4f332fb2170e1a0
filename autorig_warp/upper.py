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

The readings are in :mod:`autorig_warp.upper_shape`; each is silent where
the shape does not speak. Everything is in
grid coordinates (voxel units, +Y up, facing +Z, :mod:`autorig_warp.paths`),
so nothing depends on the mesh's unit or position. The thresholds were read
from all five artist humanoids and the anny dev bodies (none held out for
them; what they were measured on is said at each); :data:`GIRDLE_SHARE` is
the anatomical ratio, :data:`~autorig_warp.upper_shape.BONE_OUTSIDE` a voxel staircase.
"""

from __future__ import annotations

import numpy as np

from .chains import limb_line
from .errors import InputError
from .paths import arc, extend_tip, height_voxels, outward, rotation, smooth, to_grid, to_world
from .tree import tree_parents, tree_path
from .types import Chains, Landmarks, Rig, SkeletonGraph, VoxelGrid
from .upper_shape import elbow_step, head_base, section, shoulder_inside

__all__ = ["refine_upper", "girdle_turn", "GIRDLE_SHARE", "NECK_DEPTH"]

#: The share of an arm's turn down (or up) from the template's pose that the
#: shoulder girdle takes: the scapulohumeral rhythm, 2 : 1 between the
#: shoulder ball and the girdle (Inman, Saunders and Abbott 1944). Anny's
#: A-pose bodies and the A-pose artist characters have their shoulder joints
#: 1.5-4 voxels lower than the template's T-pose offset puts them. A body
#: posed by skinning with its clavicles kept still (the posed dev set's
#: armsDown60 and armsUp60) has its shoulders where its rest pose had them:
#: there the turn costs its upper arms 0.3-2.4 % of the height.
GIRDLE_SHARE = 1 / 3

#: The head joint's depth is the median depth of the neck's skeleton over
#: this fraction of the height below it.
NECK_DEPTH = 0.03


def _path(fit: dict, b: int) -> np.ndarray:
    """The skeleton path from the chest to point b continued to the limb's
    tip, as the placement lays it (:meth:`autorig_warp.place._Fit.path`);
    made once per point."""
    if b not in fit["paths"]:
        graph = fit["graph"]
        pts = outward(graph.points[tree_path(graph, fit["chest"], b, parents=fit["parents"])] + 0.5)
        fit["paths"][b] = smooth(np.vstack([pts, extend_tip(pts, fit["solid"], fit["height"])]))
    return fit["paths"][b]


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
        _, centroid = section(solid, neck_up[b], int(np.ceil(0.2 * height)))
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
    below = [int(j) for j in rig.subtree(head) if j != head and j != chains.head_tip]
    _carry(pos, below, old, tip, new, tip)
    _carry(ends, [j for j in rig.subtree(head) if j + n != chains.head_tip], old, tip, new, tip)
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
    (:func:`shoulder_inside`), its clavicle carried along; the twist joints
    on the upper arm back onto the bone at their template fractions."""
    rig, pos, solid, height = fit["rig"], fit["pos"], fit["solid"], fit["height"]
    idx = landmarks.index
    for side, limb in (("l", chains.arm_l), ("r", chains.arm_r)):
        _turn_girdle(pos, fit["tpos"], chains, limb)
        new = shoulder_inside(solid, height, _path(fit, idx[f"hand_{side}"]), pos[limb.upper], pos[limb.middle])
        if new is not None:
            # the clavicle keeps its shape between the spine and the shoulder
            # (left where the template's offset had it, it sat in a box head)
            branch = pos[chains.branch].copy()
            _carry(pos, limb.base, branch, pos[limb.upper].copy(), branch, new)
            pos[limb.upper] = new
        line = limb_line(rig, limb)
        _relay(pos, fit["tpos"], line[:line.index(limb.middle) + 1])


def _move_elbows(fit: dict, chains: Chains, landmarks: Landmarks) -> None:
    """Each elbow to the step between an arm's rigid parts
    (:func:`elbow_step`), the twist joints on its two bones re-laid; the
    hand stays."""
    rig, pos, tpos = fit["rig"], fit["pos"], fit["tpos"]
    for side, limb in (("l", chains.arm_l), ("r", chains.arm_r)):
        path = _path(fit, landmarks.index[f"hand_{side}"])
        path = path[int(np.argmin(np.linalg.norm(path - pos[limb.upper], axis=1))):]
        line = limb_line(rig, limb)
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
               graph=graph, chest=chest, parents=tree_parents(graph, chest), paths={})  # one walk of the tree, three paths
    _move_head(fit, chains, landmarks)
    _centre_shoulders(fit["pos"], chains)
    _move_elbows(fit, chains, landmarks)
    _move_shoulders(fit, chains, landmarks)
    return fitted.replace(positions=to_world(fit["pos"], grid), end_sites=to_world(fit["ends"], grid))
