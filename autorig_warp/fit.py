"""§5 Scale and adjustment of joints.

§5.1 scales the rig in parts so that its root and its five limb ends land on
the skeleton's; §5.2 then moves every other joint to the nearest skeleton voxel.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .io.roles import find_roles
from .types import Landmarks, Rig, RigRoles, SkeletonGraph, SkeletonVoxels

__all__ = ["scale_in_parts", "adjust_joints", "rig_ends", "LIMBS"]

#: The four limb boxes of §5.1 (root to limb end), with the chains whose
#: joints go with each limb when they lie in its box.
LIMBS = {
    "hand_l": ("arm_l", "fingers_l"),
    "hand_r": ("arm_r", "fingers_r"),
    "foot_l": ("leg_l",),
    "foot_r": ("leg_r",),
}


def rig_ends(rig: Rig, roles: RigRoles | None = None) -> dict:
    """The rig's five end nodes, matched to the skeleton's end points (§4.4).

    For the head, hands and feet this is the point of the role joint's subtree
    (joints and end sites) farthest from the root joint: the top of the head,
    the tip of the longest finger, the tip of the toes. The skeleton's end
    points lie at the same extremities of the body.

    Returns
    -------
    dict
        Role name -> index into ``np.vstack([rig.positions, rig.end_sites])``
        (an index >= len(rig) is an end site); "root" is the root joint.
    """
    roles = roles or rig.roles or find_roles(rig)
    pts = np.vstack([rig.positions, rig.end_sites])
    root = rig.positions[roles.root]
    ends = {"root": roles.root}
    for role in ("head", "hand_l", "hand_r", "foot_l", "foot_r"):
        sub = rig.subtree(getattr(roles, role))
        cand = np.concatenate([sub, sub + len(rig)])
        cand = cand[np.isfinite(pts[cand]).all(axis=1)]
        ends[role] = int(cand[np.argmax(np.linalg.norm(pts[cand] - root, axis=1))])
    return ends


def _box_factors(a0, a1, b0, b1, eps: float) -> np.ndarray:
    """Per-axis scale factors dB / (dA + eps) of a box from corner 0 to 1 (§5.1).

    Signed extents: a box whose rig and skeleton extents point opposite ways
    along an axis gets a negative factor, which mirrors its joints on that axis;
    that can only come from a wrong correspondence, and the paper's formula
    does not guard against it, so neither do we."""
    da = np.asarray(a1) - np.asarray(a0)
    db = np.asarray(b1) - np.asarray(b0)
    return db / (da + np.where(da >= 0, eps, -eps))


def scale_in_parts(rig: Rig, landmarks: Landmarks, *, eps: float | None = None, margin: float = 0.05) -> Rig:
    """Scale the rig in five boxes so its root and limb ends fit the skeleton (§5.1).

    Four boxes run from the root to each hand and foot end, one pair for the
    rig (A) and one for the skeleton (B); each gives per-axis factors
    ``dB / (dA + eps)``. A joint lying in a limb box (grown by ``margin`` x the
    rig's height on every side, since the boxes of a T-pose are flat) is scaled
    by that box's factors about the root: ``p' = root_B + f * (p - root_A)``.
    A joint takes a limb box only when it belongs to that limb's chain: the
    spine lies inside both arm boxes of a T-pose, and the paper does not say
    which would win, so it takes the symmetric whole-body box instead. Fingers
    and toes always go with their hand or foot. The head and neck are treated
    separately, as the paper says: they are scaled by a sixth box from the root
    to the head end. Every other joint (spine, hips) is scaled by the fifth,
    whole-body box, whose factors are the mean of the four limb boxes' factors.
    End sites move with their joint's box.

    Parameters
    ----------
    rig : Rig
        The template rig, with roles (found by name when missing).
    landmarks : Landmarks
        Root and limb ends on the skeleton (§4.4).
    eps : float, optional
        The paper's epsilon, guarding the division for boxes that are flat
        along an axis. Default: 1e-3 x the rig's height.
    margin : float
        Box growth for the inside test, as a fraction of the rig's height.

    Returns
    -------
    Rig
        The scaled rig (same names, parents and roles).
    """
    if not isinstance(rig, Rig):
        raise InputError(f"scale_in_parts() needs a Rig, got {type(rig).__name__}")
    if not isinstance(landmarks, Landmarks):
        raise InputError(f"scale_in_parts() needs Landmarks, got {type(landmarks).__name__}")
    roles = rig.roles or find_roles(rig)
    pts = np.vstack([rig.positions, rig.end_sites])
    ends = {role: pts[i] for role, i in rig_ends(rig, roles).items()}
    finite = np.isfinite(pts).all(axis=1)
    height = float(np.ptp(pts[finite, 1]))
    eps = 1e-3 * height if eps is None else float(eps)
    root_a, root_b = ends["root"], landmarks.root

    factors = {}
    for role in list(LIMBS) + ["head"]:
        factors[role] = _box_factors(root_a, ends[role], root_b, getattr(landmarks, role), eps)
    body = np.mean([factors[r] for r in LIMBS], axis=0)

    grow = margin * height
    chain = np.array(roles.chain)
    box_of = np.full(len(rig), "body", dtype=object)
    for role, chains in LIMBS.items():
        lo = np.minimum(root_a, ends[role]) - grow
        hi = np.maximum(root_a, ends[role]) + grow
        inside = np.all((rig.positions >= lo) & (rig.positions <= hi), axis=1)
        box_of[inside & np.isin(chain, chains)] = role
        # fingers and toes go with their hand or foot wherever they lie
        box_of[rig.subtree(getattr(roles, role))] = role
    box_of[chain == "head"] = "head"
    box_of[roles.root] = "body"

    f = np.array([body if b == "body" else factors[b] for b in box_of])
    positions = root_b + f * (rig.positions - root_a)
    end_sites = root_b + f * (rig.end_sites - root_a)
    return rig.replace(positions=positions, end_sites=end_sites, roles=roles)


def _skeleton_points(skeleton) -> np.ndarray:
    if isinstance(skeleton, SkeletonGraph):
        return skeleton.positions
    if isinstance(skeleton, SkeletonVoxels):
        return skeleton.points
    raise InputError(f"adjust_joints() needs a SkeletonGraph or SkeletonVoxels, got {type(skeleton).__name__}")


def adjust_joints(rig: Rig, skeleton, *, keep=None) -> Rig:
    """Move each remaining joint to the nearest skeleton voxel centre (§5.2).

    The paper grows a sphere around the joint one voxel at a time until it
    holds a skeleton voxel; a nearest-neighbour query (a KD-tree over the
    voxel centres) returns the same voxel, or one at the same distance.
    A joint inside a skeleton voxel goes to that voxel's centre, which is also
    its nearest centre. End sites move with their joint.

    Parameters
    ----------
    rig : Rig
        The rig after :func:`scale_in_parts`.
    skeleton : SkeletonGraph or SkeletonVoxels
        The points to snap to (a graph gives its main component only).
    keep : sequence of int, optional
        Joints that stay where they are. Default: the root, which scaling
        already put on the gravity centre.

    Returns
    -------
    Rig
    """
    from scipy.spatial import cKDTree

    if not isinstance(rig, Rig):
        raise InputError(f"adjust_joints() needs a Rig, got {type(rig).__name__}")
    pts = _skeleton_points(skeleton)
    if len(pts) == 0:
        raise InputError("adjust_joints(): the skeleton is empty")
    roles = rig.roles or find_roles(rig)
    keep = {roles.root} if keep is None else {int(k) for k in keep}
    _, nearest = cKDTree(pts).query(rig.positions)
    moved = rig.positions.copy()
    mask = np.ones(len(rig), bool)
    mask[list(keep)] = False
    moved[mask] = pts[nearest[mask]]
    end_sites = rig.end_sites + (moved - rig.positions)
    return rig.replace(positions=moved, end_sites=end_sites, roles=roles)
