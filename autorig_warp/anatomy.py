"""Where the shape itself says a joint goes (issue 15).

The articulated placement (:mod:`autorig_warp.place`) lays each chain along
its skeleton path by the template's bone lengths, a human prior. These
readings of the solid correct it where the body speaks, and are silent
(return None or the input) where it does not:

* :func:`toe_tip`: the toes end at the front of the footprint, on its axis;
* :func:`neck_base`: the first neck joint where the neck meets the shoulders;
* :func:`centre_across`: torso, neck and head joints in the middle of their
  cross-section;
* :func:`articulation` (:func:`thickness`, :func:`bend`): a knee or elbow
  where the limb bends sharply or narrows between rigid parts;
* :func:`ankle`: the ankle where the lower leg's cross-section grows into
  the foot.

Everything is in grid coordinates (voxel units, +Y up, facing +Z), with the
body's ``height`` in voxels, so nothing depends on the mesh's unit or
position. The constants were measured on the tuned dev bodies dev00-dev04
(dev05-dev09 held out) and checked on the artist characters.
"""

from __future__ import annotations

import numpy as np

from .paths import arc

__all__ = ["toe_tip", "neck_base", "centre_across", "articulation", "thickness", "bend", "ankle", "section_area",
           "TOE_FRONT", "FOOTPRINT", "NECK_BASE_WIDTH", "ART_WINDOW", "ART_SIDE", "ART_DIP", "ART_BEND_DEG",
           "ANKLE_GROWTH", "ANKLE_SEARCH", "ANKLE_RANGE", "ANKLE_CROP"]

#: The front part of a footprint whose centre the toes aim at (fraction of
#: the height back from the footprint's front end: the toes and the ball of
#: the foot).
TOE_FRONT = 0.04
#: The footprint is the solid up to this fraction of the height above the
#: floor: the ankle's height (Drillis and Contini 1966: 0.039 H).
FOOTPRINT = 0.039
#: The base of the neck: the cross-section there is at most this many times
#: as wide as at the neck's narrowest point (the shoulders below are 3-4
#: times as wide; measured on the tuned bodies dev00-dev04).
NECK_BASE_WIDTH = 1.6
#: Articulations from the shape (:func:`articulation`): the window about
#: the template's fraction of the chain, the reach on either side (both
#: fractions of the chain's arc length) and the narrowing that speaks.
ART_WINDOW, ART_SIDE, ART_DIP = 0.12, 0.15, 0.5
#: A limb's path bending by this much (degrees) at a point shows its
#: articulation there. Straight legs bend their skeleton path by 8-18 deg
#: within the window on the anny bodies (18-31 deg on the artist
#: characters, near the hip); a knee bent 90 deg by 90 deg.
ART_BEND_DEG = 45.0
#: The ankle (:func:`ankle`) is where the lower leg's horizontal
#: cross-section has grown to this many times its least area above the
#: foot: on the tuned bodies (dev00-dev04, CesiumMan, MaleBaseMesh,
#: RiggedFigure) 1.5 put it 0.2 % of the height above the rigs' ankles on
#: average (1.35: 0.2 % below).
ANKLE_GROWTH = 1.5
#: Heights (fractions of the body's height above the floor) between which
#: the lower leg's least cross-section is sought: above the footprint
#: (:data:`FOOTPRINT`), below the calf.
ANKLE_SEARCH = (0.039, 0.12)
#: An ankle found outside these heights (fractions of the height) is not
#: one (a boot, a robot's leg as wide as its foot): the prior stays. The
#: rigs put it at 4.2-6.6 %.
ANKLE_RANGE = (0.015, 0.09)
#: The slices :func:`ankle` reads reach this far across (fraction of the
#: height) past the leg's path.
ANKLE_CROP = 0.1


