"""Foot locking: planted feet of a retargeted clip held in place by two-bone IK.

:func:`autorig_warp.retarget.retarget` copies bone directions, so a foot that
is planted in the capture can slide on a character whose leg proportions
differ. :func:`lock_feet` finds the planted intervals of each ankle in the
clip itself (the ankle within ``height_tol`` of the body's height above its
lowest over the clip, and moving slower than ``speed_tol`` heights a second
horizontally), pins the ankle's horizontal position over each interval to its
mean there (its height per frame is kept), blends in and out over ``blend``
frames, and reaches the pinned point by analytic two-bone IK on thigh and
shin (law of cosines; the knee stays in the plane of hip, knee and ankle it
had, so the knee points where it pointed). The foot keeps its world rotation,
so its sole stays as the clip had it. Thigh and shin then no longer point
exactly where the source's did: ``benchmarks/bench_motion.py --lock-feet``
measures both the sliding and that direction change.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .motion import forward
from .types import Clip, Rig

__all__ = ["lock_feet", "planted"]


def planted(heads: np.ndarray, frame_time: float, height: float, *, height_tol: float = 0.015,
            speed_tol: float = 0.10, min_frames: int = 2) -> list:
    """Planted intervals of one joint: ``[(start, stop), ...]`` (stop exclusive).

    Parameters
    ----------
    heads : (f, 3) float
        The joint's position per frame (+Y up).
    frame_time : float
    height : float
        The body's height (the tolerances' unit).
    height_tol, speed_tol : float
        Within ``height_tol * height`` of its lowest, slower than
        ``speed_tol * height`` per second horizontally.
    min_frames : int
        Shorter runs are not contacts.
    """
    y = heads[:, 1]
    speed = np.r_[0.0, np.linalg.norm(np.diff(heads[:, [0, 2]], axis=0), axis=1) / frame_time]
    on = (y < y.min() + height_tol * height) & (speed < speed_tol * height)
    out, start = [], None
    for k, flag in enumerate(np.r_[on, False]):
        if flag and start is None:
            start = k
        elif not flag and start is not None:
            if k - start >= min_frames:
                out.append((start, k))
            start = None
    return out


def _below(rig: Rig, top: int) -> np.ndarray:
    """(j,) bool: ``top`` and every joint below it."""
    inside = np.zeros(len(rig), bool)
    inside[rig.subtree(top)] = True
    return inside


def _turns(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    from .retarget import _rotations_between

    return _rotations_between(u, v)


def _goals(ankle: np.ndarray, contacts: list, blend: int) -> tuple:
    """(f, 3) ankle goals and (f,) weights: each contact's mean horizontal place, blended."""
    f = len(ankle)
    goal = ankle.copy()
    weight = np.zeros(f)
    for a, b in contacts:
        place = ankle[a:b, [0, 2]].mean(axis=0)
        ramp = np.zeros(f)
        ramp[a:b] = 1.0
        for i in range(1, blend + 1):
            w = 1.0 - i / (blend + 1)
            if a - i >= 0:
                ramp[a - i] = max(ramp[a - i], w)
            if b - 1 + i < f:
                ramp[b - 1 + i] = max(ramp[b - 1 + i], w)
        use = ramp > weight  # overlapping fades: the stronger lock wins
        goal[np.ix_(use, [0, 2])] = (1 - ramp[use, None]) * ankle[np.ix_(use, [0, 2])] + ramp[use, None] * place
        weight = np.maximum(weight, ramp)
    return goal, weight


