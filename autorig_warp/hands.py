"""The hand pass: fingers found at a finer pitch, one hand at a time.

At the body's resolution (R = 150: a pitch of about 1.2 cm on a 1.8 m body)
a finger is one or two voxels thick and the fingers of a hand touch in the
grid, so the body's skeleton has no finger branches; the fit can only carry
the template's fingers along with the hand. This module looks at each hand on
its own: the mesh around the wrist is cut out, voxelized (§2) at ``factor``
times the body's resolution, thinned (§3) and made a graph (§4.1, §4.3)
exactly as the body is, and the fingers are read off the hand's skeleton:

1. **Tips.** Along the hand's skeleton tree, the straight distance from the
   wrist has one local maximum per finger tip. Each maximum's *persistence*
   (the elder rule of 0-dimensional persistent homology, Edelsbrunner,
   Letscher and Zomorodian 2002, on the superlevel sets of that distance) is
   how far it stands out before its branch meets one that reaches farther:
   a finger beyond the web between it and its neighbour (3-6 cm on a human
   hand), a bump of the palm or a thinning spur much less (at most a third
   of the least finger's on the anny bodies). The tips are the maxima
   persisting at least :data:`MIN_PERSISTENCE` of the height.
2. **Five or fused.** Fingers that touch or are modelled as one (mittens,
   toon hands) leave fewer than five such tips; a sixth that stands out
   nearly as much as the fifth leaves the hand unread; and a tip whose
   finger is flat across (:data:`MAX_ASPECT`: the strands thinning leaves in
   a plate of fingers pressed together) is no free finger. The result is
   then ``fused=True`` with the reason, and the caller keeps its own
   placement.
3. **Paths.** Each tip's route runs along the tree towards the wrist until
   it meets another finger's (its *base*, in the palm, often between two
   fingers); the finger's path is the wrist, then straight to the route
   :data:`_KNUCKLE_SKIP` beyond the base (so that the path crosses the
   finger's own knuckle, not the gap beside it), the route out to the tip,
   and the tip pushed out to the surface (thinning stops a finger's radius
   short of it).
4. **Which is which.** The thumb leaves the others the most: its tip lies
   farthest off the axis of the other four (wrist to their mean). The four
   others are ordered across the palm from the thumb's side: index, middle,
   ring, pinky.

Cost: about 20 ms for both hands at ``factor=3`` on the anny bodies
(:func:`hands_fingers`, the two hands' grids thinned in one call; median
over the ten dev bodies, ``benchmarks/bench_fit.py --peer``), a quarter of
the fit without binding; the crops, their voxelization
(:mod:`autorig_warp.hand_grid`), the thinning and the graph are two thirds
of it.

Laying a rig's finger joints along the paths found here is
:mod:`autorig_warp.fingers`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .paths import arc, march_out, smooth, to_grid, to_world
from .hand_grid import box_faces, crop_hand, hand_grid, thin_apart, tube_aspects
from .types import Mesh, SkeletonGraph, SkeletonVoxels, VoxelGrid

__all__ = ["HandFingers", "finger_paths", "hands_fingers", "order_digits", "FINGERS", "MIN_PERSISTENCE", "SIXTH_TIP", "MAX_ASPECT"]

#: Finger names, in the order :class:`HandFingers` holds them.
FINGERS = ("thumb", "index", "middle", "ring", "pinky")

#: A tip must stand out this much (fraction of the body height) beyond the
#: point where its branch meets a farther-reaching one. The shortest free
#: finger, the little finger beyond the web, stands out 0.037 H or more on
#: the ten anny development bodies (factor 3, fitted wrists).
MIN_PERSISTENCE = 0.01

#: More than five tips stand out (a bump at the ball of the thumb, a
#: thinning spur beside a knuckle) when the sixth most persistent stands out
#: at least this share of the fifth; below it the five are the fingers. On
#: the anny bodies a sixth stands out 0.010-0.014 H at most, a third of the
#: fifth.
SIXTH_TIP = 0.5

#: A finger's cross-section is at most this many times as wide as thick; a
#: flatter one is fingers that touch, or a mitten (see ``_tube_aspect``).
MAX_ASPECT = 2.0

# Skeleton graph clean-up in the hand's grid, fractions of the body height:
# spurs reaching less than this are pruned, junctions closer than that merge.
_SPUR = 0.004
_MERGE = 0.003
# Fractions of the height: the most of a finger's route from its tip where
# its cross-section is measured (the middle finger beyond the web: 0.03 H);
# how far beyond its base a finger's path starts (step 3); the length of
# path whose direction the tip is pushed out along (the last phalanx:
# 0.013 H).
_FREE, _KNUCKLE_SKIP, _TIP_BACK = 0.03, 0.008, 0.01


@dataclass(frozen=True, eq=False)
class HandFingers:
    """The fingers of one hand, found at a finer pitch (:func:`finger_paths`).

    Attributes
    ----------
    fused : bool
        True when five separate fingers were not found; ``paths`` is then
        empty and the caller keeps its own placement.
    reason : str
        Why the hand counts as fused ("" when it does not).
    paths : tuple of (n_i, 3) float64
        Thumb, index, middle, ring, pinky (:data:`FINGERS`): each from the
        wrist across the finger's knuckle to its tip on the surface, in the
        mesh's frame (module notes, step 3).
    tips : (k, 3) float64
        Every persistent tip found (k is 5 for a hand of five fingers).
    persistence : (k,) float64
        How far each tip stands out, fractions of the body height.
    bases : (5, 3) float64
        Where each finger's path meets another's (empty when fused).
    pitch : float
        The hand grid's voxel edge.
    aspect : (5,) float64
        How flat each of the five tips' fingers is across (1 for a round
        finger; :data:`MAX_ASPECT` or more: not a free finger); empty when
        fewer than five tips were found.
    seconds : float
        Time the pass took.
    graph : SkeletonGraph or None
        The hand's skeleton graph, for figures, in the wrist's frame (its
        positions less the wrist).
    """

    fused: bool
    reason: str = ""
    paths: tuple = ()
    tips: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    persistence: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bases: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    pitch: float = 0.0
    aspect: np.ndarray = field(default_factory=lambda: np.zeros(0))
    seconds: float = 0.0
    graph: SkeletonGraph | None = None

    def path(self, finger: str) -> np.ndarray:
        """(n, 3) float64: the path of one finger by name (:data:`FINGERS`)."""
        if self.fused:
            raise InputError(f"the hand is fused ({self.reason}); it has no finger paths")
        if finger not in FINGERS:
            raise InputError(f"finger must be one of {FINGERS}, got {finger!r}")
        return self.paths[FINGERS.index(finger)]


def _vector(value, name: str) -> np.ndarray:
    try:
        v = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be 3 numbers, got {value!r}") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise InputError(f"{name} must be 3 finite numbers, got {value!r}")
    return v


def _persistent_maxima(f: np.ndarray, edges: np.ndarray) -> tuple:
    """Local maxima of ``f`` on a tree and their persistence (elder rule).

    Points are added from the highest ``f`` down; a point joining several
    components merges them into the one with the highest maximum, and every
    other one dies there, its persistence its maximum less ``f`` at the
    merge. The last component never dies: its persistence is its maximum
    less the lowest ``f``. Returns (maxima indices, persistence), most
    persistent first.
    """
    n = len(f)
    nbrs = [[] for _ in range(n)]
    for a, b in edges.tolist():
        nbrs[a].append(b)
        nbrs[b].append(a)
    # Python lists, not arrays: the loop touches one element at a time. A
    # component's root is its first point, its highest, so its maximum.
    value = f.tolist()
    parent = list(range(n))
    seen = [False] * n

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    maxima, persistence = [], []
    for i in np.argsort(-f, kind="stable").tolist():
        seen[i] = True
        roots = {find(j) for j in nbrs[i] if seen[j]}
        if not roots:
            continue
        if len(roots) == 1:
            parent[i] = roots.pop()
            continue
        elder, *younger = sorted(roots, key=lambda r: (-value[r], r))
        for r in younger:
            maxima.append(r)
            persistence.append(value[r] - value[i])
            parent[r] = elder
        parent[i] = elder
    lowest = min(value)
    for r in {find(i) for i in range(n)}:
        maxima.append(r)
        persistence.append(value[r] - lowest)
    order = np.argsort(-np.asarray(persistence), kind="stable")
    return np.asarray(maxima, np.int64)[order], np.asarray(persistence)[order]


def _routes(n: int, edges: np.ndarray, root: int, starts) -> list:
    """Each start's path of points along the tree to ``root``, both included."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order

    tree = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    _, parent = breadth_first_order(tree, root, directed=False, return_predecessors=True)
    routes = []
    for i in starts:
        route = [int(i)]
        while route[-1] != root and parent[route[-1]] >= 0:
            route.append(int(parent[route[-1]]))
        routes.append(route)
    return routes