def neck_base(solid: np.ndarray, neck: np.ndarray) -> int | None:
    """Index of the point of ``neck`` (the path from the chest up to the
    neck's narrowest point, grid coordinates) where the neck meets the
    shoulders: the first, going up, where the horizontal cross-section
    through it (the piece of the solid's slice it lies in) is at most
    :data:`NECK_BASE_WIDTH` times as wide across (X) as at the narrowest
    point. The base of the neck is where a rig's first neck joint sits (C7);
    laid by arc length between chest and head instead, it was up to 2.5 %
    of the height off on the anny bodies. None when a point lies outside the
    solid."""
    from scipy import ndimage

    widths = []
    for p in np.floor(neck).astype(int):
        i, y, k = np.clip(p, 0, np.array(solid.shape) - 1)
        lab, _ = ndimage.label(solid[:, y, :])
        if lab[i, k] == 0:
            return None
        across = np.flatnonzero((lab == lab[i, k]).any(axis=1))
        widths.append(across[-1] - across[0] + 1)
    below = np.flatnonzero(np.asarray(widths) <= NECK_BASE_WIDTH * widths[-1])
    return int(below[0]) if len(below) else None



def thickness(solid: np.ndarray, height: float, pts: np.ndarray) -> np.ndarray:
    """(k,) distance (voxels) from each path point to the outside of the
    solid: the limb's thickness profile along its path. The chessboard
    distance (a chamfer transform, about 20x cheaper than the Euclidean one
    here): :func:`articulation` compares the profile with itself, which the
    metric does not change much."""
    from scipy import ndimage

    idx = np.floor(pts).astype(int)
    margin = 3 + int(0.06 * height)  # beyond a thigh's radius
    lo = np.maximum(idx.min(axis=0) - margin, 0)
    hi = np.minimum(idx.max(axis=0) + margin + 1, solid.shape)
    sub = solid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    depth = ndimage.distance_transform_cdt(np.pad(sub, 1), metric="chessboard")[1:-1, 1:-1, 1:-1]
    return depth[tuple(np.clip(idx - lo, 0, np.array(sub.shape) - 1).T)].astype(np.float64)



def articulation(solid: np.ndarray, height: float, path: np.ndarray, fraction: float) -> int | None:
    """Index of ``path`` (a limb's chain path, grid coordinates) where the
    shape itself shows the articulation the template puts at ``fraction`` of
    the chain's arc length (a knee, an elbow), or None where it is silent.

    The template's bone lengths are a human prior; a toon's or a robot's
    limbs break it. The shape speaks in two ways, within :data:`ART_WINDOW`
    of ``fraction``:

    * the limb narrows sharply where two parts meet (a gap between rigid
      parts, a modelled joint): the thickness profile (:func:`thickness`)
      has a least value at most :data:`ART_DIP` of the thickest on either
      side within :data:`ART_SIDE`. A human knee or elbow narrows the limb
      far less (0.75-0.85 of its sides on the anny bodies);
    * the limb is bent there (:func:`bend`).
    """
    from scipy import ndimage

    s = arc(path)
    if s[-1] == 0 or len(path) < 5:
        return None
    window = np.flatnonzero(np.abs(s / s[-1] - fraction) <= ART_WINDOW)
    if len(window) < 3:
        return None
    # the profile is only needed about the window
    near = np.flatnonzero(np.abs(s / s[-1] - fraction) <= ART_WINDOW + ART_SIDE)
    r = np.full(len(path), np.nan)
    r[near] = ndimage.uniform_filter1d(thickness(solid, height, path[near]), 3, mode="nearest")
    i = int(window[np.nanargmin(r[window])])
    left = np.nanmax(r[(s >= s[i] - ART_SIDE * s[-1]) & (s <= s[i])])
    right = np.nanmax(r[(s >= s[i]) & (s <= s[i] + ART_SIDE * s[-1])])
    if 0 < i < len(path) - 1 and r[i] <= ART_DIP * min(left, right):
        return i
    return bend(path, s, window)