def _two_bone(hip, knee, ankle, goal) -> tuple:
    """Per frame (n,) rotations about the hip and about the new knee that bring
    the ankle to ``goal`` (all (n, 3)), the knee kept in its bend plane."""
    l1 = np.linalg.norm(knee - hip, axis=1)
    l2 = np.linalg.norm(ankle - knee, axis=1)
    to_goal = goal - hip
    d = np.clip(np.linalg.norm(to_goal, axis=1), np.abs(l1 - l2) + 1e-9 * (l1 + l2), (l1 + l2) * (1 - 1e-9))
    u = to_goal / np.linalg.norm(to_goal, axis=1, keepdims=True)
    bend = knee - hip
    v = bend - np.sum(bend * u, axis=1, keepdims=True) * u
    vn = np.linalg.norm(v, axis=1, keepdims=True)
    # a straight leg has no bend plane: bend toward the front (+Z), as a knee does
    fallback = np.cross(np.cross(u, np.array([0.0, 0.0, 1.0])), u)
    v = np.where(vn > 1e-9 * l1[:, None], v / np.maximum(vn, 1e-300), fallback / np.linalg.norm(fallback, axis=1, keepdims=True))
    cos_a = np.clip((l1**2 + d**2 - l2**2) / (2 * l1 * d), -1.0, 1.0)
    new_knee = hip + l1[:, None] * (cos_a[:, None] * u + np.sqrt(1 - cos_a**2)[:, None] * v)
    r1 = _turns(knee - hip, new_knee - hip)
    moved_ankle = new_knee + np.einsum("fab,fb->fa", r1, ankle - knee)
    r2 = _turns(moved_ankle - new_knee, hip + d[:, None] * u - new_knee)
    return r1, r2


def lock_feet(clip: Clip, rig: Rig, *, height_tol: float = 0.015, speed_tol: float = 0.10, blend: int = 4) -> Clip:
    """The clip with each planted ankle held in place (see the module docstring).

    Parameters
    ----------
    clip : Clip
        On ``rig`` (from :func:`autorig_warp.retarget.retarget`).
    rig : Rig
        With roles, +Y up.
    height_tol, speed_tol : float
        As :func:`planted`.
    blend : int
        Frames over which the lock fades in before a contact and out after.

    Returns
    -------
    Clip
        Same joints, frame time, name and root translation; thigh, shin and
        foot rotations changed during contacts.
    """
    from .retarget import _keys

    if tuple(clip.joints) != tuple(rig.names):
        raise InputError(f"the clip {clip.name!r} is for another rig")
    if rig.roles is None:
        raise InputError("lock_feet needs the rig's roles (its feet and legs)")
    keys = _keys(rig)
    height = float(np.ptp(rig.positions[:, 1]))
    world, heads = forward(rig, clip.rotations, clip.translation)
    new = world.copy()
    for s in ("l", "r"):
        if not all(f"{k}_{s}" in keys for k in ("thigh", "shin", "foot")):
            continue
        thigh, shin, foot = keys[f"thigh_{s}"], keys[f"shin_{s}"], keys[f"foot_{s}"]
        contacts = planted(heads[:, foot], clip.frame_time, height, height_tol=height_tol, speed_tol=speed_tol)
        if not contacts:
            continue
        goal, weight = _goals(heads[:, foot], contacts, blend)
        frames = np.flatnonzero(weight > 0)
        r1, r2 = _two_bone(heads[frames, thigh], heads[frames, shin], heads[frames, foot], goal[frames])
        upper = _below(rig, thigh) & ~_below(rig, shin)
        lower = _below(rig, shin) & ~_below(rig, foot)
        new[np.ix_(frames, np.flatnonzero(upper))] = np.einsum("fab,fjbc->fjac", r1, world[np.ix_(frames, np.flatnonzero(upper))])
        new[np.ix_(frames, np.flatnonzero(lower))] = np.einsum("fab,fjbc->fjac", r2 @ r1, world[np.ix_(frames, np.flatnonzero(lower))])
    local = new.copy()
    for j, p in enumerate(rig.parents):
        if p >= 0:
            local[:, j] = np.swapaxes(new[:, p], -1, -2) @ new[:, j]
    return Clip(joints=clip.joints, rotations=local, translation=clip.translation, frame_time=clip.frame_time,
                name=clip.name)
