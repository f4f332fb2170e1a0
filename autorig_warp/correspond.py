"""§4.4 Point correspondence: skeleton end points to head, hands and feet.

The skeleton's axis-aligned bounding box is split at its centre into eight
octants. The paper names the upper four Q1-1..Q1-4 and the lower four
Q2-1..Q2-4; its hand rules (left hand in Q1-1 and Q1-4, right hand in Q1-2 and
Q1-3) put octants 1 and 4 on the +X side and 2 and 3 on the -X side, which is
the counter-clockwise quadrant order in the X-Z plane: 1 = (+X, +Z),
2 = (-X, +Z), 3 = (-X, -Z), 4 = (+X, -Z). Its feet rules name only the back
octants (Q2-3, Q2-4); a standing body's feet can reach into the front ones
(toes), so here a foot is sought in both lower octants of its side. +X is the
character's left.
"""

from __future__ import annotations

import numpy as np

from .errors import FitError, InputError
from .types import Landmarks, SkeletonGraph, VoxelGrid

__all__ = ["correspond", "octant_of", "gravity_centre"]


def octant_of(points: np.ndarray, box: np.ndarray) -> list:
    """The paper's octant label ("Q1-1" ... "Q2-4") of each point.

    Parameters
    ----------
    points : (n, 3) float
    box : (2, 3) float
        Min and max corner of the bounding box.

    Returns
    -------
    list of str, length n
    """
    centre = box.mean(axis=0)
    labels = []
    for x, y, z in np.asarray(points, np.float64):
        upper = "1" if y >= centre[1] else "2"
        if x >= centre[0]:
            quad = "1" if z >= centre[2] else "4"
        else:
            quad = "2" if z >= centre[2] else "3"
        labels.append(f"Q{upper}-{quad}")
    return labels


def gravity_centre(grid: VoxelGrid) -> np.ndarray:
    """(3,) float64: mean of the filled voxel centres (the rig's root, §4.2).

    Falls back to every non-empty voxel when nothing is filled (a mesh thinner
    than a voxel everywhere)."""
    mask = grid.filled if grid.filled.any() else grid.solid
    idx = np.argwhere(mask)
    if len(idx) == 0:
        raise FitError("the voxel grid is empty: no root can be placed")
    return grid.origin + (idx.mean(axis=0) + 0.5) * grid.pitch


def correspond(graph: SkeletonGraph, grid: VoxelGrid, *, foot_level: float = 0.25) -> Landmarks:
    """Match the skeleton's end points to head, hands and feet (§4.4).

    1. Orientation: a standing figure has more end points in the upper half of
       the bounding box (head and hands) than in the lower half (feet);
       otherwise the figure is refused as upside down or lying (unless the
       lower end points all lie at foot level: then the feet are ambiguous,
       and step 4 says so).
    2. Head: the end point with the largest Y in the upper half.
    3. Right hand: the end point with the smallest X in the upper -X octants
       (Q1-2, Q1-3); left hand: the largest X in the upper +X octants (Q1-1,
       Q1-4). The head is not a candidate.
    4. Feet: the end point with the smallest Y in the lower octants of each
       side (left: +X).
    5. Root: the gravity centre of the filled voxels.

    Parameters
    ----------
    graph : SkeletonGraph
    grid : VoxelGrid
        The grid the skeleton came from (for the gravity centre).
    foot_level : float
        Two end points on one side below this fraction of the box height make
        the foot ambiguous (the paper's alien, §6): refused rather than guessed.

    Returns
    -------
    Landmarks

    Raises
    ------
    FitError
        Fewer than five end points, a figure that is not upright, or a
        landmark that cannot be found or is ambiguous; the message names it.
    """
    if not isinstance(graph, SkeletonGraph):
        raise InputError(f"correspond() needs a SkeletonGraph, got {type(graph).__name__}")
    ends = graph.ends
    few = (
        f"the skeleton has {len(ends)} end points; head, two hands and two feet need at least 5 "
        "(is this a standing human-like figure, and is the resolution high enough?)"
    )
    if len(ends) < 3:
        raise FitError(few)
    pos = graph.positions
    box = np.stack([pos.min(axis=0), pos.max(axis=0)])
    centre = box.mean(axis=0)
    e = pos[ends]
    upper = e[:, 1] >= centre[1]
    floor = box[0, 1] + foot_level * (box[1, 1] - box[0, 1])
    # extra end points at the feet (toes, heels) still make an upright figure:
    # let the foot check below name the real problem
    at_feet = e[~upper, 1] <= floor
    upright = upper.sum() > (~upper).sum() or (upper.sum() >= 3 and at_feet.all())
    if not upright:
        raise FitError(
            (few + "; " if len(ends) < 5 else "")
            + f"{upper.sum()} end points in the upper half of the skeleton and {(~upper).sum()} in the lower: "
            "the figure does not stand upright (give its up axis with --up / up=)"
        )
    labels = octant_of(e, box)
    index, octant, missing = {}, {}, []

    def take(role, k):
        index[role] = int(ends[k])
        octant[role] = labels[k]

    up = np.flatnonzero(upper)
    head = up[np.argmax(e[up, 1])]
    take("head", head)
    rest = up[up != head]
    for role, side, pick, octs in (
        ("hand_l", e[rest, 0] >= centre[0], np.argmax, "left hand in the upper +X octants (Q1-1, Q1-4)"),
        ("hand_r", e[rest, 0] < centre[0], np.argmin, "right hand in the upper -X octants (Q1-2, Q1-3)"),
    ):
        cand = rest[side]
        if len(cand) == 0:
            missing.append(f"no end point for the {octs}")
        else:
            take(role, cand[pick(e[cand, 0])])

    low = np.flatnonzero(~upper)
    for role, side, octs in (("foot_l", e[low, 0] >= centre[0], "Q2-1, Q2-4"), ("foot_r", e[low, 0] < centre[0], "Q2-2, Q2-3")):
        cand = low[side]
        which = "left" if role == "foot_l" else "right"
        if len(cand) == 0:
            missing.append(f"no end point for the {which} foot in the lower octants ({octs})")
            continue
        at_floor = cand[e[cand, 1] <= floor]
        if len(at_floor) > 1:
            missing.append(
                f"{len(at_floor)} end points at the {which} foot (octants {octs}); "
                "one is expected (the method of the paper cannot tell which is the foot)"
            )
            continue
        take(role, cand[np.argmin(e[cand, 1])])
    if missing:
        raise FitError((few + ": " if len(ends) < 5 else "") + "; ".join(missing))

    return Landmarks(
        root=gravity_centre(grid),
        head=pos[index["head"]],
        hand_l=pos[index["hand_l"]],
        hand_r=pos[index["hand_r"]],
        foot_l=pos[index["foot_l"]],
        foot_r=pos[index["foot_r"]],
        index=index,
        octant=octant,
        box=box,
    )

