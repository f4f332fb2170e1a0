"""A rig's chains, resolved once by role.

The articulated placement lays each chain of the rig along its own skeleton
path; it needs to know, for any naming convention and any number of
segments, which joint is the upper arm, the forearm, the thigh, the shin,
and which joints are twist or roll segments between them. :func:`find_chains`
reads this from the roles (:func:`autorig_warp.io.roles.find_roles`) and the
hierarchy, and, inside a limb, from the joints' name words:

- the upper arm is the first joint below the arms' branch named like one
  (``Arm``, ``upperarm``, ``upper_arm``, ``humerus``); the forearm the first
  after it named like one (``ForeArm``, ``lowerarm``, ``forearm``, ``elbow``);
- the thigh the first joint below the root named like one (``UpLeg``,
  ``thigh``, ``upperleg``, ``femur``); the shin the first after it (``Leg``,
  ``calf``, ``shin``, ``lowerleg``, ``knee``);
- joints named as twist / roll / helper segments never take a role; a limb
  whose names say nothing takes the last two joints before the hand or foot
  (the MotionBuilder and Mixamo shape: upper, middle, end).

Joints before the upper joint are the limb's base (clavicle, hip bone);
joints between the upper joint and the end other than the middle one are
twist segments. A rig whose roles are found but whose chain cannot be
resolved is refused with one line naming the chain.

:func:`template_points` gives the template's joints and end sites with an
end site made for every leaf joint that has none (a JSON rig written by hand).
"""

from __future__ import annotations

import numpy as np

from .errors import FitError, InputError
from .io.roles import _NOT_ROLE, find_roles, name_words
from .types import Chains, Limb, Rig, RigRoles

__all__ = ["find_chains", "limb_line", "template_points", "joint_groups", "GROUPS", "LEAF_RATIO", "TOE_RATIO", "TOE_SHORT",
           "CROWN_ABOVE_SHOULDERS"]

#: A leaf joint without an end site gets one along its parent's direction,
#: this many times its parent bone's length (finger phalanges are about as
#: long as the one before them).
LEAF_RATIO = 1.0
#: ... and a toe directly below the foot this many (the toe is shorter than
#: the foot bone: 0.37 on the bundled template).
TOE_RATIO = 0.4
#: A toe's end site closer to the toe than this many times the foot bone
#: does not reach the end of the toes (the mixamo, game-engine and anny
#: templates: 0.37-0.50; the cmu_mb template's 0.13, 2 cm): it is moved out
#: along its own direction to :data:`TOE_RATIO` times the foot bone. The
#: placement stretches a foot from the ankle to its toe tip onto the body's
#: foot, so a short tip had put the cmu_mb toe base 2.6 % of the height
#: forward.
TOE_SHORT = 0.25
#: A head without an end site: its crown is this many times the hip-to-
#: shoulder height above the shoulders (0.63 on the bundled template).
CROWN_ABOVE_SHOULDERS = 0.63

_UPPER_ARM = {"upperarm", "humerus", "bicep"}
_FOREARM = {"forearm", "lowerarm", "elbow"}
_THIGH = {"thigh", "upleg", "upperleg", "femur"}
_SHIN = {"calf", "shin", "lowerleg", "knee"}
_LOWER = {"fore", "lower", "low"}
_UP = {"up", "upper"}


def _kind(name: str) -> str | None:
    """'upper_arm', 'forearm', 'thigh', 'shin' or None, from a joint's words."""
    words = set(name_words(name)[1])
    if words & _NOT_ROLE:
        return None
    if words & _FOREARM or ("arm" in words and words & _LOWER):
        return "forearm"
    if words & _UPPER_ARM or "arm" in words:
        return "upper_arm"
    if words & _THIGH or ("leg" in words and words & _UP):
        return "thigh"
    if words & _SHIN or "leg" in words:
        return "shin"
    return None


def _path(rig: Rig, joint: int, stop: int) -> list:
    """Joints from ``stop`` (exclusive) down to ``joint`` (inclusive)."""
    out = [joint]
    while out[-1] != stop:
        p = int(rig.parents[out[-1]])
        if p < 0:
            return []
        out.append(p)
    return out[::-1][1:]


def _subtree(rig: Rig, joint: int) -> list:
    """The descendants of ``joint`` (not the joint itself)."""
    return [int(i) for i in rig.subtree(joint) if i != joint]


