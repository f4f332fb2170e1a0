"""Which way an upright character faces, when the user did not say.

The pipeline works in one frame (+Y up, facing +Z, +X the character's left)
and needs the facing to tell the left limbs from the right ones and to aim
the feet. A file says its up axis by convention (glTF is +Y up) but not its
front: MaleBaseMesh faces +X. :func:`detect_front` finds it among the four
horizontal axes (+X, -X, +Z, -Z) from the shape alone, by cues a rigger uses:

* **toes** (the decisive cue): each foot reaches forward beyond the leg above
  it by the length of the toes and the ball of the foot (about 9 % of the
  height on the anny bodies), backward by the heel only (0-2 %), and sideways
  by little. The *overhang* along a direction is how far the foot's lowest
  band reaches past the leg's narrowest band above it; it is measured per foot
  and averaged.
* **stance**: the two legs stand side by side, so the line between them is the
  character's left-right axis and the front is perpendicular to it.
* **head**: the head's centre lies ahead of the neck (the skull balances
  forward of the spine; 0.3-2 % of the height on the anny bodies). Heads,
  necks and collars vary too much on toon and low-poly characters for this
  to outvote the feet: it is clipped to a tie-breaker (``_HEAD_CAP``).

Anthropometric orders of magnitude: Drillis and Contini (1966) segment lengths
(foot length 0.152 H, ankle height 0.039 H). The cues are measured on an
area-weighted sample of the surface (a fixed seed, so the same mesh turned by
a multiple of 90 degrees gives the same samples turned, and the same answer
turned).

Not used: the knees (a rest pose stands straight-legged, so they bend
neither way measurably) and the chest (breasts, bellies and buttocks protrude
both ways). The confidence is capped, with the reason, when the toes alone
point elsewhere than all the cues together (:data:`DISAGREE_CAP`) and when
the legs stand one behind the other along the chosen front
(:data:`STANCE_CONFLICT_CAP`: a quadruped).

A wrong guess must be rare and visible: :class:`Facing` holds each cue's
values, the margin by which the chosen direction wins, and a confidence in
[0, 1]; ``Facing.low`` flags a result under :data:`LOW_CONFIDENCE`, and
``Facing.summary`` is the line the fit report prints.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InputError
from .types import Mesh, VoxelGrid
from .voxelize import corners_of

__all__ = ["Facing", "detect_front", "face_forward", "DIRECTIONS", "LOW_CONFIDENCE", "FULL_MARGIN", "DISAGREE_CAP",
           "STANCE_CONFLICT_CAP"]

#: The candidate fronts, as unit vectors in the +Y-up frame.
DIRECTIONS = {
    "+x": np.array([1.0, 0.0, 0.0]),
    "-x": np.array([-1.0, 0.0, 0.0]),
    "+z": np.array([0.0, 0.0, 1.0]),
    "-z": np.array([0.0, 0.0, -1.0]),
}

#: Below this confidence the result is flagged (``Facing.low``) and the fit
#: report says the facing is a guess.
LOW_CONFIDENCE = 0.5

#: A winning margin (score of the best direction less that of the runner-up,
#: in fractions of the height) of this much or more gives confidence 1.
#: Measured: 0.09-0.13 on the anny bodies, 0.016-0.11 on the artist-made
#: humanoids (the least, CesiumMan's: its low-poly heels overhang 0.05 H and
#: its collar pulls the head cue back), 0.001-0.004 on a cylinder.
FULL_MARGIN = 0.02

#: Confidence cap when the toes alone point elsewhere than all the cues
#: together.
DISAGREE_CAP = 0.4

#: Confidence cap when the chosen front runs along the line between the legs
#: (a quadruped, a striding figure): the toe cue then measures whole legs.
STANCE_CONFLICT_CAP = 0.25

# Bands, in fractions of the height above the lowest point. The foot band is
# the ankle height of Drillis and Contini (0.039 H); the legs are searched for
# their narrowest band up to 0.25 H, below the knee of a human (0.285 H) and
# above the top of a short toon leg (Kenney's: 0.175 H).
_FOOT_BAND = 0.04
_LEG_BANDS = np.arange(0.05, 0.25, 0.025)
_HEAD_BAND = (0.88, 0.97)
_NECK_BAND = (0.80, 0.86)
# the head's samples lie within this of its median axis (a head is about 0.13 H
# tall and narrower than that); the neck's within this of the head's centre
_HEAD_RADIUS = 0.10
_NECK_RADIUS = 0.06
# the head cue's largest say, a fraction of the height: the head leads the
# neck by 0.003-0.02 H on the anny bodies, and half the toe margin of the
# closest artist-made case (RiggedFigure, 0.03 H) is more than it can undo
_HEAD_CAP = 0.01
# weight of the stance cue: the legs of a human stand about 0.2 H apart, so it
# contributes about 0.05 H to the axis margin, the size of the toe cue
_STANCE_WEIGHT = 0.25
# the extent of a band is this percentile of the samples' projections: robust
# to the odd stray sample, still the outline on a low-poly mesh
_EXTENT_PERCENTILE = 99.0
_MIN_SAMPLES = 8


@dataclass(frozen=True, eq=False)
class Facing:
    """Where a character faces, detected from its shape (:func:`detect_front`).

    Attributes
    ----------
    front : {"+x", "-x", "+z", "-z"}
        The horizontal axis the character faces, in the +Y-up frame of the
        input.
    confidence : float
        In [0, 1]: the winning margin over :data:`FULL_MARGIN`, clipped; 0
        when no cue could be measured.
    scores : dict
        Direction -> total score (fractions of the height), the sum of the cues.
    cues : dict
        Cue name ("toes", "stance", "head") -> {direction: value}, fractions
        of the height; a cue that could not be measured is absent.
    margin : float
        Best score less the runner-up's, fractions of the height.
    reason : str
        Why the confidence is low, or "" when it is not.
    """

    front: str
    confidence: float
    scores: dict = field(default_factory=dict)
    cues: dict = field(default_factory=dict)
    margin: float = 0.0
    reason: str = ""

    @property
    def low(self) -> bool:
        """Whether the result is a guess (confidence under :data:`LOW_CONFIDENCE`)."""
        return self.confidence < LOW_CONFIDENCE

    @property
    def vector(self) -> np.ndarray:
        """(3,) float64: the front as a unit vector."""
        return DIRECTIONS[self.front].copy()

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) float64: the turn about +Y that takes ``front`` to +Z (the
        pipeline's facing), exact (entries 0 and +-1)."""
        f = DIRECTIONS[self.front]
        angle = np.arctan2(f[0], f[2])
        c, s = np.round(np.cos(angle)), np.round(np.sin(angle))
        return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])

    @property
    def summary(self) -> str:
        """One line for the fit report: what was detected and how sure."""
        cues = ", ".join(f"{name} {values[self.front] * 100:+.1f} %" for name, values in self.cues.items())
        text = (f"facing {self.front} detected (confidence {self.confidence:.2f}; "
                f"margin {self.margin * 100:.1f} % of height; {cues})")
        if self.low:
            text += f"; LOW CONFIDENCE: {self.reason}; give front= if this is wrong"
        return text