def _push_out(points: np.ndarray, grid: VoxelGrid, back: float) -> np.ndarray:
    """Where the finger ends: from its path's last point on along the
    direction of its last ``back`` of length, until the solid is left."""
    end = points[-1]
    far = np.flatnonzero(np.linalg.norm(points - end, axis=1) >= back)
    direction = end - (points[far[-1]] if len(far) else points[0])
    out = march_out(to_grid(end[None], grid)[0], direction, grid.solid, limit=4 * back / grid.pitch)
    return to_world(out[None], grid)[0]


def _arm(mesh, wrist, forearm, height, resolution, factor) -> tuple:
    """Checked inputs of one hand: (wrist, unit forearm axis, height)."""
    if not isinstance(mesh, Mesh):
        raise InputError(f"finger_paths() needs a Mesh, got {type(mesh).__name__}")
    wrist = _vector(wrist, "wrist")
    axis = _vector(forearm, "forearm")
    norm = float(np.linalg.norm(axis))
    if not norm > 0:
        raise InputError("forearm must be a non-zero direction (elbow to wrist), got a zero vector")
    height = float(mesh.height if height is None else height)
    if not (np.isfinite(height) and height > 0):
        raise InputError(f"height must be a positive number, got {height!r}")
    ok = isinstance(factor, (int, float, np.integer, np.floating)) and np.isfinite(factor) and factor >= 1
    if not ok or isinstance(resolution, bool) or not (isinstance(resolution, (int, np.integer)) and resolution > 0):
        raise InputError(f"factor must be a number >= 1 and resolution a positive int, got {factor!r}, {resolution!r}")
    return wrist, axis / norm, height