def _limb(rig: Rig, name: str, top: int, end: int, kinds: tuple) -> Limb:
    """The limb from ``top`` (exclusive: the branch or the root) to ``end``
    (its digits and tip are filled in by :func:`find_chains`)."""
    what = name.replace("_", " ")
    path = _path(rig, end, top)
    if not path:
        raise FitError(
            f"the {what} chain cannot be resolved: {rig.names[end]!r} does not descend from "
            f"{rig.names[top]!r}; pass roles= with a root above both legs and the spine (e.g. root='<pelvis joint>')"
        )
    upper_kind, middle_kind = kinds
    kind = {j: _kind(rig.names[j]) for j in path[:-1]}
    upper = next((j for j in path[:-1] if kind[j] == upper_kind), None)
    middle = None
    if upper is not None:
        middle = next((j for j in path[path.index(upper) + 1:-1] if kind[j] == middle_kind), None)
    if upper is None or middle is None:
        # the names say nothing (or half): the two joints before the end, not
        # counting twist segments or a leg's hip bone
        words = {j: set(name_words(rig.names[j])[1]) for j in path[:-1]}
        eligible = [j for j in path[:-1] if not words[j] & (_NOT_ROLE | {"hip", "hips", "pelvis"})]
        if len(eligible) < 2:
            raise FitError(
                f"the {what} chain cannot be resolved: between {rig.names[top]!r} and {rig.names[end]!r} it has "
                f"{len(eligible)} joint(s), and an upper and a middle joint ({upper_kind.replace('_', ' ')} and "
                f"{middle_kind}) are needed; rename them or give a rig with both"
            )
        upper, middle = eligible[-2], eligible[-1]
    i_up = path.index(upper)
    return Limb(
        base=tuple(path[:i_up]),
        upper=upper,
        middle=middle,
        end=end,
        between=tuple(j for j in path[i_up + 1:-1] if j != middle),
        digits=tuple(_subtree(rig, end)),
    )


def _common_ancestor(rig: Rig, joints) -> int:
    lines = []
    for j in joints:
        line = [int(j)]
        while rig.parents[line[-1]] >= 0:
            line.append(int(rig.parents[line[-1]]))
        lines.append(line[::-1])
    common = -1
    for level in zip(*lines):
        if len(set(level)) != 1:
            break
        common = level[0]
    return common


def find_chains(rig: Rig, roles: RigRoles | None = None) -> Chains:
    """Resolve a rig's chains by role (rules in the module notes).

    Parameters
    ----------
    rig : Rig
    roles : RigRoles, optional
        Default ``rig.roles``, else found by name
        (:func:`~autorig_warp.io.roles.find_roles`).

    Returns
    -------
    Chains
        ``head_tip`` and each limb's ``tip`` index the points of
        :func:`template_points` (joints, then end sites).

    Raises
    ------
    FitError
        A chain the roles do not resolve (a hand that does not descend from
        the spine, an arm or leg of fewer than three joints); the message
        names the chain.
    """
    if not isinstance(rig, Rig):
        raise InputError(f"find_chains() needs a Rig, got {type(rig).__name__}")
    roles = roles or rig.roles or find_roles(rig)
    root = roles.root
    branch = _common_ancestor(rig, [roles.hand_l, roles.hand_r, roles.head])
    if branch < 0 or (branch != root and not _path(rig, branch, root)):
        raise FitError(
            f"the spine chain cannot be resolved: the hands and the head meet at "
            f"{rig.names[branch] if branch >= 0 else 'no joint'!r}, which is not below the root {rig.names[root]!r}"
        )
    spine = tuple(_path(rig, branch, root)) if branch != root else ()
    neck_head = _path(rig, roles.head, branch)
    if not neck_head:
        raise FitError(f"the neck chain cannot be resolved: the head {rig.names[roles.head]!r} is not above {rig.names[branch]!r}")
    above = []
    j = int(rig.parents[root])
    while j >= 0:
        above.append(j)
        j = int(rig.parents[j])
    arms = {s: _limb(rig, f"arm_{s}", branch, getattr(roles, f"hand_{s}"), ("upper_arm", "forearm")) for s in "lr"}
    legs = {s: _limb(rig, f"leg_{s}", root, getattr(roles, f"foot_{s}"), ("thigh", "shin")) for s in "lr"}
    n = len(rig)
    pts = _made_points(rig, roles, [arms["l"].upper, arms["r"].upper], [legs["l"].upper, legs["r"].upper])

    def tip(end: int, digits: tuple) -> int:
        """The point of the end joint's subtree farthest from it: the longest
        finger's tip, the longest toe's (from the root, a little toe's tip
        would win for being out to the side)."""
        cand = [end] + list(digits)
        cand = cand + [c + n for c in cand if np.isfinite(pts[c + n]).all()]
        return int(max(cand, key=lambda c: (np.linalg.norm(pts[c] - pts[end]), -c)))

    limbs = {}
    for key, limb in [(f"arm_{s}", arms[s]) for s in "lr"] + [(f"leg_{s}", legs[s]) for s in "lr"]:
        t = tip(limb.end, limb.digits)
        toe = -1
        if key.startswith("leg") and limb.digits:
            j = t % n if t != limb.end + n else -1
            while j >= 0 and rig.parents[j] != limb.end:
                j = int(rig.parents[j])
            toe = j
        limbs[key] = Limb(limb.base, limb.upper, limb.middle, limb.end, limb.between, limb.digits, t, toe)
    used = set([root] + above + list(spine) + neck_head)
    for limb in limbs.values():
        used |= set(limb.base + limb.between + limb.digits + (limb.upper, limb.middle, limb.end))
    rest = tuple(i for i in range(n) if i not in used)
    head_tip = roles.head + n if np.isfinite(pts[roles.head + n]).all() else roles.head
    return Chains(
        root=root, above=tuple(above[::-1]), spine=spine, branch=branch, neck=tuple(neck_head[:-1]),
        head=roles.head, head_tip=head_tip, rest=rest, **limbs,
    )