def _surface_samples(mesh: Mesh, count: int, seed: int) -> np.ndarray:
    """(count, 3) points spread uniformly over the surface (area-weighted),
    in units of the mesh's extent about its box's centre: the areas of a
    mesh 1e-200 or 1e200 units tall would under- or overflow (the
    voxelizer says what it makes of such a mesh).

    A dense mesh is sampled through ``2 * count`` of its triangles drawn
    uniformly first: each triangle is then as likely as its area on average,
    and the areas of the other triangles need not be computed."""
    vertices = mesh.vertices
    lo, hi = corners_of(vertices)
    extent = float(np.max(hi - lo))
    if not (np.isfinite(extent) and extent > 0):
        raise InputError(f"{mesh.name}: the mesh has no extent ({extent!r}); nothing to measure the facing on")
    rng = np.random.default_rng(seed)
    faces = mesh.faces
    if len(faces) > 2 * count:
        faces = faces[rng.integers(0, len(faces), size=2 * count)]
    # the corners scaled before they are gathered: the same numbers, each
    # vertex once instead of once per triangle it is a corner of
    tri = np.take((vertices - (lo + hi) / 2) / extent, faces, axis=0)  # = [faces], faster
    # the cross product written out: np.cross's generality costs more than the arithmetic
    a, b = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    cx, cy, cz = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2], a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    area = 0.5 * np.sqrt(cx * cx + cy * cy + cz * cz)
    total = float(area.sum())
    if not total > 0:
        raise InputError(f"{mesh.name}: every triangle has zero area; nothing to measure the facing on")
    # inverse transform sampling of the triangles by area
    # (sorted queries: the same samples in another order, found faster)
    pick = np.searchsorted(np.cumsum(area), np.sort(rng.random(count)) * total, side="right")
    pick = np.minimum(pick, len(tri) - 1)
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)  # uniform in the triangle (Osada et al. 2002, eq. 1)
    w = np.column_stack([1 - s, s * (1 - r2), s * r2])
    return np.einsum("nk,nkd->nd", w, tri[pick])