def finger_paths(
    mesh: Mesh,
    wrist,
    forearm,
    *,
    height: float | None = None,
    resolution: int = 150,
    factor: float = 3.0,
    device: str = "cpu",
) -> HandFingers:
    """Find the five fingers of one hand at ``factor`` times the body's resolution.

    The one-hand form of :func:`hands_fingers` (which does several hands
    with one thinning call, what the fit uses).

    Parameters
    ----------
    mesh : Mesh
        The whole body, +Y up (the frame the pipeline works in).
    wrist : (3,) float
        The wrist joint as fitted.
    forearm : (3,) float
        The forearm's direction, elbow to wrist (need not be a unit vector).
    height : float, optional
        The body's height (default ``mesh.height``); every length here is a
        fraction of it.
    resolution : int
        The body's resolution (voxels along the height); the hand's pitch is
        ``height / (resolution * factor)``.
    factor : float
        How much finer than the body the hand is voxelized (>= 1).
    device : str
        Warp device for the voxelization and the thinning.

    Returns
    -------
    HandFingers
        Five paths (thumb first) or ``fused=True`` with a reason.

    Raises
    ------
    InputError
        If the mesh is not a Mesh, ``wrist`` or ``forearm`` are not 3 finite
        numbers, ``forearm`` is zero, or ``factor``/``resolution``/``height``
        are not positive.
    """
    return hands_fingers(mesh, [(wrist, forearm)], height=height, resolution=resolution, factor=factor,
                         device=device)[0]


