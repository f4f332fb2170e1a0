"""Beyond the paper: joints at the articulations, for any upright pose and rig.

§5.2 of the paper moves each scaled joint to the nearest skeleton voxel,
which puts elbows and knees wherever scaling left them, then moves them
sideways; its future work (§7) asks for joints at the articulations. Here
each chain of the rig, resolved by role (:mod:`autorig_warp.chains`), is laid
along its own path of the skeleton tree, and its joints are placed by the
template's relative bone lengths, by arc length (:func:`place_joints`). The
paths run between the tree's landmarks (:func:`autorig_warp.tree.correspond_tree`).

The template's torso (root, spine, neck, head, the head's top) is tied to
the skeleton at three of its points, which every rig convention shares
because they are defined by the body, not by the rig's joints: the pelvis
and chest junctions and the neck's narrowest point. In the template they
are taken at fixed heights between its hip balls and its shoulder balls
(:data:`PELVIS_ABOVE_HIPS`, :data:`CHEST_ABOVE_HIPS`, :data:`NECK_ABOVE_HIPS`,
measured on the bundled Mixamo template, where they fall on its ``Hips``,
``Spine2`` and ``Head`` joints); a joint between two of them keeps its
fraction of the template's arc length between them. A game-engine pelvis
below the pelvis point, or a ``Root`` on the floor, keeps its template
offset from it, scaled.

Where the shape speaks, it corrects the prior (:mod:`autorig_warp.anatomy`):
the toes end at the front of the footprint, the first neck joint sits at the
neck's base (a fourth tie of the torso), torso, neck and head joints are
centred across their cross-section, a knee or elbow goes where the limb
bends sharply or narrows between rigid parts, the ankle where the leg's
cross-section grows into the foot, and the pelvis point lies
:data:`PELVIS_DROP` below the skeleton's leg-torso junction, or lower where
that would put the hip balls high above the pelvis's widest slice; the hip
balls are across at the thighs' centres (:mod:`autorig_warp.pelvis`).
On a mesh made of several shells (a mannequin, a robot), whose limbs are
often straight tubes that show neither, a knee or elbow goes to the seam
where the limb's parts meet and a hip ball to the top of the thigh's part
(:mod:`autorig_warp.seams`); a mesh of one shell is placed as before, bit
for bit.

All the work is in voxel units (:mod:`autorig_warp.paths`), so the fit does
not depend on where the mesh stands or on its unit.
"""

from __future__ import annotations

import numpy as np

from .anatomy import ankle, articulation, centre_across, neck_base, toe_tip
from .chains import find_chains, limb_line, template_points
from .errors import FitError, InputError
from .io.roles import find_roles
from .pelvis import HIP_ABOVE_WIDEST, PelvisShape, pelvis_shape
from .seams import mesh_parts, part_top, seam_index, segment_of
from .paths import (arc, at_fraction, extend_tip, height_voxels, inside, march_out, narrowest, outward,
                    rotation, smooth, to_world)
from .tree import tree_path
from .types import Chains, Landmarks, Mesh, Rig, SkeletonGraph, VoxelGrid

__all__ = ["place_joints", "PELVIS_ABOVE_HIPS", "CHEST_ABOVE_HIPS", "NECK_ABOVE_HIPS", "FOOT_BACK", "NECK_WINDOW"]

#: Heights of the template's pelvis and chest junction points and of its
#: neck's narrowest point, as fractions of its hip-ball-to-shoulder-ball
#: height above the hip balls (the bundled template's Hips, Spine2, Head).
PELVIS_ABOVE_HIPS = 0.082
CHEST_ABOVE_HIPS = 0.746
NECK_ABOVE_HIPS = 1.22
#: How far (fraction of the height) the pelvis point lies below the
#: skeleton's junction of the legs and the torso: the fitted Hips and hip
#: balls were 0.81 and 0.90 % of the height too high on the tuned bodies
#: dev00-04 (0.99 and 1.04 % on the held-out dev05-09), and higher still on
#: every artist character.
PELVIS_DROP = 0.0085
#: How far back (fraction of the height) the direction to a foot's tip is
#: taken: the length of a foot, not of a shin.
FOOT_BACK = 0.04
#: Where along the path from the chest to the top of the head the neck's
#: narrowest point is sought (fractions of the path's arc length).
NECK_WINDOW = (0.15, 0.65)