def _points_of(shape, count: int, seed: int) -> np.ndarray:
    if isinstance(shape, Mesh):
        if len(shape.faces) == 0:
            raise InputError(f"{shape.name}: the mesh has no faces; nothing to measure the facing on")
        return _surface_samples(shape, count, seed)
    if isinstance(shape, VoxelGrid):
        solid = np.argwhere(shape.solid)
        if len(solid) == 0:
            raise InputError("detect_front(): the voxel grid is empty; nothing to measure the facing on")
        return shape.centers(solid)
    raise InputError(f"detect_front() needs a Mesh or a VoxelGrid, got {type(shape).__name__}")


def _extents(points2: np.ndarray) -> dict:
    """Direction -> how far the points reach along it (a high percentile of
    their projections), all four from one percentile call."""
    lo, hi = _percentiles(points2, (100 - _EXTENT_PERCENTILE, _EXTENT_PERCENTILE))
    return {"+x": hi[0], "-x": -lo[0], "+z": hi[1], "-z": -lo[1]}


def _percentiles(points: np.ndarray, q: tuple) -> np.ndarray:
    """(len(q), d): ``np.percentile(points, q, axis=0)``, its default linear
    method step for step (the same numbers), without its generality's cost:
    the two order statistics around each rank and numpy's interpolation."""
    n = len(points)
    ranks = (n - 1) * (np.asarray(q, np.float64) / 100)
    below = np.floor(ranks).astype(np.int64)
    above = np.minimum(below + 1, n - 1)
    part = np.partition(points, np.unique(np.concatenate([below, above])), axis=0)
    a, b = part[below], part[above]
    t = (ranks - below)[:, None]
    diff = b - a
    # numpy's _lerp: from the lower value below t = 0.5, from the upper above
    return np.where(t >= 0.5, b - diff * (1 - t), a + diff * t)


def _legs(xz: np.ndarray, h: np.ndarray):
    """Split the leg samples in two by the principal horizontal axis of the
    lower legs. Returns (side of every sample: 0/1, the two leg centroids)
    or None when the lower legs are missing."""
    lower = (h >= _LEG_BANDS[0]) & (h < _LEG_BANDS[-1] + 0.025)
    if lower.sum() < 2 * _MIN_SAMPLES:
        return None
    centre = xz[lower].mean(axis=0)
    _, vectors = np.linalg.eigh(np.cov((xz[lower] - centre).T))
    axis = vectors[:, -1]
    side = ((xz - centre) @ axis > 0).astype(int)
    cents = [xz[lower & (side == k)] for k in (0, 1)]
    if min(len(c) for c in cents) < _MIN_SAMPLES:
        return None
    return side, [c.mean(axis=0) for c in cents]