def hands_fingers(
    mesh: Mesh,
    arms,
    *,
    height: float | None = None,
    resolution: int = 150,
    factor: float = 3.0,
    device: str = "cpu",
) -> list:
    """Find the five fingers of each of several hands (:func:`finger_paths`),
    their grids thinned together in one call (:func:`thin_apart`: the same
    skeletons as one at a time, half the kernel launches for two hands).

    Parameters
    ----------
    mesh : Mesh
        The whole body, +Y up.
    arms : sequence of (wrist, forearm)
        Per hand, its wrist (3,) and forearm direction (3,), as
        :func:`finger_paths`.
    height, resolution, factor, device
        As :func:`finger_paths` (the height is measured once for all hands).

    Returns
    -------
    list of HandFingers
        One per arm, in order. Each one's ``seconds`` is its own share: its
        crop, grid and reading, and the shared thinning split evenly.

    Raises
    ------
    InputError
        As :func:`finger_paths`, for any of the arms (checked before any work).
    """
    if not isinstance(mesh, Mesh):
        raise InputError(f"finger_paths() needs a Mesh, got {type(mesh).__name__}")
    height = mesh.height if height is None else height
    checked = [_arm(mesh, w, f, height, resolution, factor) for w, f in arms]
    pitch = checked[0][2] / (resolution * factor) if checked else 0.0
    out, grids, spent = [None] * len(checked), {}, [0.0] * len(checked)
    start = time.perf_counter()
    boxes = box_faces(mesh, [(w, a) for w, a, _ in checked], height) if checked else []
    shared = (time.perf_counter() - start) / max(len(checked), 1)
    for k, (wrist, axis, h) in enumerate(checked):
        start = time.perf_counter() - shared
        crop, shells = crop_hand(mesh, boxes[k], wrist, h)
        grid, why = (None, "no surface in the hand's box around the wrist") if crop is None else \
            hand_grid(crop, shells, pitch, np.zeros(3), device)
        spent[k] = time.perf_counter() - start
        if grid is None:
            out[k] = HandFingers(fused=True, reason=why, seconds=spent[k])
        else:
            grids[k] = grid
    if grids:
        start = time.perf_counter()
        masks, iterations = thin_apart(list(grids.values()), device)
        shared = (time.perf_counter() - start) / len(grids)
        for (k, grid), mask in zip(grids.items(), masks):
            wrist, axis, h = checked[k]
            skel = SkeletonVoxels(mask=mask, origin=grid.origin, pitch=grid.pitch, iterations=iterations)
            out[k] = _read_hand(grid, skel, wrist, axis, h, time.perf_counter() - spent[k] - shared)
    return out


def _read_hand(grid: VoxelGrid, skel: SkeletonVoxels, wrist: np.ndarray, axis: np.ndarray, height: float,
               start: float) -> HandFingers:
    """A thinned hand's graph, tips and five fingers (module notes, steps 1
    and 2, then :func:`_five_fingers`); ``start`` is the clock reading its
    ``seconds`` count from."""
    from .graph import skeleton_graph

    def fused(reason: str, **more) -> HandFingers:
        return HandFingers(fused=True, reason=reason, seconds=time.perf_counter() - start, **more)

    if not skel.mask.any():
        return fused("the hand thinned to nothing")
    crop_height = (grid.shape[1] - 2) * grid.pitch
    graph = skeleton_graph(skel, merge_fraction=_MERGE * height / crop_height,
                           spur_fraction=_SPUR * height / crop_height)
    pos = graph.positions  # in the wrist's frame, as the crop
    # behind the wrist nothing is a tip: the cut through the forearm would be
    f = np.where(pos @ axis > -grid.pitch, np.linalg.norm(pos, axis=1), 0.0)
    maxima, persistence = _persistent_maxima(f, graph.edges)
    keep = persistence >= MIN_PERSISTENCE * height
    tips, persistence = maxima[keep], persistence[keep] / height
    common = dict(tips=pos[tips] + wrist, persistence=persistence, pitch=grid.pitch, graph=graph)
    if len(tips) < 5:
        return fused(f"{len(tips)} separate finger tips found, 5 needed: the fingers touch or are "
                     "modelled as one (a mitten)", **common)
    if len(tips) > 5 and persistence[5] >= SIXTH_TIP * persistence[4]:
        return fused(f"{len(tips)} finger tips found and the sixth stands out {persistence[5] * 100:.1f} % of the "
                     f"height, at least half as much as the fifth ({persistence[4] * 100:.1f} %): not read as five "
                     "fingers", **common)
    return _five_fingers(graph, grid, wrist, tips[:5], height, start, common)


