"""Finger joints laid along the fingers of the mesh (§7, future work).

At the body's resolution the fingers of a hand touch in the grid and the
body's skeleton has no finger branches. :mod:`autorig_warp.hands` finds
each hand's fingers at a finer pitch; this module lays a rig's finger
chains along them: :func:`place_finger_chain` puts a finger's joints along
its path by the template's bone-length fractions, the way the limbs are
laid (:mod:`autorig_warp.place`), and :func:`place_fingers` does it for
both hands of a fitted rig, the template's chains named by their own shape
(:func:`~autorig_warp.hands.order_digits`).
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .hands import (FINGERS, MAX_ASPECT, MIN_PERSISTENCE, SIXTH_TIP, HandFingers, finger_paths, hands_fingers,
                    order_digits)
from .paths import arc
from .types import Mesh, Rig

__all__ = ["place_finger_chain", "place_fingers", "chain_fractions",
           # the hand pass, re-exported for callers of the one-module API
           "HandFingers", "finger_paths", "hands_fingers", "order_digits", "FINGERS", "MIN_PERSISTENCE", "SIXTH_TIP", "MAX_ASPECT"]


def chain_fractions(points) -> np.ndarray:
    """(k,) float64: where each point of a joint chain lies along it, as a
    fraction of its length (0 at the first point, 1 at the last).

    Parameters
    ----------
    points : (k, 3) float
        A chain's joints in order, e.g. a template's hand, its three finger
        joints and the finger's end site.
    """
    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise InputError(f"a chain needs (k, 3) points, k >= 2; got shape {pts.shape}")
    s = arc(pts)
    if not s[-1] > 0:
        raise InputError("a chain of zero length has no fractions")
    return s / s[-1]


def place_finger_chain(path, template_fractions) -> np.ndarray:
    """Lay a finger's joints along its path by the template's bone lengths.

    Parameters
    ----------
    path : (n, 3) float
        The finger's path from the wrist to the tip (``HandFingers.paths``).
    template_fractions : (k,) float
        Each joint's fraction of the chain's length, increasing, in [0, 1]
        (:func:`chain_fractions` of the template's wrist, finger joints and end
        site).

    Returns
    -------
    (k, 3) float64
        The joints at those fractions of the path's arc length.
    """
    pts = np.asarray(path, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2 or not np.isfinite(pts).all():
        raise InputError(f"a finger path must be (n, 3) finite points, n >= 2; got shape {pts.shape}")
    frac = np.asarray(template_fractions, np.float64).reshape(-1)
    if len(frac) == 0 or not np.isfinite(frac).all() or frac.min() < 0 or frac.max() > 1 or np.any(np.diff(frac) < 0):
        raise InputError(f"template_fractions must increase within [0, 1], got {frac.tolist()}")
    s = arc(pts)
    t = frac * s[-1]
    return np.column_stack([np.interp(t, s, pts[:, a]) for a in range(3)])


def _digit_chains(rig: Rig, hand: int) -> list:
    """The joint chains below a hand, one per child of the hand, each followed
    down single children to its leaf; None where a chain branches."""
    children = [[] for _ in rig.names]
    for j, p in enumerate(rig.parents):
        if p >= 0:
            children[p].append(j)
    chains = []
    for first in children[hand]:
        chain = [first]
        while len(children[chain[-1]]) == 1:
            chain.append(children[chain[-1]][0])
        if children[chain[-1]]:
            return None
        chains.append(chain)
    return chains


def _chain_points(rig: Rig, hand: int, chain: list) -> np.ndarray:
    """(k + 2, 3): the hand, the chain's joints and its tip: the leaf's end
    site, or (a rig without end sites) its last bone continued by its own
    length."""
    pts = rig.positions[[hand] + chain]
    end = None if rig.end_sites is None else rig.end_sites[chain[-1]]
    if end is None or not np.isfinite(end).all():
        end = 2 * pts[-1] - pts[-2]
    return np.vstack([pts, end])


def place_fingers(fitted: Rig, template: Rig, mesh: Mesh, *, resolution: int = 150, factor: float = 3.0,
                  device: str = "cpu") -> tuple:
    """Lay the template's fingers along the fingers found in the mesh.

    For each hand of the rig (its roles' ``hand_l``, ``hand_r``) with five
    finger chains (children of the hand, each a chain to a leaf), the chains
    are named by :func:`order_digits` on the template, the hand's fingers are
    found by :func:`finger_paths` from the fitted wrist and forearm (both hands
    in one :func:`~autorig_warp.hands.hands_fingers` call), and each
    chain's joints (and its end site) are laid along its finger's path by the
    template's bone-length fractions (:func:`place_finger_chain`). A hand
    whose fingers are fused, whose rig has not five chains, or where the pass
    cannot run (an :class:`~autorig_warp.errors.InputError` of its own, e.g.
    a wrist of a degenerate fit), keeps its joints as fitted.

    Parameters
    ----------
    fitted : Rig
        The fitted rig, in the mesh's (+Y-up) frame, roles set.
    template : Rig
        The template it was fitted from (same joints), for the bone lengths.
    mesh : Mesh
        The body, in the same frame.
    resolution, factor, device
        As :func:`finger_paths`.

    Returns
    -------
    rig : Rig
        ``fitted`` with the finger joints moved.
    report : dict
        "left", "right" -> one line each: what was done, or why the hand kept
        its fitted fingers.
    """
    roles = fitted.roles if fitted.roles is not None else template.roles
    if roles is None or len(template.names) != len(fitted.names):
        raise InputError("place_fingers() needs a fitted rig with roles and its template (the same joints)")
    positions = fitted.positions.copy()
    ends = None if fitted.end_sites is None else fitted.end_sites.copy()
    report, todo = {}, []
    for side, hand in (("left", roles.hand_l), ("right", roles.hand_r)):
        chains = _digit_chains(template, hand)
        if chains is None or len(chains) != 5:
            count = "branching" if chains is None else len(chains)
            report[side] = f"fingers kept as fitted: the rig's hand has {count} finger chains, not 5"
            continue
        points = [_chain_points(template, hand, c) for c in chains]
        named = [chains[k] for k in order_digits(template.positions[hand], [p[-1] for p in points])]
        todo.append((side, hand, named, [points[chains.index(c)] for c in named]))
    for (side, hand, named, points), found in zip(todo, _find(mesh, positions, fitted.parents, todo, resolution,
                                                               factor, device)):
        if isinstance(found, InputError):  # the pass is a refinement: the fit stands without it
            report[side] = f"fingers kept as fitted: the finger pass could not run: {found}"
            continue
        if found.fused:
            report[side] = f"fingers kept as fitted: {found.reason}"
            continue
        for finger, chain, pts in zip(FINGERS, named, points):
            placed = place_finger_chain(found.path(finger), chain_fractions(pts))
            positions[chain] = placed[1:-1]
            if ends is not None and np.isfinite(fitted.end_sites[chain[-1]]).all():
                ends[chain[-1]] = placed[-1]
        # no time in the line: a fit's report must be the same bytes run to run
        report[side] = f"five fingers found at a pitch of {found.pitch:.4g} and the chains laid along them"
    return fitted.replace(positions=positions, end_sites=ends), report


def _find(mesh: Mesh, positions: np.ndarray, parents, todo: list, resolution: int, factor: float, device) -> list:
    """The finger pass of every hand in ``todo`` (side, hand joint, ...), from
    its fitted wrist and forearm: all of them at once (:func:`hands_fingers`,
    one thinning call); if that refuses its input, one hand at a time, so
    that one degenerate arm does not cost the other hand its pass. Returns
    a HandFingers or the InputError per hand."""
    arms = [(positions[hand], positions[hand] - positions[parents[hand]]) for _, hand, *_ in todo]
    if not arms:
        return []
    height = mesh.height
    try:
        return hands_fingers(mesh, arms, height=height, resolution=resolution, factor=factor, device=device)
    except InputError:
        pass
    found = []
    for wrist, forearm in arms:
        try:
            found.append(finger_paths(mesh, wrist, forearm, height=height, resolution=resolution, factor=factor,
                                      device=device))
        except InputError as exc:
            found.append(exc)
    return found