def _toe_cue(xz: np.ndarray, h: np.ndarray, side: np.ndarray) -> dict | None:
    """Direction -> mean over the feet of the foot's overhang: how far its
    lowest band reaches past the narrowest leg band above it. Each foot's
    bands start at its own lowest point (a lifted leg has its foot off the
    floor); a foot too small to measure is left out."""
    values = {key: [] for key in DIRECTIONS}
    for k in (0, 1):
        mine = side == k
        if mine.sum() < _MIN_SAMPLES:
            continue
        up = h[mine] - h[mine].min()
        pts = xz[mine]
        sole = pts[up < _FOOT_BAND]
        band = np.floor((up - _LEG_BANDS[0]) / 0.025).astype(np.int64)
        inside = (band >= 0) & (band < len(_LEG_BANDS))
        order = np.argsort(band[inside], kind="stable")
        groups = np.split(pts[inside][order], np.flatnonzero(np.diff(band[inside][order])) + 1)
        bands = [b for b in groups if len(b) >= _MIN_SAMPLES]
        if len(sole) < _MIN_SAMPLES or not bands:
            continue
        reach, legs = _extents(sole), [_extents(b) for b in bands]
        for key in DIRECTIONS:
            values[key].append(float(reach[key] - min(leg[key] for leg in legs)))
    if not values["+x"]:
        return None
    return {key: float(np.mean(v)) for key, v in values.items()}


def _head_cue(xz: np.ndarray, h: np.ndarray) -> dict | None:
    """Direction -> offset of the head's centre from the neck's, along it."""
    band = xz[(h >= _HEAD_BAND[0]) & (h < _HEAD_BAND[1])]
    if len(band) < _MIN_SAMPLES:
        return None
    axis = np.median(band, axis=0)
    head = band[np.linalg.norm(band - axis, axis=1) < _HEAD_RADIUS]
    if len(head) < _MIN_SAMPLES:
        return None
    centre = head.mean(axis=0)
    neck = xz[(h >= _NECK_BAND[0]) & (h < _NECK_BAND[1])]
    neck = neck[np.linalg.norm(neck - centre, axis=1) < _NECK_RADIUS]
    if len(neck) < 4 * _MIN_SAMPLES:  # a few samples of a collar are no neck
        return None
    offset = centre - neck.mean(axis=0)
    # a tie-breaker only: heads, necks and collars vary too much (a toon's
    # head, a low-poly neck) to outvote the feet
    return {key: float(np.clip(offset @ d[[0, 2]], -_HEAD_CAP, _HEAD_CAP)) for key, d in DIRECTIONS.items()}