class _Fit:
    """The state of one placement: template points, fitted points (grid
    coordinates, NaN until placed), and the skeleton to lay them on."""

    def __init__(self, rig: Rig, chains: Chains, graph: SkeletonGraph, grid: VoxelGrid, mesh: Mesh | None = None):
        self.rig, self.chains, self.graph = rig, chains, graph
        self.parts = mesh_parts(mesh, grid) if mesh is not None else None  # None: one shell, or no mesh
        self.n = len(rig)
        self.tpos = template_points(rig, chains)
        self.out = np.full((2 * self.n, 3), np.nan)
        self.solid = grid.solid
        self.height = float(height_voxels(grid))
        finite = np.isfinite(self.tpos).all(axis=1)
        tall = float(np.ptp(self.tpos[finite, 1]))
        if not tall > 0:
            raise FitError("the template rig has no height: all its joints and end sites are at one y (is it +Y up?)")
        self.scale = self.height / tall
        self.gpos = graph.points + 0.5  # exact voxel centres

    def path(self, a: int, b: int, *, tip: bool = True, back: float = 0.1) -> np.ndarray:
        """The skeleton path from point a to point b, continued to the limb's tip."""
        pts = outward(self.gpos[tree_path(self.graph, a, b)])
        if tip:
            pts = np.vstack([pts, extend_tip(pts, self.solid, self.height, back=back)])
        return smooth(pts)

    def lay(self, points: np.ndarray, template: list) -> None:
        """Joints ``template[1:]`` at their template arc-length fractions
        along ``points``; ``template[0]`` is already placed at points[0]."""
        s = arc(self.tpos[template])
        if s[-1] == 0:
            raise FitError(f"the rig chain ending at {self.rig.names[template[-1] % self.n]!r} has zero length")
        self.out[template[1:]] = at_fraction(points, s / s[-1])[1:]

    def follow(self, a_t, b_t, a_f, b_f, joints) -> None:
        """Place ``joints`` by the similarity (rotation, uniform scale) taking
        the template's a->b to the fitted a->b."""
        vt, vf = b_t - a_t, b_f - a_f
        if np.linalg.norm(vt) == 0 or np.linalg.norm(vf) == 0:
            rot, k = np.eye(3), self.scale
        else:
            rot, k = rotation(vt, vf), np.linalg.norm(vf) / np.linalg.norm(vt)
        for j in joints:
            self.out[j] = a_f + k * rot @ (self.tpos[j] - a_t)


def _torso_anchors(fit: _Fit) -> tuple:
    """Arc positions on the template's torso polyline (root, spine, neck, head,
    head top) of its pelvis, chest and neck points, and that polyline."""
    c, t = fit.chains, fit.tpos
    torso = [c.root, *c.spine, *c.neck, c.head, c.head_tip]
    s = arc(t[torso])
    y_hips = float(np.mean(t[[c.leg_l.upper, c.leg_r.upper], 1]))
    y_arms = float(np.mean(t[[c.arm_l.upper, c.arm_r.upper], 1]))
    y = np.maximum.accumulate(t[torso, 1])  # the torso rises; a dip must not fold the map
    span = y_arms - y_hips
    at = [float(np.interp(y_hips + f * span, y, s)) for f in (PELVIS_ABOVE_HIPS, CHEST_ABOVE_HIPS, NECK_ABOVE_HIPS)]
    return torso, s, at