def bend(path: np.ndarray, s: np.ndarray, window: np.ndarray) -> int | None:
    """Index in ``window`` where the path bends the most (the angle between
    the chords to the points :data:`ART_SIDE` of the arc before and after),
    when it bends by :data:`ART_BEND_DEG` or more; else None."""
    best, at = 0.0, None
    for i in window:
        a = path[int(np.searchsorted(s, s[i] - ART_SIDE * s[-1]))]
        b = path[min(int(np.searchsorted(s, s[i] + ART_SIDE * s[-1])), len(path) - 1)]
        u, v = path[i] - a, b - path[i]
        nu, nv = np.linalg.norm(u), np.linalg.norm(v)
        if nu == 0 or nv == 0:
            continue
        angle = float(np.degrees(np.arccos(np.clip(u @ v / (nu * nv), -1, 1))))
        if angle > best:
            best, at = angle, int(i)
    return at if best >= ART_BEND_DEG else None



def toe_tip(solid: np.ndarray, height: float, pts: np.ndarray) -> np.ndarray:
    """Where the toes end, from the footprint, not from the skeleton.

    The foot's skeleton ends in the longest toe (the big toe, on the inner
    side), and marching on from it often leaves the solid through the sole,
    short of the toes: aimed by it, the toes turn inward (about 1.5 % of the
    height on the anny bodies) and fall short (up to 3 %, which also lifts
    the ankle and the knee laid by arc length). The footprint (the solid
    below :data:`FOOTPRINT` of the height, the piece under the foot's path)
    is symmetric about the foot's long axis: the toes end at its front end
    along that axis, at the centre of its front part (:data:`TOE_FRONT`),
    at the height the path's tip has. Returns the path with that tip (the
    path unchanged when the footprint cannot be read)."""
    from scipy import ndimage

    tip = pts[-1]
    floor = int(np.flatnonzero(solid.any(axis=(0, 2)))[0])
    top = floor + int(np.ceil(FOOTPRINT * height))
    slab = solid[:, floor:top + 1, :].any(axis=1)  # the footprints seen from above, (X, Z)
    lab, _ = ndimage.label(slab)
    low = pts[pts[:, 1] <= top + 1]
    if len(low) == 0:
        return pts
    i, k = np.clip(np.floor(low[:, [0, 2]]).astype(int), 0, np.array(slab.shape) - 1).T
    ids = lab[i, k][lab[i, k] > 0]
    if len(ids) == 0:
        return pts
    xz = np.argwhere(lab == np.bincount(ids).argmax()) + 0.5
    if len(xz) < 8:
        return pts
    centre = xz.mean(axis=0)
    axis = np.linalg.svd(xz - centre, full_matrices=False)[2][0]
    if axis @ (tip[[0, 2]] - low[0, [0, 2]]) < 0:  # pointing from the heel to the toes
        axis = -axis
    along = (xz - centre) @ axis
    front = xz[along >= along.max() - TOE_FRONT * height].mean(axis=0)
    out = pts.copy()
    out[-1, [0, 2]] = front + (along.max() - (front - centre) @ axis) * axis
    return out