def limb_line(rig: Rig, limb: Limb) -> list:
    """The limb's joints from its upper joint down to its end, in order
    (upper, twist segments and middle, end)."""
    line = [limb.end]
    while line[-1] != limb.upper:
        line.append(int(rig.parents[line[-1]]))
    return line[::-1]


def template_points(rig: Rig, chains: Chains | None = None) -> np.ndarray:
    """(2j, 3) float64: the rig's joints, then its end sites, with an end site
    made for each leaf joint that has none (NaN rows for other joints still
    without one).

    A made end site lies along the parent bone's direction, :data:`LEAF_RATIO`
    times its length (:data:`TOE_RATIO` for a toe right below a foot); a toe's
    end site shorter than :data:`TOE_SHORT` times the foot bone is moved out
    along its direction to :data:`TOE_RATIO` times it; a head
    without an end site gets its crown :data:`CROWN_ABOVE_SHOULDERS` times the
    hip-to-shoulder height above the shoulder balls, along the neck's direction
    (even when the head has children: eyes and a jaw are not its top). The
    fitted end sites follow from these (:func:`autorig_warp.place.place_joints`
    ends them where the solid ends).

    Parameters
    ----------
    rig : Rig
    chains : Chains, optional
        Default :func:`find_chains` of the rig.
    """
    chains = chains or find_chains(rig)
    roles = rig.roles or find_roles(rig)
    return _made_points(rig, roles, [chains.arm_l.upper, chains.arm_r.upper], [chains.leg_l.upper, chains.leg_r.upper])


def _made_points(rig: Rig, roles: RigRoles, shoulders: list, hips: list) -> np.ndarray:
    n = len(rig)
    pts = np.vstack([rig.positions, rig.end_sites])
    has_child = np.zeros(n, bool)
    has_child[rig.parents[rig.parents >= 0]] = True
    feet = {roles.foot_l, roles.foot_r}
    for j in range(n):
        p = int(rig.parents[j])
        if has_child[j] or p < 0 or j == roles.head or np.isfinite(pts[j + n]).all():
            continue
        ratio = TOE_RATIO if p in feet else LEAF_RATIO
        pts[j + n] = pts[j] + ratio * (pts[j] - pts[p])
    for j in range(n):  # a toe's end site short of the end of the toes
        p = int(rig.parents[j])
        if p not in feet or has_child[j] or not np.isfinite(pts[j + n]).all():
            continue
        foot, toe = float(np.linalg.norm(pts[j] - pts[p])), pts[j + n] - pts[j]
        reach = float(np.linalg.norm(toe))
        if 0 < reach < TOE_SHORT * foot:
            pts[j + n] = pts[j] + toe * (TOE_RATIO * foot / reach)
    head = roles.head
    if not np.isfinite(pts[head + n]).all():
        y_s = float(np.mean(rig.positions[shoulders, 1]))
        y_h = float(np.mean(rig.positions[hips, 1]))
        crown = y_s + CROWN_ABOVE_SHOULDERS * (y_s - y_h)
        p = int(rig.parents[head])
        d = pts[head] - pts[p] if p >= 0 else np.zeros(3)
        length = float(np.linalg.norm(d))
        # along the neck when it points up (within 60 deg), else straight up
        d = d / length if length > 0 and d[1] > 0.5 * length else np.array([0.0, 1.0, 0.0])
        if crown > pts[head, 1]:
            pts[head + n] = pts[head] + d * (crown - pts[head, 1]) / d[1]
    return pts


#: The joint groups :func:`joint_groups` reports, in order.
GROUPS = ("root", "spine", "neck+head", "shoulders", "arms", "hands", "fingers", "legs", "feet", "toes",
          "twists", "other")


def joint_groups(rig: Rig, chains: Chains | None = None) -> dict:
    """The group of :data:`GROUPS` each joint of a rig falls in, by its chain role.

    ``root`` holds the root and any joint above it (a floor ``Root``);
    ``shoulders`` the arms' bases (clavicles); ``arms`` upper arms and
    forearms; ``legs`` the legs' bases, thighs and shins; ``feet`` the feet
    and the first toe joint; ``twists`` the segments between role joints.

    Returns
    -------
    dict
        Joint name -> group name.
    """
    c = chains or find_chains(rig)
    group = {}

    def put(name: str, joints) -> None:
        for j in joints:
            group[rig.names[j]] = name

    put("root", (c.root, *c.above))
    put("spine", c.spine)
    put("neck+head", (*c.neck, c.head))
    put("other", c.rest)
    for side in "lr":
        arm, leg = getattr(c, f"arm_{side}"), getattr(c, f"leg_{side}")
        put("shoulders", arm.base)
        put("arms", (arm.upper, arm.middle))
        put("hands", (arm.end,))
        put("fingers", arm.digits)
        put("legs", (*leg.base, leg.upper, leg.middle))
        put("toes", leg.digits)
        put("feet", (leg.end,) + ((leg.toe,) if leg.toe >= 0 else ()))
        put("twists", arm.between + leg.between)
    return group