def _place_torso(fit: _Fit, pelvis: int, chest: int, head: int) -> tuple:
    """Root, spine, neck and head along pelvis -> chest -> narrowest neck ->
    top of the head; returns the template and fitted pelvis and chest points."""
    torso, s, (s_p, s_c, s_n) = _torso_anchors(fit)
    t = fit.tpos[torso]
    point_t = lambda v: at_fraction(t, [v / s[-1]])[0]  # noqa: E731 - a point on the template polyline
    spine = smooth(outward(fit.gpos[tree_path(fit.graph, pelvis, chest)]))
    neck_up = fit.path(chest, head)
    # the head joint (the top of the neck) goes with the neck's narrowest
    # point, which is where it is on bodies of any proportions (a toon's big
    # head moves it far from the template's)
    k = narrowest(neck_up, fit.solid, NECK_WINDOW)
    pieces = [(s_p, s_c, spine)]
    if k is not None and s_c < s_n < s[-1]:
        b = neck_base(fit.solid, neck_up[: k + 1])
        s_b = float(s[torso.index(fit.chains.neck[0])]) if fit.chains.neck else None
        if b is not None and 0 < b < k and s_b is not None and s_c < s_b < s_n:
            pieces += [(s_c, s_b, neck_up[: b + 1]), (s_b, s_n, neck_up[b: k + 1])]
        else:
            pieces += [(s_c, s_n, neck_up[: k + 1])]
        pieces += [(s_n, s[-1], neck_up[k:])]
    else:
        pieces += [(s_c, s[-1], neck_up)]
    # the skeleton's leg-torso junction lies above the anatomical pelvis (the
    # medial axis of the crotch's Y shape branches above it)
    p_t, p_f = point_t(s_p), spine[0] - [0.0, PELVIS_DROP * fit.height, 0.0]
    for j, sj, tj in zip(torso, s, t):
        if sj <= s_p or s_c <= s_p:  # at or below the pelvis point: its template offset, scaled
            fit.out[j] = p_f + fit.scale * (tj - p_t)
            continue
        for lo, hi, pts in pieces:
            if lo <= sj <= hi and hi > lo:
                fit.out[j] = at_fraction(pts, [(sj - lo) / (hi - lo)])[0]
                break
    return p_t, point_t(s_c), p_f, spine[-1]


def _corner(pts: np.ndarray) -> int:
    """Where the path from the chest turns into the arm: its point farthest
    from the chord over the path's first 60 % (the shoulder is in its first
    half; the hand's own bend, fingers pointing forward or down, must not
    pull the chord)."""
    s = arc(pts)
    half = max(2, int(np.searchsorted(s, 0.6 * s[-1])))
    chord = pts[half] - pts[0]
    off = pts[:half] - pts[0]
    cc = float(chord @ chord)
    along = np.outer(off @ chord / cc, chord) if cc > 0 else np.zeros_like(off)
    return int(np.argmax(np.linalg.norm(off - along, axis=1)))


def _limb_chain(fit: _Fit, limb) -> list:
    """upper, the twists and middle, end, and the limb's tip, in order."""
    return limb_line(fit.rig, limb) + [limb.tip]


def _place_arm(fit: _Fit, limb, chest: int, hand: int, c_t, c_f) -> float:
    """Lay an arm from the shoulder ball to the finger tips; returns the
    depth offset the torso takes from it."""
    pts = fit.path(chest, hand)
    corner = _corner(pts)
    fit.out[limb.upper] = pts[corner]
    _lay_limb(fit, limb, pts[corner:])
    # the corner lies out where the arm's line meets the shoulder's curve;
    # the ball joint is at the template's offset from the chest across and
    # up, at the arm's own depth
    ball = c_f + fit.scale * (fit.tpos[limb.upper] - c_t)
    fit.out[limb.upper, :2] = ball[:2]
    return float(pts[corner, 2] - fit.scale * fit.tpos[limb.upper, 2])


