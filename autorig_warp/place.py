"""Beyond the paper: joints at the articulations, for any upright pose.

The paper's future work (§7) asks for two things this module does:

* a correspondence that does not depend on the arms lying in the upper
  octants (§4.4 fails on an A-pose), and on one end point per foot (§6, the
  alien), by reading the skeleton's tree structure instead of its bounding box
  (:func:`correspond_tree`);
* joints placed at the articulations instead of at the nearest skeleton voxel
  (§5.2 puts elbows and knees wherever scaling left them, then moves them
  sideways): each rig chain is laid along its own skeleton path, and its joints
  are placed by the template's relative bone lengths, by arc length
  (:func:`place_joints`).

Both use two points of the skeleton tree that §4.3's merged junctions stand
for: the *pelvis*, where the paths from the two feet to the head meet, and the
*chest*, where the paths from the two hands to the head meet (on a tree, the
median of three leaves is the one point on all three of their paths).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

from .correspond import octant_of
from .errors import FitError, InputError
from .fit import _subtree, rig_ends
from .io.roles import find_roles
from .types import Landmarks, Rig, SkeletonGraph, VoxelGrid

__all__ = ["correspond_tree", "place_joints", "tree_path", "extend_tip", "outward"]

#: End points below this fraction of the skeleton's height stand on the floor.
FLOOR_BAND = 0.2
#: Floor end points whose tree path stays below this fraction of the height
#: belong to one foot (two feet part at the pelvis, about half the height up).
FOOT_SPAN = 0.3
#: A standing figure's skeleton is at least this tall for its horizontal
#: length (a T-pose's arm span is about its height; a body lying down is 0.2).
MIN_STANDING = 0.4
#: A standing figure's pelvis-to-head line leans less than this from vertical.
MAX_LEAN_DEG = 45.0


def _parents(graph: SkeletonGraph, root: int) -> np.ndarray:
    """Predecessor of every point on the tree walked from ``root``."""
    n = len(graph.points)
    e = graph.edges
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    _, pred = breadth_first_order(adj, root, directed=False, return_predecessors=True)
    return pred


def tree_path(graph: SkeletonGraph, a: int, b: int, *, parents=None) -> np.ndarray:
    """(k,) int64: the points on the tree path from point ``a`` to point ``b``."""
    pred = _parents(graph, a) if parents is None else parents
    path = [b]
    while path[-1] != a:
        nxt = pred[path[-1]]
        if nxt < 0:
            raise FitError("the skeleton graph is not connected between two landmarks")
        path.append(int(nxt))
    return np.array(path[::-1], dtype=np.int64)


def _median(graph: SkeletonGraph, a: int, b: int, c: int) -> int:
    """The point on all three tree paths between leaves a, b and c."""
    pa = _parents(graph, a)
    on_ab = set(tree_path(graph, a, b, parents=pa).tolist())
    on_ac = tree_path(graph, a, c, parents=pa)
    # walking from a toward c, the last point still on a-b is where the paths part
    inside = [p for p in on_ac.tolist() if p in on_ab]
    return int(inside[-1])


def _feet(graph: SkeletonGraph, points: np.ndarray, below: float) -> list:
    """Group floor end points into feet: two belong to one foot when the tree
    path between them stays below ``below`` (they part in the foot, not at
    the pelvis); a heel and a toe tip are one foot, two feet side by side are
    not, however close they stand."""
    groups = []
    for i, p in enumerate(points.tolist()):
        parents = _parents(graph, p)
        same = [g for g in groups
                if graph.positions[tree_path(graph, p, int(points[g[0]]), parents=parents), 1].max() < below]
        groups = [g for g in groups if g not in same] + [sorted([i] + [j for g in same for j in g])]
    return groups


def correspond_tree(graph: SkeletonGraph, grid: VoxelGrid) -> Landmarks:
    """Match end points to feet, head and hands by the tree's shape.

    1. Feet: the end points in the lowest :data:`FLOOR_BAND` of the skeleton,
       grouped into feet (two whose tree path stays below :data:`FOOT_SPAN` of
       the height are one foot: a heel and a toe tip, as on the paper's
       alien); exactly two feet are needed, each represented by its lowest
       point; the one on +X is the left.
    2. Head: of the other end points, the one whose direction from the pelvis
       is closest to straight up. Hands: the farthest end points from the
       body's mid-line on each side; arms may point anywhere but up.
    3. Pelvis: the tree median of the two feet and the head; chest: the median
       of the two hands and the head. The pelvis is the root.

    Refused, with the reason: fewer than five end points (a ball, a box, a
    cylinder), a skeleton far longer than tall (lying down,
    :data:`MIN_STANDING`), more than two feet on the floor (a quadruped), a
    pelvis-to-head line leaning more than :data:`MAX_LEAN_DEG`, a side
    without a hand.
    """
    if not isinstance(graph, SkeletonGraph):
        raise InputError(f"correspond_tree() needs a SkeletonGraph, got {type(graph).__name__}")
    ends = graph.ends
    if len(ends) < 5:
        raise FitError(
            f"not a humanoid: the skeleton has {len(ends)} end points, and a head, two hands and two feet need 5 "
            "(a ball, a box or a cylinder has fewer)"
        )
    pos = graph.positions
    box = np.stack([pos.min(axis=0), pos.max(axis=0)])
    height = box[1, 1] - box[0, 1]
    length = float(np.max(box[1, [0, 2]] - box[0, [0, 2]]))
    if height < MIN_STANDING * length:
        raise FitError(
            f"the figure is lying down: its skeleton is {height / length:.2f} times as tall as it is long "
            f"(a standing figure is at least {MIN_STANDING}); give the up axis with --up / up="
        )
    e = pos[ends]
    low = np.flatnonzero(e[:, 1] <= box[0, 1] + FLOOR_BAND * height)
    feet = _feet(graph, ends[low], box[0, 1] + FOOT_SPAN * height)
    if len(feet) > 2:
        raise FitError(f"not a biped: {len(feet)} separate limbs reach the floor (a quadruped?); two feet are expected")
    if len(feet) < 2:
        raise FitError(f"only {len(feet)} foot reaches the floor; two are expected (is the figure standing upright?)")
    foot = [int(low[g][np.argmin(e[low[g], 1])]) for g in feet]
    foot_l, foot_r = sorted(foot, key=lambda k: -e[k, 0])
    if e[foot_l, 0] == e[foot_r, 0]:
        raise FitError("the two feet are not side by side along X (is +X the character's left?)")
    rest = np.setdiff1d(np.arange(len(ends)), np.concatenate([low[g] for g in feet]))
    if len(rest) < 3:
        raise FitError(f"{len(rest)} end points above the feet; a head and two hands are needed")

    # the pelvis, provisionally from the highest remaining point, to measure directions from
    top = int(rest[np.argmax(e[rest, 1])])
    pelvis = _median(graph, int(ends[foot_l]), int(ends[foot_r]), int(ends[top]))
    d = e[rest] - pos[pelvis]
    up = d[:, 1] / np.maximum(np.linalg.norm(d, axis=1), 1e-12)
    head = int(rest[np.argmax(up)])
    pelvis = _median(graph, int(ends[foot_l]), int(ends[foot_r]), int(ends[head]))
    v = e[head] - pos[pelvis]
    lean = np.degrees(np.arccos(np.clip(v[1] / max(np.linalg.norm(v), 1e-12), -1, 1)))
    if lean > MAX_LEAN_DEG:
        raise FitError(f"the figure is not upright: its pelvis-to-head line leans {lean:.0f} deg from +Y "
                       f"(more than {MAX_LEAN_DEG:.0f}; lying down? give the up axis with --up / up=)")
    side = rest[rest != head]
    mid = pos[pelvis][0]
    left, right = side[e[side, 0] > mid], side[e[side, 0] < mid]
    if len(left) == 0 or len(right) == 0:
        raise FitError(f"no end point for the {'left' if len(left) == 0 else 'right'} hand on its side of the body")
    hand_l = int(left[np.argmax(e[left, 0])])
    hand_r = int(right[np.argmin(e[right, 0])])
    chest = _median(graph, int(ends[hand_l]), int(ends[hand_r]), int(ends[head]))

    roles = {"head": head, "hand_l": hand_l, "hand_r": hand_r, "foot_l": foot_l, "foot_r": foot_r}
    index = {r: int(ends[k]) for r, k in roles.items()}
    index["pelvis"], index["chest"] = pelvis, chest
    labels = octant_of(e, box)
    return Landmarks(
        root=pos[pelvis],
        **{r: pos[index[r]] for r in roles},
        index=index,
        octant={r: labels[k] for r, k in roles.items()},
        box=box,
    )


def outward(points: np.ndarray) -> np.ndarray:
    """Keep the points of a path that are farther from its start than every
    point before them: detours that turn back (half of a loop cut in the
    face, a curl at a tip) would otherwise lengthen the limb."""
    d = np.linalg.norm(points - points[0], axis=1)
    keep = d >= np.maximum.accumulate(d)
    return points[keep]


def extend_tip(points: np.ndarray, grid: VoxelGrid, *, back: float = 0.1) -> np.ndarray:
    """Where a limb really ends: from a skeleton path's last point, march on in
    the direction the path took over its last ``back`` x height, until the
    solid is left.

    Thinning stops short of the extremities (by half a limb's width or more:
    the top of the head, the finger tips, the toes); the template's end sites
    sit at the extremities, so the chain needs this point.

    Parameters
    ----------
    points : (k, 3) float
        The path, from its anchor to the limb's end point.
    grid : VoxelGrid

    Returns
    -------
    (3,) float64
    """
    height = (grid.shape[1] - 2) * grid.pitch
    start = points[-1]
    along = np.linalg.norm(points - start, axis=1)
    before = np.flatnonzero(along >= back * height)
    direction = start - (points[before[-1]] if len(before) else points[0])
    norm = np.linalg.norm(direction)
    if norm == 0:
        return start
    direction = direction / norm
    solid = grid.solid
    shape = np.array(grid.shape)
    step = 0.5 * grid.pitch
    tip = start
    for i in range(1, 4 * int(shape.max()) + 1):
        p = start + i * step * direction
        idx = np.floor((p - grid.origin) / grid.pitch).astype(int)
        if np.any(idx < 0) or np.any(idx >= shape) or not solid[tuple(idx)]:
            break
        tip = p
    return tip


#: How far back (fraction of the height) the direction to a foot's tip is
#: taken: the length of a foot, not of a shin.
FOOT_BACK = 0.04

#: Where along the path from the chest to the top of the head the neck's
#: narrowest point is sought (fractions of the path's arc length).
NECK_WINDOW = (0.15, 0.65)


def _narrowest(points: np.ndarray, grid: VoxelGrid, window: tuple) -> int | None:
    """Index of the path point, within ``window`` (fractions of arc length),
    where the solid is narrowest: the smallest distance to the outside, from
    a distance transform of the solid around the path. Among the points
    within a third of a voxel of that smallest distance, the middle one, so
    that a flat profile does not make the choice jump."""
    from scipy import ndimage

    s = _arc(points)
    if s[-1] == 0:
        return None
    sel = np.flatnonzero((s >= window[0] * s[-1]) & (s <= window[1] * s[-1]))
    if len(sel) < 3:
        return None
    idx = np.floor((points - grid.origin) / grid.pitch).astype(int)
    margin = 3 + int(0.06 * (grid.shape[1] - 2))  # past the neck's sides (its radius is ~0.04 x height)
    lo = np.maximum(idx.min(axis=0) - margin, 0)
    hi = np.minimum(idx.max(axis=0) + margin + 1, grid.shape)
    sub = grid.solid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    depth = ndimage.distance_transform_edt(np.pad(sub, 1))[1:-1, 1:-1, 1:-1]
    at = np.clip(idx[sel] - lo, 0, np.array(sub.shape) - 1)
    radius = depth[tuple(at.T)]
    near = np.flatnonzero(radius <= radius.min() + 1 / 3)
    return int(sel[near[0]])


def _smooth(points: np.ndarray, width: int = 2) -> np.ndarray:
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


def _arc(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _at_fraction(points: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at the given fractions of a polyline's arc length."""
    s = _arc(points)
    if s[-1] == 0:
        return np.repeat(points[:1], len(fractions), axis=0)
    t = np.clip(fractions, 0, 1) * s[-1]
    return np.column_stack([np.interp(t, s, points[:, a]) for a in range(3)])


