"""The pelvis from the shape: the crotch, the thighs and the widest hips (issue 15).

The articulated placement (:mod:`autorig_warp.place`) ties the template's
pelvis to the skeleton's junction of the legs and the torso. The medial
axis branches higher above the crotch the wider the pelvis is, so on a
toon's or a robot's box pelvis the junction, and with it the hip balls and
the root, sat 2-6 % of the height above where the artists put them, and the
hip balls, at the template's offset across, missed a robot's wide-set legs
by 7.6 %. The horizontal slices of the solid say more:

* the *crotch*: coming down from the junction, the lowest slice where the
  two legs' paths are still in one piece (the slice below it has them
  apart);
* the *thighs*: each leg's piece just below the crotch (:data:`THIGH_BELOW`);
  its centre is across where every rig, the anny bodies' and the artists',
  puts its hip ball (within 0.5 % of the height on all of them);
* the *widest* slice: where the pelvis between the thighs' outer sides has
  the largest cross-section, within :data:`WIDEST_REACH` above the crotch.
  The hip balls lie 0.2-1.9 % of the height above it on the tuned anny
  bodies (dev00-dev04) and 0-2.2 % below it on the tuned artist characters
  (CesiumMan, MaleBaseMesh, RiggedFigure).

Everything is in grid coordinates (voxel units, +Y up, facing +Z), with the
body's ``height`` in voxels (:mod:`autorig_warp.paths`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["PelvisShape", "pelvis_shape", "THIGH_BELOW", "WIDEST_REACH", "WIDEST_MARGIN", "HIP_ABOVE_WIDEST", "CROP"]

#: The thighs are read this far (fraction of the height) below the crotch.
THIGH_BELOW = 0.03
#: The widest slice is sought up to this far (fraction of the height) above
#: the crotch (the hip balls are 0-7 % above it on every rig measured).
WIDEST_REACH = 0.15
#: The pelvis's cross-section counts the solid out to this far (fraction of
#: the height) past the thighs' outer sides: the hips bulge out a little,
#: and the arms hanging beside them must not count.
WIDEST_MARGIN = 0.02
#: The hip balls lie at most this far (fraction of the height) above the
#: widest slice: the mean over the tuned anny bodies dev00-dev04 (1.5 %).
#: Above it, a wide pelvis's junction put them on the artist characters.
HIP_ABOVE_WIDEST = 0.015
#: The slices read reach this far across (fraction of the height) past the
#: legs' paths: past the hips' sides (the pelvis is 0.1-0.2 of the height
#: wide on every body measured).
CROP = 0.2


class PelvisShape(NamedTuple):
    """What the slices say about the pelvis (grid coordinates).

    Attributes
    ----------
    crotch : int
        The lowest slice (Y index) where both legs' paths are in one piece.
    thigh_l, thigh_r : (2,) float64
        Centre (X, Z) of each thigh's piece :data:`THIGH_BELOW` below the crotch.
    widest : float
        Height (Y, at a slice's centre) of the pelvis's largest cross-section.
    """

    crotch: int
    thigh_l: np.ndarray
    thigh_r: np.ndarray
    widest: float


def _row(path: np.ndarray, y: int) -> np.ndarray | None:
    """The first point of ``path`` in slice ``y``, as voxel indices."""
    j = np.flatnonzero(np.floor(path[:, 1]).astype(int) == y)
    return None if len(j) == 0 else np.floor(path[j[0]]).astype(int)


def _label(solid: np.ndarray, y: int) -> np.ndarray:
    from scipy import ndimage

    return ndimage.label(solid[:, y, :])[0]


def pelvis_shape(solid: np.ndarray, height: float, leg_l: np.ndarray, leg_r: np.ndarray) -> PelvisShape | None:
    """Read the crotch, the thighs and the widest slice (module notes).

    Parameters
    ----------
    solid : (X, Y, Z) bool
    height : float
        The body's height in voxels.
    leg_l, leg_r : (k, 3) float
        The skeleton paths from the pelvis junction down each leg (grid
        coordinates).

    Returns
    -------
    PelvisShape or None
        None when the slices do not show two legs parting below the
        junction (legs fused to the floor, a path leaving the solid).
    """
    # the slices between the legs and a hip's width past them only (labelling
    # whole slices, arms and all, cost 2 ms a fit)
    xs = np.concatenate([leg_l[:, 0], leg_r[:, 0]])
    cut = max(int(np.floor(xs.min() - CROP * height)), 0)
    solid = solid[cut:int(np.ceil(xs.max() + CROP * height)) + 1]
    leg_l, leg_r = leg_l - [cut, 0, 0], leg_r - [cut, 0, 0]
    top = int(min(np.floor(leg_l[0, 1]), np.floor(leg_r[0, 1])))
    bottom = int(max(np.floor(leg_l[:, 1].min()), np.floor(leg_r[:, 1].min())))
    crotch = None
    # down from the junction: knees or ankles that touch lower down do not count
    for y in range(top, bottom - 1, -1):
        a, b = _row(leg_l, y), _row(leg_r, y)
        if a is None or b is None:
            continue
        lab = _label(solid, y)
        la, lb = lab[a[0], a[2]], lab[b[0], b[2]]
        if la == 0 or lb == 0:
            return None
        if la != lb:
            crotch = y + 1
            break
    if crotch is None or crotch > top:
        return None
    below = crotch - max(1, int(round(THIGH_BELOW * height)))
    lab = _label(solid, below)
    thighs, sides, pieces = [], [], []
    for leg in (leg_l, leg_r):
        a = _row(leg, below)
        if a is None or lab[a[0], a[2]] == 0:
            return None
        pieces.append(lab[a[0], a[2]])
        if len(pieces) == 2 and pieces[0] == pieces[1]:
            return None  # the thighs touch again below the crotch (heavy thighs, a skirt): no thigh centres
        piece = np.argwhere(lab == pieces[-1]) + 0.5
        thighs.append(piece.mean(axis=0))
        sides += [piece[:, 0].min(), piece[:, 0].max()]
    # the solid between the thighs' outer sides, slice by slice (what lies
    # there is the pelvis: the hands hang farther out)
    x0 = max(int(np.floor(min(sides) - WIDEST_MARGIN * height)), 0)
    x1 = int(np.ceil(max(sides) + WIDEST_MARGIN * height))
    counts = np.count_nonzero(solid[x0:x1, crotch:crotch + int(WIDEST_REACH * height), :], axis=(0, 2))
    if len(counts) == 0:
        return None
    widest = crotch + int(np.argmax(counts)) + 0.5
    back = np.array([cut, 0.0])
    return PelvisShape(crotch=crotch, thigh_l=thighs[0] + back, thigh_r=thighs[1] + back, widest=widest)