def _lay_limb(fit: _Fit, limb, path: np.ndarray, end: tuple | None = None) -> None:
    """Lay the limb's chain along ``path`` by the template's fractions, in
    two pieces split at the middle joint where the shape shows it
    (:func:`_lay_limb_part`). With ``end`` (``(j, point)`` from
    :func:`~autorig_warp.anatomy.ankle`: the end joint between path points
    j - 1 and j), the chain is laid in two parts, up to the end joint and on
    from it to the tip.

    A seam between a multi-part mesh's shells moves the middle joint only
    (:func:`~autorig_warp.seams.seam_index`): the end joint and the tip stay
    where they were laid. Laid on by the template's fractions from a seam,
    the end would take the template's proportions for the part beyond, which
    a toon or robot breaks (RobotExpressive's big hands); and the seams at a
    wrist are not where artists put the joint (KayKitMannequin's lies inside
    the forearm's part, 0.02 of the height before the hand's)."""
    chain = _limb_chain(fit, limb)
    e = chain.index(limb.end)
    if end is not None and arc(fit.tpos[chain[e:]])[-1] > 0:  # a tip beyond the end joint to lay on to
        j, q = end
        _lay_limb_part(fit, limb, np.vstack([path[:j], q]), chain[:e + 1], seams=True)
        fit.lay(np.vstack([q, path[j:]]), chain[e:])
        return
    if not _lay_limb_part(fit, limb, path, chain, seams=False) and fit.parts is not None:
        # laid by the template's fractions: the middle joint to a seam before the end joint
        upto = np.vstack([path[:segment_of(path, fit.out[limb.end])], fit.out[limb.end]])
        s_t = arc(fit.tpos[chain[:e + 1]])
        m = chain.index(limb.middle)
        k = seam_index(fit.parts, upto, fit.height, s_t[m] / s_t[-1]) if s_t[-1] > 0 else None
        if k is not None:  # else what was laid stays, bit for bit
            fit.lay(upto[: k + 1], chain[: m + 1])
            fit.lay(upto[k:], chain[m: e + 1])


def _lay_limb_part(fit: _Fit, limb, path: np.ndarray, chain: list, *, seams: bool) -> bool:
    """Lay ``chain`` (from the limb's upper joint, through its middle one)
    along ``path``, split at the middle joint where the shape shows it:
    where the limb narrows or bends
    (:func:`~autorig_warp.anatomy.articulation`), else, with ``seams``, at
    the seam between two of a multi-part mesh's shells
    (:func:`~autorig_warp.seams.seam_index`). Returns whether it was split."""
    s_t = arc(fit.tpos[chain])
    if s_t[-1] == 0:
        fit.lay(path, chain)
        return False
    f = s_t[chain.index(limb.middle)] / s_t[-1]
    k = articulation(fit.solid, fit.height, path, f)
    if k is None and seams:
        k = seam_index(fit.parts, path, fit.height, f)
    if k is None:
        fit.lay(path, chain)
        return False
    m = chain.index(limb.middle)
    fit.lay(path[: k + 1], chain[: m + 1])
    fit.lay(path[k:], chain[m:])
    return True