def _rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a to direction b."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-9:  # opposite: turn half way round any axis normal to a
        axis = np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def _chain(rig: Rig, joint: int, stop: int) -> list:
    """Joints from ``stop`` (exclusive) down to ``joint`` (inclusive), in order."""
    out = [joint]
    while rig.parents[out[-1]] != stop:
        p = int(rig.parents[out[-1]])
        if p < 0:
            raise FitError(f"joint {rig.names[joint]!r} does not descend from {rig.names[stop]!r}")
        out.append(p)
    return out[::-1]


def _common_ancestor(rig: Rig, joints) -> int:
    lines = []
    for j in joints:
        line = [j]
        while rig.parents[line[-1]] >= 0:
            line.append(int(rig.parents[line[-1]]))
        lines.append(line[::-1])
    common = -1
    for level in zip(*lines):
        if len(set(level)) != 1:
            break
        common = level[0]
    return common


def place_joints(rig: Rig, graph: SkeletonGraph, grid: VoxelGrid, landmarks: Landmarks) -> Rig:
    """Lay every rig chain along its skeleton path; joints by bone length.

    * Anchors: the rig's root joint goes to the pelvis; the joint where the
      arms and the neck branch off the spine (the common ancestor of the two
      hands and the head, e.g. ``Spine2``) goes to the chest.
    * Chains: spine (root to that branch joint) along the skeleton path pelvis
      to chest; neck and head (branch joint to the head's end site) along the
      path chest to head end, continued to the top of the head
      (:func:`extend_tip`); each arm (upper arm, forearm, hand, longest
      finger's tip) along the path chest to the hand end, from where the
      path turns into the arm, continued to the finger tips; each leg (thigh,
      shin, foot, toe tip) along the path pelvis to the foot end, continued
      to the toes.
      On each, a joint goes where its arc length along the template chain, as
      a fraction of the chain's length, falls along the skeleton path: elbows
      and knees land where the template's bone lengths put them, on the
      limb's medial line. The head joint goes to the neck's narrowest point,
      the neck joint between it and the chest by bone length.
    * Shoulder and hip balls: at the template's offsets from the chest and
      the pelvis (across and up, scaled by the height), at the depth of their
      limb's path; clavicles (and any joint between) follow by the similarity
      of chest-to-shoulder. The torso's depth comes from the limbs (below).
    * Fingers and toes (and any other joint below a hand or foot) follow
      their hand or foot by the similarity (rotation, uniform scale) taking
      the template's hand-to-tip vector to the fitted one.
    * Any other joint (twist bones, a floor root, helpers) keeps its template
      offset from its parent, scaled by the height ratio.
    * Joints end inside the solid: a joint outside it moves to the nearest
      non-empty voxel centre.

    Returns
    -------
    Rig
        Same names, parents, roles; new positions and end sites.
    """
    roles = rig.roles or find_roles(rig)
    n = len(rig)
    tpos = np.vstack([rig.positions, rig.end_sites])  # template points: joints, then end sites
    ends = rig_ends(rig, roles)  # role -> index into tpos
    pelvis, chest = landmarks.index.get("pelvis"), landmarks.index.get("chest")
    if pelvis is None or chest is None:
        raise InputError("place_joints() needs landmarks from correspond_tree() (with pelvis and chest)")
    root = roles.root
    branch = _common_ancestor(rig, [roles.hand_l, roles.hand_r, roles.head])
    if branch < 0:
        raise FitError("the rig's hands and head have no common ancestor")
    gpos = graph.positions
    H_t = float(np.ptp(tpos[np.isfinite(tpos).all(axis=1), 1]))
    H_m = float((grid.shape[1] - 2) * grid.pitch)
    scale = H_m / H_t

    out = np.full((2 * n, 3), np.nan)
    out[root] = gpos[pelvis]

    def limb_path(anchor_point: int, end_point: int, back: float = 0.1) -> np.ndarray:
        """The skeleton path from an anchor to a limb's end, continued to its tip."""
        pts = outward(gpos[tree_path(graph, anchor_point, end_point)])
        return _smooth(np.vstack([pts, extend_tip(pts, grid, back=back)]))

    def lay(points: np.ndarray, template: list) -> None:
        """Joints ``template[1:]`` at their template arc-length fractions
        along ``points``; ``template[0]`` is already placed at points[0]."""
        s = _arc(tpos[template])
        if s[-1] == 0:
            raise FitError(f"the rig chain ending at {rig.names[template[-1] % n]!r} has zero length")
        for j, p in zip(template[1:], _at_fraction(points, s / s[-1])[1:]):
            out[j] = p

    def follow(a: int, b: int, joints) -> None:
        """Place ``joints`` by the similarity taking template a->b to fitted a->b."""
        vt, vf = tpos[b] - tpos[a], out[b] - out[a]
        if np.linalg.norm(vt) == 0 or np.linalg.norm(vf) == 0:
            rot, k = np.eye(3), scale
        else:
            rot, k = _rotation(vt, vf), np.linalg.norm(vf) / np.linalg.norm(vt)
        for j in joints:
            out[j] = out[a] + k * rot @ (tpos[j] - tpos[a])

    # spine: root at the pelvis, the branch joint at the chest
    if branch != root:
        lay(_smooth(outward(gpos[tree_path(graph, pelvis, chest)])), [root] + _chain(rig, branch, root))
    out[branch] = gpos[chest]
    # neck and head, up to the top of the head; the head joint (the top of
    # the neck) at the neck's narrowest point, which is where it is on bodies
    # of any proportions (a toon's big head moves it far from the template's)
    pts = limb_path(chest, landmarks.index["head"])
    head_chain = _chain(rig, roles.head, branch)
    neck = _narrowest(pts, grid, NECK_WINDOW)
    if neck is not None:
        lay(pts[: neck + 1], [branch] + head_chain)
        lay(pts[neck:], [roles.head, ends["head"]])
    else:
        lay(pts, [branch] + head_chain + [ends["head"]])
    arm_depth, knee_depth, hips = [], [], []
    for side in ("l", "r"):
        # arms: laid from the point where the path from the chest turns into
        # the arm (its point farthest from the chord, in any arm pose)
        hand = getattr(roles, f"hand_{side}")
        pts = limb_path(chest, landmarks.index[f"hand_{side}"])
        chain = _chain(rig, hand, branch)
        if len(chain) >= 3:
            # the shoulder is in the path's first half; the hand's own bend
            # (fingers pointing forward or down) must not pull the chord
            s = _arc(pts)
            half = max(2, int(np.searchsorted(s, 0.6 * s[-1])))
            chord = pts[half] - pts[0]
            off = pts[:half] - pts[0]
            dist = np.linalg.norm(off - np.outer(off @ chord / max(chord @ chord, 1e-12), chord), axis=1)
            corner = int(np.argmax(dist))
            upper = chain[-3]
            out[upper] = pts[corner]
            lay(pts[corner:], [upper] + chain[-2:] + [ends[f"hand_{side}"]])
            # the corner lies out where the arm's line meets the shoulder's
            # curve; the ball joint is at the template's offset from the
            # branch joint across and up, at the arm's own depth
            ball = out[branch] + scale * (tpos[upper] - tpos[branch])
            out[upper, :2] = ball[:2]
            arm_depth.append(pts[corner, 2] - scale * tpos[upper, 2])
        else:
            lay(pts, [branch] + chain + [ends[f"hand_{side}"]])
        # legs: the hip ball at the template's offset from the root, then the
        # knee and ankle along the leg's path from there
        foot = getattr(roles, f"foot_{side}")
        # the foot's skeleton turns forward at the ankle: aim its tip by the foot alone
        pts = limb_path(pelvis, landmarks.index[f"foot_{side}"], back=FOOT_BACK)
        chain = _chain(rig, foot, root)
        if len(chain) >= 3:
            upper = chain[-3]
            out[upper] = out[root] + scale * (tpos[upper] - tpos[root])
            near = int(np.argmin(np.linalg.norm(pts[: max(2, len(pts) // 2)] - out[upper], axis=1)))
            lay(np.vstack([out[upper], pts[near + 1:]]), [upper] + chain[-2:] + [ends[f"foot_{side}"]])
            knee_depth.append(out[chain[-2], 2] - scale * tpos[chain[-2], 2])
            hips.append(upper)
        else:
            lay(pts, [root] + chain + [ends[f"foot_{side}"]])

    # Depth (Z) of the torso: its skeleton runs mid-way between belly and
    # back, which varies from body to body, while a rig's spine sits near the
    # back. The limbs' skeletons are on their joints' axes, so the torso takes
    # its depth from them, by the template's offsets: the chest from the
    # shoulders, the pelvis (and hip balls) from the knees; the spine between
    # goes linearly from one to the other.
    spine = _chain(rig, branch, root) if branch != root else []
    if arm_depth and knee_depth:
        z_chest = float(np.mean(arm_depth)) + scale * tpos[branch, 2]
        z_pelvis = float(np.mean(knee_depth)) + scale * tpos[root, 2]
        shift_chest, shift_pelvis = z_chest - out[branch, 2], z_pelvis - out[root, 2]
        torso = [root] + spine
        s = _arc(tpos[torso])
        for j, f in zip(torso, s / max(s[-1], 1e-12)):
            out[j, 2] += (1 - f) * shift_pelvis + f * shift_chest
        for j in hips:
            out[j, 2] += shift_pelvis
    for side in ("l", "r"):
        chain = _chain(rig, getattr(roles, f"hand_{side}"), branch)
        if len(chain) >= 3:
            follow(branch, chain[-3], chain[:-3])  # clavicles keep the template's shape
        chain = _chain(rig, getattr(roles, f"foot_{side}"), root)
        if len(chain) >= 3:
            follow(root, chain[-3], chain[:-3])

    # below each hand and foot (fingers, toes) and above the neck: follow by a similarity
    for role in ("hand_l", "hand_r", "foot_l", "foot_r", "head"):
        joint = getattr(roles, role)
        sub = _subtree(rig, joint)
        todo = [i for i in np.concatenate([sub, sub + n]) if np.isnan(out[i]).any() and np.isfinite(tpos[i]).all()]
        follow(joint, ends[role], todo)

    # everything else keeps its offset from its parent, scaled
    for i in range(n):
        if np.isnan(out[i]).any():
            p = rig.parents[i]
            out[i] = out[p] + scale * (tpos[i] - tpos[p])
    for i in range(n, 2 * n):
        if np.isnan(out[i]).any() and np.isfinite(tpos[i]).all():
            out[i] = out[i - n] + scale * (tpos[i] - tpos[i - n])

    positions = _inside(out[:n], grid)
    end_sites = out[n:] + (positions - out[:n])
    return rig.replace(positions=positions, end_sites=end_sites, roles=roles)


def _inside(points: np.ndarray, grid: VoxelGrid, *, reach: int = 12) -> np.ndarray:
    """Move points outside the solid to the nearest non-empty voxel centre
    (searched within ``reach`` voxels; farther, the point stays)."""
    idx = np.floor((points - grid.origin) / grid.pitch).astype(int)
    shape = np.array(grid.shape)
    valid = np.all((idx >= 0) & (idx < shape), axis=1)
    inside = np.zeros(len(points), bool)
    inside[valid] = grid.solid[tuple(idx[valid].T)]
    out = points.copy()
    for i in np.flatnonzero(~inside):
        lo = np.clip(idx[i] - reach, 0, shape)
        hi = np.clip(idx[i] + reach + 1, 0, shape)
        near = np.argwhere(grid.solid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]])
        if len(near):
            centres = grid.origin + (near + lo + 0.5) * grid.pitch
            out[i] = centres[np.argmin(np.linalg.norm(centres - points[i], axis=1))]
    return out
