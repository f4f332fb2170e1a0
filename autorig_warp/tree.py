"""Correspondence by the skeleton tree: feet, head, hands, pelvis and chest.

The paper's §4.4 reads the end points' octants of the skeleton's bounding
box, which fails when the arms do not lie in the upper octants (an A-pose)
or a foot has two end points (§6, the alien). Its future work (§7) asks for
a correspondence that does not depend on the pose; this one reads the
skeleton tree's structure instead (:func:`correspond_tree`).

It also names two points of the tree that §4.3's merged junctions stand
for: the *pelvis*, where the paths from the two feet to the head meet, and
the *chest*, where the paths from the two hands to the head meet (on a tree,
the median of three leaves is the one point on all three of their paths).

Every measure here is taken in voxel units on the skeleton's integer points
(see :mod:`autorig_warp.paths`), so it does not depend on the mesh's
position or unit.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

from .correspond import octant_of
from .errors import FitError, InputError
from .paths import height_voxels
from .types import Landmarks, SkeletonGraph, VoxelGrid

__all__ = ["correspond_tree", "tree_path", "tree_parents", "FLOOR_BAND", "FOOT_SPAN", "MIN_STANDING", "MAX_LEAN_DEG"]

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
#: A shape filling less of its bounding box than this has limbs apart from
#: its body (the anny bodies: 7-17 %; a ball 52 %, a cylinder 79 %); with
#: too few end points, the refusal then suggests a higher resolution.
LIMBED_FILL = 0.3
#: Grids fewer voxels tall than this are coarse for a human's limbs (the
#: paper's range starts at 100).
COARSE = 100


def tree_parents(graph: SkeletonGraph, root: int) -> np.ndarray:
    """Predecessor of every point on the tree walked from ``root``."""
    n = len(graph.points)
    e = graph.edges
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    _, pred = breadth_first_order(adj, root, directed=False, return_predecessors=True)
    return pred


def tree_path(graph: SkeletonGraph, a: int, b: int, *, parents=None) -> np.ndarray:
    """(k,) int64: the points on the tree path from point ``a`` to point ``b``."""
    pred = tree_parents(graph, a) if parents is None else parents
    path = [b]
    while path[-1] != a:
        nxt = pred[path[-1]]
        if nxt < 0:
            raise FitError("the skeleton graph is not connected between two landmarks")
        path.append(int(nxt))
    return np.array(path[::-1], dtype=np.int64)


def _median(graph: SkeletonGraph, a: int, b: int, c: int) -> int:
    """The point on all three tree paths between leaves a, b and c."""
    pa = tree_parents(graph, a)
    on_ab = set(tree_path(graph, a, b, parents=pa).tolist())
    on_ac = tree_path(graph, a, c, parents=pa)
    # walking from a toward c, the last point still on a-b is where the paths part
    inside = [p for p in on_ac.tolist() if p in on_ab]
    return int(inside[-1])


def _feet(graph: SkeletonGraph, pos: np.ndarray, points: np.ndarray, below: float) -> list:
    """Group floor end points into feet: two belong to one foot when the tree
    path between them stays below ``below`` (they part in the foot, not at
    the pelvis); a heel and a toe tip are one foot, two feet side by side are
    not, however close they stand."""
    groups = []
    for i, p in enumerate(points.tolist()):
        parents = tree_parents(graph, p)
        same = [g for g in groups
                if pos[tree_path(graph, p, int(points[g[0]]), parents=parents), 1].max() < below]
        groups = [g for g in groups if g not in same] + [sorted([i] + [j for g in same for j in g])]
    return groups


def _why_few_ends(grid: VoxelGrid) -> str:
    """The likely cause of too few end points, for the refusal's message.

    A ball, a box or a cylinder fills most of its bounding box (pi/6, 1 and
    pi/4 of it); a figure with arms and legs apart from its body fills far
    less (the anny bodies 7-11 % at R = 150, 11-17 % at R = 40, T and A
    poses). Such a figure with too few end points in a grid under
    :data:`COARSE` voxels tall lost limbs to the grid: at R = 40 an arm is
    two or three voxels thick, and thinning or the graph's spur pruning
    takes it (every dev body fits at R = 70; at R = 60 two do not)."""
    solid = grid.solid
    if not solid.any():
        return "(the grid has no solid voxels)"
    lo = np.array([np.flatnonzero(solid.any(axis=tuple(k for k in range(3) if k != a)))[[0, -1]] for a in range(3)])
    box = float(np.prod(lo[:, 1] - lo[:, 0] + 1))
    fill = float(solid.sum()) / box
    tall = int(round(height_voxels(grid)))
    if fill < LIMBED_FILL and tall < COARSE:
        return (f"(the shape fills {fill * 100:.0f} % of its box, like a figure with limbs apart, so its limbs were "
                f"likely lost in a grid too coarse for them, {tall} voxels tall: try a higher "
                "resolution, 100-200, with --resolution / resolution=)")
    return f"(the shape fills {fill * 100:.0f} % of its box; a ball, a box or a cylinder has fewer)"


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
        raise FitError(f"not a humanoid: the skeleton has {len(ends)} end points, and a head, two hands and two "
                       f"feet need 5 {_why_few_ends(grid)}")
    # voxel units on the integer lattice: exact, whatever the mesh's position and unit
    pos = graph.points + 0.5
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
    feet = _feet(graph, pos, ends[low], box[0, 1] + FOOT_SPAN * height)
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
    norm = np.linalg.norm(d, axis=1)
    up = np.divide(d[:, 1], norm, out=np.full(len(d), -1.0), where=norm > 0)
    head = int(rest[np.argmax(up)])
    pelvis = _median(graph, int(ends[foot_l]), int(ends[foot_r]), int(ends[head]))
    v = e[head] - pos[pelvis]
    norm = float(np.linalg.norm(v))
    lean = np.degrees(np.arccos(np.clip(v[1] / norm, -1, 1))) if norm > 0 else 90.0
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
    world = graph.positions
    labels = octant_of(e, box)
    return Landmarks(
        root=world[pelvis],
        **{r: world[index[r]] for r in roles},
        index=index,
        octant={r: labels[k] for r, k in roles.items()},
        box=graph.origin + box * graph.pitch,
        pelvis=world[pelvis],
        chest=world[chest],
    )