def _place_leg(fit: _Fit, limb, leg: np.ndarray, thigh, p_t, p_f) -> float:
    """Lay a leg from the hip ball to the toes along ``leg`` (its path from
    the pelvis junction); returns the depth offset the pelvis takes from it.

    The hip ball is at the template's offset from the pelvis point, across
    (X) at the centre of the thigh (``thigh``, its X and Z, from
    :func:`~autorig_warp.pelvis.pelvis_shape`; None: the offset's); the
    ankle where the shape shows it (:func:`~autorig_warp.anatomy.ankle`),
    else by the template's fractions with the rest of the leg."""
    # the foot's skeleton turns forward at the ankle: aim its tip by the foot alone
    pts = toe_tip(fit.solid, fit.height, leg)
    hip = p_f + fit.scale * (fit.tpos[limb.upper] - p_t)
    if thigh is not None:
        hip[0] = thigh[0]
    fit.out[limb.upper] = hip
    near = int(np.argmin(np.linalg.norm(pts[: max(2, len(pts) // 2)] - hip, axis=1)))
    path = np.vstack([hip, pts[near + 1:]])
    _lay_limb(fit, limb, path, ankle(fit.solid, fit.height, path))
    return float(fit.out[limb.middle, 2] - fit.scale * fit.tpos[limb.middle, 2])


def _legs_in_parts(fit: _Fit, legs: list) -> None:
    """On legs made of parts, each hip ball at the top of its thigh's part,
    centred across it (:func:`~autorig_warp.seams.part_top`; a multi-part
    thigh turns about its own end, not at the template's offset from a
    pelvis placed by a human's proportions). The root keeps the template's
    convention (above the hip balls): artists of multi-part characters put
    it at the crotch, but there is no other multi-part character to check a
    rule on, and one-shell artists disagree."""
    c = fit.chains
    for limb, leg in zip((c.leg_l, c.leg_r), legs):
        top = part_top(fit.parts, leg, fit.height, fit.out[limb.middle])
        if top is not None:
            fit.out[limb.upper] = top


def _lower_pelvis(fit: _Fit, shape: PelvisShape | None, p_t, p_f) -> np.ndarray:
    """The pelvis point, moved down where the template's hip balls would sit
    more than :data:`~autorig_warp.pelvis.HIP_ABOVE_WIDEST` above the
    pelvis's widest slice (a wide, flat pelvis's skeleton junction lies high
    above the crotch); the joints already placed at their offsets from it
    (the root, a floor ``Root``) move with it. Returns the pelvis point."""
    if shape is None:
        return p_f
    c = fit.chains
    t_hips = float(np.mean(fit.tpos[[c.leg_l.upper, c.leg_r.upper], 1]))
    hips = p_f[1] + fit.scale * (t_hips - p_t[1])
    drop = min(0.0, shape.widest + HIP_ABOVE_WIDEST * fit.height - hips)
    if drop == 0:
        return p_f
    torso, s, (s_p, s_c, _) = _torso_anchors(fit)
    for j, sj in zip(torso, s):
        if sj <= s_p or s_c <= s_p:  # the joints _place_torso put at the pelvis point's offsets
            fit.out[j, 1] += drop
    return p_f + [0.0, drop, 0.0]


def _shift_depth(fit: _Fit, arm_depth: list, leg_depth: list, p_t, c_t, p_f, c_f) -> tuple:
    """Depth (Z) of the torso: its skeleton runs mid-way between belly and
    back, which varies from body to body, while a rig's spine sits near the
    back. The limbs' skeletons are on their joints' axes, so the torso takes
    its depth from them, by the template's offsets: the chest from the
    shoulders, the pelvis (and hip balls) from the knees; the spine between
    goes linearly from one to the other. Returns the shifted pelvis and
    chest points."""
    c = fit.chains
    shift_c = float(np.mean(arm_depth)) + fit.scale * c_t[2] - c_f[2]
    shift_p = float(np.mean(leg_depth)) + fit.scale * p_t[2] - p_f[2]
    torso, s, (s_p, s_c, _) = _torso_anchors(fit)
    for j, sj in zip(torso, s):
        if j in (c.root, *c.spine):
            f = float(np.clip((sj - s_p) / (s_c - s_p), 0, 1)) if s_c > s_p else 0.0
            fit.out[j, 2] += (1 - f) * shift_p + f * shift_c
    for limb in (c.leg_l, c.leg_r):
        fit.out[limb.upper, 2] += shift_p
    return p_f + [0, 0, shift_p], c_f + [0, 0, shift_c]


def _on_bones(fit: _Fit, limb) -> None:
    """Twist and roll joints back onto the fitted bone they sit on (upper to
    middle, middle to end), at their template fraction of it: the shoulder
    ball and the depth moved its ends after the chain was laid."""
    line = _limb_chain(fit, limb)[:-1]
    roles = [k for k, j in enumerate(line) if j in (limb.upper, limb.middle, limb.end)]
    for a, b in zip(roles[:-1], roles[1:]):
        if b - a < 2:
            continue
        s = arc(fit.tpos[line[a:b + 1]])
        f = s / s[-1] if s[-1] > 0 else np.linspace(0, 1, len(s))
        ends = fit.out[[line[a], line[b]]]
        fit.out[line[a + 1:b]] = ends[0] + np.outer(f[1:-1], ends[1] - ends[0])


def _end_made_sites(fit: _Fit, made: np.ndarray) -> None:
    """A made end site (a leaf the template gave none) ends where the solid
    ends along its bone, between half and 1.5 times its template length."""
    n = fit.n
    for j in np.flatnonzero(made):
        if j + n in (fit.chains.head_tip, *(limb.tip for limb in fit.chains.limbs.values())):
            continue  # already at the extremity
        v = fit.out[j + n] - fit.out[j]
        length = float(np.linalg.norm(v))
        if length == 0:
            continue
        end = march_out(fit.out[j], v, fit.solid, limit=1.5 * length)
        reach = float(np.linalg.norm(end - fit.out[j]))
        fit.out[j + n] = end if reach >= 0.5 * length else fit.out[j] + 0.5 * v


def place_joints(rig: Rig, graph: SkeletonGraph, grid: VoxelGrid, landmarks: Landmarks,
                 chains: Chains | None = None, *, mesh: Mesh | None = None) -> Rig:
    """Lay every rig chain along its skeleton path; joints by bone length.

    * Torso: root, spine (any number of joints), neck and head along the
      skeleton path pelvis -> chest -> top of the head, tied at the pelvis,
      the chest and the neck's narrowest point (module notes); a joint below
      the pelvis point (a floor ``Root``) keeps its template offset, scaled.
    * Arms: from the point where the path from the chest turns into the arm,
      continued to the finger tips: upper arm, twist segments, forearm,
      hand, longest finger's tip, each at its template arc-length fraction.
      The shoulder ball is at the template's offset from the chest across and
      up, at the depth of the arm's path.
    * Legs: the hip ball at the template's offset from the pelvis point
      (lowered with the pelvis point where it would sit high above the
      pelvis's widest slice), across at the thigh's centre; then twists
      and knee along the path to the ankle, which goes where the leg's
      cross-section grows into the foot (else by the template's
      fractions), and on to the toe tip. With a multi-part ``mesh``, the
      knee goes to the seam between the leg's parts and the hip ball to
      the top of the thigh's part, where the parts show them.
    * The torso's depth comes from the limbs (:func:`_shift_depth`).
    * Clavicles and hip bones follow the chest-to-shoulder and
      pelvis-to-hip similarity; fingers, toes and the head's children follow
      their hand, foot or head by the similarity taking the template's
      joint-to-tip vector to the fitted one; any other joint keeps its
      template offset from its parent, scaled.
    * Joints end inside the solid: a joint outside it moves to the nearest
      non-empty voxel centre.

    Parameters
    ----------
    rig : Rig
        The template (roles found by name when missing).
    graph : SkeletonGraph
    grid : VoxelGrid
        The grid the skeleton came from.
    landmarks : Landmarks
        From :func:`~autorig_warp.tree.correspond_tree` (with pelvis and chest).
    chains : Chains, optional
        Default :func:`~autorig_warp.chains.find_chains` of the rig.
    mesh : Mesh, optional
        The mesh the grid was made from (+Y up, the grid's frame). Where it
        is made of several shells, a knee or elbow goes to the seam its
        limb's path crosses (:mod:`autorig_warp.seams`); one shell, or
        None, changes nothing.

    Returns
    -------
    Rig
        Same names, parents, roles; new positions and end sites (+Y up, the
        grid's frame), with an end site for every leaf joint.
    """
    if landmarks.pelvis is None or landmarks.chest is None:
        raise InputError("place_joints() needs landmarks from correspond_tree() (with pelvis and chest)")
    roles = rig.roles or find_roles(rig)
    rig = rig.replace(roles=roles)
    chains = chains or find_chains(rig, roles)
    fit = _Fit(rig, chains, graph, grid, mesh)
    c, idx = chains, landmarks.index
    p_t, c_t, p_f, c_f = _place_torso(fit, idx["pelvis"], idx["chest"], idx["head"])
    arm_depth = [_place_arm(fit, limb, idx["chest"], idx[f"hand_{s}"], c_t, c_f) for s, limb in (("l", c.arm_l), ("r", c.arm_r))]
    legs = [fit.path(idx["pelvis"], idx[f"foot_{s}"], back=FOOT_BACK) for s in "lr"]
    shape = pelvis_shape(fit.solid, fit.height, *legs)
    p_f = _lower_pelvis(fit, shape, p_t, p_f)
    thighs = (shape.thigh_l, shape.thigh_r) if shape is not None else (None, None)
    leg_depth = [_place_leg(fit, limb, leg, thigh, p_t, p_f) for limb, leg, thigh in zip((c.leg_l, c.leg_r), legs, thighs)]
    p_f, c_f = _shift_depth(fit, arm_depth, leg_depth, p_t, c_t, p_f, c_f)
    if fit.parts is not None:
        _legs_in_parts(fit, legs)
    out, t, n = fit.out, fit.tpos, fit.n
    for limb, a_t, a_f in ((c.arm_l, c_t, c_f), (c.arm_r, c_t, c_f), (c.leg_l, p_t, p_f), (c.leg_r, p_t, p_f)):
        fit.follow(a_t, t[limb.upper], a_f, out[limb.upper], limb.base)  # clavicles keep the template's shape
    for limb in c.limbs.values():
        _on_bones(fit, limb)
    middle = [c.root, *c.spine, *c.neck, c.head]
    out[middle] = centre_across(fit.solid, out[middle])
    for j in c.above:
        out[j] = p_f + fit.scale * (t[j] - p_t)
    # below each hand and foot (fingers, toes) and the head: follow by a similarity
    for joint, tip, below in [(lb.end, lb.tip, lb.digits) for lb in c.limbs.values()] + [(c.head, c.head_tip, [int(j) for j in rig.subtree(c.head)[1:]])]:
        todo = [i for i in [*below, *(b + n for b in (joint, *below))] if np.isnan(out[i]).any() and np.isfinite(t[i]).all()]
        fit.follow(t[joint], t[tip], out[joint], out[tip], todo)
    for i in range(n):  # everything else keeps its offset from its parent, scaled
        if np.isnan(out[i]).any():
            out[i] = out[rig.parents[i]] + fit.scale * (t[i] - t[rig.parents[i]])
    for i in range(n, 2 * n):
        if np.isnan(out[i]).any() and np.isfinite(t[i]).all():
            out[i] = out[i - n] + fit.scale * (t[i] - t[i - n])
    has_child = np.zeros(n, bool)
    has_child[rig.parents[rig.parents >= 0]] = True
    made = ~np.isfinite(rig.end_sites).all(axis=1) & np.isfinite(t[n:]).all(axis=1)
    _end_made_sites(fit, made & ~has_child)
    positions = out[:n].copy()
    body = np.setdiff1d(np.arange(n), c.above)  # a floor Root stays between the feet
    positions[body] = inside(out[body], fit.solid)
    end_sites = out[n:] + (positions - out[:n])
    end_sites[made & has_child] = np.nan  # a head's estimated crown served the fit; it is not an end site
    return rig.replace(positions=to_world(positions, grid), end_sites=to_world(end_sites, grid))