def order_digits(wrist, tips) -> list:
    """Which of five finger tips is which (module notes, step 4).

    Parameters
    ----------
    wrist : (3,) float
    tips : (5, 3) float
        The tips (or any point far along each finger), in any order.

    Returns
    -------
    list of int
        Indices into ``tips``: thumb, index, middle, ring, pinky. The thumb
        is the tip farthest off the axis of the other four (wrist to their
        mean direction); the others are ordered across the hand from the
        thumb's side.
    """
    direction = np.asarray(tips, np.float64) - np.asarray(wrist, np.float64)
    unit = direction / np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-300)
    off = [float(unit[k] @ np.delete(unit, k, axis=0).mean(axis=0)) for k in range(len(unit))]
    thumb = int(np.argmin(off))
    rest = [k for k in range(len(unit)) if k != thumb]
    axis = unit[rest].mean(axis=0)
    axis /= max(np.linalg.norm(axis), 1e-300)
    across = direction[thumb] - (direction[thumb] @ axis) * axis
    return [thumb] + sorted(rest, key=lambda k: -float(direction[k] @ across))


def _five_fingers(graph: SkeletonGraph, grid: VoxelGrid, wrist: np.ndarray, tips: np.ndarray, height: float,
                  start: float, common: dict) -> HandFingers:
    """Paths, bases and names of five tips (module notes, steps 3 and 4);
    the graph and the grid in the wrist's frame, the results in the mesh's."""
    pos = graph.positions
    offset, wrist = wrist, np.zeros(3)
    root = int(np.argmin(np.linalg.norm(pos - wrist, axis=1)))
    routes = _routes(len(pos), graph.edges, root, tips)
    count = np.zeros(len(pos), np.int64)
    for r in routes:
        count[r] += 1
    # a finger's base: the first point of its route shared with another's
    bases = [next((k for k, p in enumerate(r) if count[p] > 1), len(r) - 1) for r in routes]
    # the free part of each finger: its route from the tip to its base, at
    # most a finger's length beyond the web
    free = []
    for r, b in zip(routes, bases):
        part = pos[r[: b + 1]]
        free.append(part[: max(int(np.searchsorted(arc(part), _FREE * height)), 3)])
    aspect = tube_aspects(grid, grid.filled, free, height)
    common["aspect"] = aspect
    flat = int((aspect > MAX_ASPECT).sum())
    if flat:
        return HandFingers(fused=True, seconds=time.perf_counter() - start, **common, reason=(
            f"{5 - flat} of the 5 finger tips end a free finger; {flat} end a flat piece (cross-section "
            f"{aspect.max():.1f} times as wide as thick): fingers that touch or a mitten"))
    paths, base_points = [], []
    for k in order_digits(wrist, pos[tips]):
        finger = smooth(pos[routes[k][: bases[k] + 1][::-1]])  # base ... tip
        base_points.append(finger[0] + offset)
        # the route leaves the others' at a junction of the palm's skeleton,
        # between two fingers; from the wrist straight to a point inside the
        # finger, the path runs along its metacarpal instead, across its knuckle
        inside = np.flatnonzero(np.linalg.norm(finger - finger[0], axis=1) >= _KNUCKLE_SKIP * height)
        if len(inside) and len(finger) - inside[0] >= 2:
            finger = finger[inside[0]:]
        tip = _push_out(finger, grid, _TIP_BACK * height)
        paths.append(np.vstack([wrist, finger, tip]) + offset)
    return HandFingers(fused=False, paths=tuple(paths), bases=np.asarray(base_points),
                       seconds=time.perf_counter() - start, **common)