def detect_front(shape, *, samples: int = 5000, seed: int = 0) -> Facing:
    """Detect which horizontal axis an upright character faces.

    Parameters
    ----------
    shape : Mesh or VoxelGrid
        The character standing upright, +Y up (any horizontal facing). A mesh
        is sampled on its surface; a grid contributes its solid voxels.
    samples : int
        Surface samples of a mesh (area-weighted). 5000 answer as 10000 did
        on the anny bodies (posed ones too) and the artist characters, each
        turned four ways with five seeds (600 of 600 right, least margin
        1.2 % of the height either way, ``benchmarks/bench_facing.py
        --samples``), at two thirds of the time.
    seed : int
        Seed of the sampling (fixed: the answer is reproducible).

    Returns
    -------
    Facing
        The front among +X, -X, +Z, -Z, its confidence and the cues (see the
        module notes). Coordinates are in units of the height, so the result
        does not depend on the mesh's units or position.

    Raises
    ------
    InputError
        If ``shape`` is neither a Mesh nor a VoxelGrid, is empty, has zero
        height, or ``samples`` is under 1000.

    Examples
    --------
    >>> import autorig_warp as ar
    >>> mesh = ar.load_mesh(ar.data_path("dev00_male_avg_T.ply"))
    >>> detect_front(mesh).front
    '+z'
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1000:
        raise InputError(f"samples must be an int >= 1000, got {samples!r}")
    points = _points_of(shape, int(samples), int(seed))
    lo, hi = points[:, 1].min(), points[:, 1].max()
    height = float(hi - lo)
    if not height > 0:
        raise InputError("detect_front(): the shape has zero height along +Y; expected an upright character")
    # everything in units of the height, horizontal coordinates (x, z) only
    h = (points[:, 1] - lo) / height
    xz = points[:, [0, 2]] / height

    cues, reasons = {}, []
    legs = _legs(xz, h)
    if legs is None:
        reasons.append("no two legs found at the bottom")
    else:
        side, (a, b) = legs
        toes = _toe_cue(xz, h, side)
        if toes is None:
            reasons.append("the feet are too small to measure")
        else:
            cues["toes"] = toes
        stance = a - b
        # a front perpendicular to the line between the legs scores +|stance|,
        # one along it -|stance|
        cues["stance"] = {
            key: _STANCE_WEIGHT * float(abs(stance @ d[[2, 0]]) - abs(stance @ d[[0, 2]])) / 2
            for key, d in DIRECTIONS.items()
        }
    head = _head_cue(xz, h)
    if head is None:
        reasons.append("no head found at the top")
    else:
        cues["head"] = head
    return _decide(cues, reasons)


def _decide(cues: dict, reasons: list) -> Facing:
    """The direction with the best total score; confidence from its margin."""
    scores = {key: float(sum(c[key] for c in cues.values())) for key in DIRECTIONS}
    ranked = sorted(DIRECTIONS, key=lambda key: (-scores[key], key))
    best = ranked[0]
    margin = scores[best] - scores[ranked[1]] if "toes" in cues else 0.0
    confidence = float(np.clip(margin / FULL_MARGIN, 0.0, 1.0))
    if "toes" in cues:
        opposite = {"+x": "-x", "-x": "+x", "+z": "-z", "-z": "+z"}[best]
        if cues["toes"][best] < cues["toes"][opposite] + FULL_MARGIN / 2:
            reasons.append("the feet do not point clearly one way")
        perpendicular = [key for key in DIRECTIONS if key not in (best, opposite)]
        if max(cues["toes"][key] for key in perpendicular) > cues["toes"][best]:
            reasons.append("the feet point sideways of the stance")
    else:
        reasons.append("without the toe cue the facing is not decided")
    if "toes" in cues:
        by_toes = max(DIRECTIONS, key=lambda key: (cues["toes"][key], key))
        if by_toes != best:
            confidence = min(confidence, DISAGREE_CAP)
            reasons.append(f"the toes point {by_toes}, the other cues outvote them")
    if "stance" in cues and cues["stance"][best] < 0:
        # a biped's legs stand side by side, across its front; legs one behind
        # the other along it are a quadruped's, or a stride
        confidence = min(confidence, STANCE_CONFLICT_CAP)
        reasons.append("the legs stand one behind the other along that front, not side by side")
    if confidence < LOW_CONFIDENCE and not reasons:
        reasons.append(f"the best direction wins by {margin * 100:.1f} % of the height only")
    return Facing(front=best, confidence=confidence, scores=scores, cues=cues, margin=float(margin),
                  reason="; ".join(reasons) if confidence < LOW_CONFIDENCE else "")


def face_forward(mesh: Mesh, facing: Facing) -> Mesh:
    """The mesh turned about +Y so that it faces +Z, as if loaded with
    ``front=facing.front``: ``to_source`` still takes the coordinates back to
    the file's frame.

    Parameters
    ----------
    mesh : Mesh
        In the +Y-up frame; not modified.
    facing : Facing
        From :func:`detect_front` on this mesh.

    Returns
    -------
    Mesh
        ``vertices`` (n, 3) turned, normals with them, ``to_source`` composed
        with the turn back; the same mesh when it faces +Z already.
    """
    if not isinstance(mesh, Mesh) or not isinstance(facing, Facing):
        raise InputError(f"face_forward() needs a Mesh and a Facing, got {type(mesh).__name__}, {type(facing).__name__}")
    turn = facing.rotation
    if facing.front == "+z":
        return mesh
    normals = None if mesh.normals is None else np.asarray(mesh.normals, np.float64) @ turn.T
    return replace(mesh, vertices=mesh.vertices @ turn.T, normals=normals, to_source=mesh.to_source @ turn.T)
