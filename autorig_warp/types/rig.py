"""The rig records: joints in their rest pose, their roles, and the chains by role."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._base import _frozen_array, _set

__all__ = ["Rig", "RigRoles", "Limb", "Chains", "CHAINS", "ROLE_NAMES"]

#: Chain labels a joint can belong to (see :class:`RigRoles`).
CHAINS = ("spine", "head", "arm_l", "arm_r", "fingers_l", "fingers_r", "leg_l", "leg_r", "other")

#: The six joints every rig must provide for the fit.
ROLE_NAMES = ("root", "head", "hand_l", "hand_r", "foot_l", "foot_r")


@dataclass(frozen=True, eq=False)
class RigRoles:
    """Which joints of a rig play the parts the fit needs.

    Attributes
    ----------
    root, head, hand_l, hand_r, foot_l, foot_r : int
        Joint indices (``head`` is the head joint, ``hand_*`` the wrists,
        ``foot_*`` the ankles). ``_l`` is the character's left (+X).
    chain : tuple of str, length j
        For each joint, one of :data:`CHAINS`.
    """

    root: int
    head: int
    hand_l: int
    hand_r: int
    foot_l: int
    foot_r: int
    chain: tuple

    def __post_init__(self):
        for name in ROLE_NAMES:
            _set(self, name, int(getattr(self, name)))
        chain = tuple(str(c) for c in self.chain)
        bad = sorted(set(chain) - set(CHAINS))
        if bad:
            raise ValueError(f"RigRoles.chain has unknown labels {bad}; expected some of {CHAINS}")
        _set(self, "chain", chain)

    def as_dict(self) -> dict:
        """Role name -> joint index."""
        return {name: getattr(self, name) for name in ROLE_NAMES}


@dataclass(frozen=True, eq=False)
class Rig:
    """An animation rig in its rest pose.

    Attributes
    ----------
    names : tuple of str, length j
        Joint names, unique.
    parents : (j,) int64
        Index of each joint's parent, -1 for the root. Parents come before
        their children.
    positions : (j, 3) float64
        World-space rest positions of the joints.
    end_sites : (j, 3) float64
        World position of each joint's end site (BVH ``End Site``, a leaf
        bone's tail); NaN rows where a joint has none.
    channels : tuple of tuple of str, length j
        BVH channel names of each joint; kept so a BVH round-trips.
    units : str
        Length unit of the positions ("m", "cm", ... or "" when unknown).
    roles : RigRoles or None
        Filled by :func:`autorig_warp.io.roles.find_roles` when known.
    """

    names: tuple
    parents: np.ndarray
    positions: np.ndarray
    end_sites: np.ndarray | None = None
    channels: tuple | None = None
    units: str = ""
    roles: RigRoles | None = None

    def __post_init__(self):
        names = tuple(str(n) for n in self.names)
        _set(self, "names", names)
        j = len(names)
        if len(set(names)) != j:
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"Rig joint names must be unique, repeated: {dup}")
        _set(self, "parents", _frozen_array(self.parents, np.int64, "Rig.parents", (j,)))
        _set(self, "positions", _frozen_array(self.positions, np.float64, "Rig.positions", (j, 3)))
        ends = np.full((j, 3), np.nan) if self.end_sites is None else self.end_sites
        _set(self, "end_sites", _frozen_array(ends, np.float64, "Rig.end_sites", (j, 3)))
        for i, p in enumerate(self.parents):
            if not (-1 <= p < i):
                raise ValueError(
                    f"Rig.parents[{i}] = {p} for joint {names[i]!r}: parents must come before their children (or be -1)"
                )
        if j and (self.parents == -1).sum() != 1:
            raise ValueError(f"Rig must have exactly one root (parent -1), found {(self.parents == -1).sum()}")
        if not np.all(np.isfinite(self.positions)):
            raise ValueError("Rig.positions must be finite")
        if self.channels is None:
            chans = tuple(
                ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
                if p < 0
                else ("Zrotation", "Xrotation", "Yrotation")
                for p in self.parents
            )
        else:
            chans = tuple(tuple(str(c) for c in cs) for cs in self.channels)
            if len(chans) != j:
                raise ValueError(f"Rig.channels must have one entry per joint ({j}), got {len(chans)}")
        _set(self, "channels", chans)
        if self.roles is not None and len(self.roles.chain) != j:
            raise ValueError(f"Rig.roles.chain must have one entry per joint ({j}), got {len(self.roles.chain)}")
        _set(self, "units", str(self.units))

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint called ``name``; ``KeyError`` naming it if absent."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"rig has no joint named {name!r}") from None

    def children(self, i: int) -> list:
        """Indices of the direct children of joint ``i``."""
        return [int(c) for c in np.flatnonzero(self.parents == i)]

    def subtree(self, i: int) -> np.ndarray:
        """(n,) int: joint ``i`` and all its descendants, in rig order (one
        pass: parents come before their children)."""
        inside = np.zeros(len(self), bool)
        inside[i] = True
        for j in range(int(i) + 1, len(self)):
            p = self.parents[j]
            if p >= 0 and inside[p]:
                inside[j] = True
        return np.flatnonzero(inside)

    def replace(self, **changes) -> "Rig":
        """A copy with some fields changed (the record itself stays frozen)."""
        fields = dict(
            names=self.names,
            parents=self.parents,
            positions=self.positions,
            end_sites=self.end_sites,
            channels=self.channels,
            units=self.units,
            roles=self.roles,
        )
        fields.update(changes)
        return Rig(**fields)


def _joints(value, name: str) -> tuple:
    return tuple(int(v) for v in value)


@dataclass(frozen=True, eq=False)
class Limb:
    """One arm or leg of a rig, its joints by role (:mod:`autorig_warp.chains`).

    Attributes
    ----------
    base : tuple of int
        Joints from the trunk down to ``upper``, exclusive: the clavicle
        (and a MakeHuman ``shoulder01``) of an arm, a CMU ``LHipJoint`` or a
        MakeHuman ``pelvis.L`` of a leg; often empty for legs.
    upper, middle, end : int
        Upper arm / forearm / hand, or thigh / shin / foot: the joints at the
        shoulder or hip ball, the elbow or knee, the wrist or ankle.
    between : tuple of int
        Joints between ``upper`` and ``end`` other than ``middle`` (twist and
        roll segments), parents first.
    digits : tuple of int
        Joints below ``end`` (fingers, toes), parents first.
    tip : int
        The limb's far end, an index into the template's points (joints,
        then end sites): the longest finger's tip, the toes' tip.
    toe : int
        The first joint below a foot on the way to ``tip`` (a ``ToeBase``);
        -1 for an arm or a foot without toes.
    """

    base: tuple
    upper: int
    middle: int
    end: int
    between: tuple = ()
    digits: tuple = ()
    tip: int = -1
    toe: int = -1

    def __post_init__(self):
        for name in ("base", "between", "digits"):
            _set(self, name, _joints(getattr(self, name), name))
        for name in ("upper", "middle", "end", "tip", "toe"):
            _set(self, name, int(getattr(self, name)))

    @property
    def core(self) -> tuple:
        """The role joints (base, upper, middle, end, toe), not twists or digits."""
        return self.base + (self.upper, self.middle, self.end) + ((self.toe,) if self.toe >= 0 else ())


@dataclass(frozen=True, eq=False)
class Chains:
    """A rig's chains resolved by role, once, for every stage that lays them.

    Attributes
    ----------
    root : int
        The root role joint (the pelvis).
    above : tuple of int
        Joints above the root (a game-engine ``Root`` on the floor), parents first.
    spine : tuple of int
        Joints from the root (exclusive) to ``branch`` (inclusive), any number.
    branch : int
        Where the arms and the neck leave the spine (the common ancestor of the
        hands and the head); the root itself when the spine is empty.
    neck : tuple of int
        Joints between ``branch`` and ``head``, exclusive, any number.
    head : int
    head_tip : int
        The top of the head, an index into the template's points (joints,
        then end sites).
    arm_l, arm_r, leg_l, leg_r : Limb
    rest : tuple of int
        Every other joint (below the head: eyes, jaw; helpers elsewhere).
    """

    root: int
    above: tuple
    spine: tuple
    branch: int
    neck: tuple
    head: int
    head_tip: int
    arm_l: Limb
    arm_r: Limb
    leg_l: Limb
    leg_r: Limb
    rest: tuple = ()

    def __post_init__(self):
        for name in ("above", "spine", "neck", "rest"):
            _set(self, name, _joints(getattr(self, name), name))
        for name in ("root", "branch", "head", "head_tip"):
            _set(self, name, int(getattr(self, name)))

    @property
    def limbs(self) -> dict:
        """Name ("arm_l", ...) -> Limb."""
        return {"arm_l": self.arm_l, "arm_r": self.arm_r, "leg_l": self.leg_l, "leg_r": self.leg_r}

    @property
    def core(self) -> tuple:
        """The role joints: root, spine, neck, head and each limb's
        :attr:`Limb.core` (not twists, digits, helpers or a floor root)."""
        out = (self.root,) + self.spine + self.neck + (self.head,)
        for limb in self.limbs.values():
            out += limb.core
        return out