def centre_across(solid: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Neck and head joints to the middle of the neck across (X).

    The skeleton of a neck can lean to one side of it (thinning peels the
    neck's voxels in a fixed order, and the head's shape above pulls the
    branch), which put the head joint up to 2.4 % of the height off the
    mid-line on the anny bodies. A rig's neck and head joints sit in the
    middle of the neck: each takes the X of the centroid of the neck's
    cross-section (the horizontal slice of the solid at its height, the
    piece it lies in)."""
    from scipy import ndimage

    out = np.array(points, np.float64)
    for j, point in enumerate(out):
        i, y, k = np.floor(point).astype(int)
        if not (0 <= y < solid.shape[1]) or not solid[np.clip(i, 0, solid.shape[0] - 1), y,
                                                               np.clip(k, 0, solid.shape[2] - 1)]:
            continue
        lab, _ = ndimage.label(solid[:, y, :])
        piece = np.argwhere(lab == lab[i, k])
        out[j, 0] = float(piece[:, 0].mean()) + 0.5
    return out


def section_area(solid: np.ndarray, point) -> int:
    """Voxels in the piece of the horizontal slice of ``solid`` through
    ``point`` (grid coordinates) that holds the point; 0 when it is outside."""
    from scipy import ndimage

    i, y, k = np.floor(np.asarray(point, np.float64)).astype(int)
    if not (0 <= y < solid.shape[1] and 0 <= i < solid.shape[0] and 0 <= k < solid.shape[2]) or not solid[i, y, k]:
        return 0
    lab, _ = ndimage.label(solid[:, y, :])
    return int(np.count_nonzero(lab == lab[i, k]))


def ankle(solid: np.ndarray, height: float, path: np.ndarray) -> tuple | None:
    """Where the ankle is on a leg's path (hip to toes, grid coordinates),
    from the shape; None where the shape is silent.

    Laid by the template's bone lengths along the path to the toes, the
    ankle follows the foot's length: a toon's long feet pulled it onto the
    foot (KayKitMannequin 7.4 % of the height off), a short one lifted it.
    The shape says where the foot starts: going down the leg, the
    horizontal cross-section of the leg (the piece of the slice the path
    passes through) is least just above the foot and then grows into it.
    The ankle is where it has grown to :data:`ANKLE_GROWTH` times that
    least area (the least sought between the heights :data:`ANKLE_SEARCH`;
    the height interpolated between two slices), on the path's descending
    part. Silent when that height falls outside :data:`ANKLE_RANGE` or the
    path does not come down there.

    Returns
    -------
    (int, (3,) float64) or None
        ``j``, the first path point below the ankle, and the ankle (on the
        path between points ``j - 1`` and ``j``).
    """
    if len(path) < 3:
        return None
    low = int(np.argmin(path[:, 1]))
    down = path[: low + 1]
    # the slices about the leg only (labelling whole slices cost 2 ms a fit):
    # a lower leg or a foot is far narrower across than this
    x0 = max(int(np.floor(down[:, 0].min() - ANKLE_CROP * height)), 0)
    sub = solid[x0:int(np.ceil(down[:, 0].max() + ANKLE_CROP * height)) + 1]
    rows = np.flatnonzero(sub.any(axis=(0, 2)))
    if len(rows) == 0:
        return None
    floor = int(rows[0])  # the floor this foot stands on

    def first_below(y: float) -> int | None:
        j = np.flatnonzero(down[:, 1] <= y)
        return int(j[0]) if len(j) and j[0] > 0 else None

    lo, hi = (floor + int(np.ceil(f * height)) for f in ANKLE_SEARCH)
    areas = {}
    for y in range(floor, hi + 1):
        j = first_below(y + 0.5)
        if j is not None:
            areas[y] = section_area(sub, [down[j, 0] - x0, y + 0.5, down[j, 2]])
    above = [y for y in range(lo, hi + 1) if areas.get(y, 0) > 0]
    if not above:
        return None
    least = min(above, key=lambda y: (areas[y], -y))  # the lowest of equal least areas
    grown = ANKLE_GROWTH * areas[least]
    at, prev = None, (least, areas[least])
    for y in range(least - 1, floor - 1, -1):
        if y not in areas:
            continue
        if areas[y] >= grown:  # between this slice's centre and the last one's, by the area
            at = y + 0.5 + (areas[y] - grown) / (areas[y] - prev[1]) * (prev[0] - y)
            break
        prev = (y, areas[y])
    if at is None or not ANKLE_RANGE[0] <= (at - floor) / height <= ANKLE_RANGE[1]:
        return None
    j = first_below(at)
    if j is None:
        return None
    a, b = down[j - 1], down[j]
    t = (a[1] - at) / (a[1] - b[1]) if a[1] != b[1] else 0.0
    return j, a + t * (b - a)
