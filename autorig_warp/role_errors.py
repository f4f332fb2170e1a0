"""Joint errors between rigs whose joint names differ: an artist's skeleton
against a fitted template, compared by role (head, hands, feet, and the
shoulders, elbows, hips and knees above them).

:func:`evaluate_roles` is what ``benchmarks/bench_real.py``, the batch's
joint error for an artist's skeleton and the tests of artist characters use;
:func:`~autorig_warp.evaluate.evaluate` compares rigs joint by joint, by name.
"""

from __future__ import annotations

import numpy as np

from .types import Rig

__all__ = ["ROLE_JOINTS", "role_positions", "evaluate_roles"]


#: Joints compared across rigs with different names: the role joints and the
#: joints one and two above the hands and feet (elbow, shoulder; knee, hip).
ROLE_JOINTS = (
    "root", "head", "shoulder_l", "elbow_l", "hand_l", "shoulder_r", "elbow_r", "hand_r",
    "hip_l", "knee_l", "foot_l", "hip_r", "knee_r", "foot_r",
)


def role_positions(rig: Rig) -> dict:
    """Positions of :data:`ROLE_JOINTS` in a rig, from its roles (found by
    name when the rig has none; ``InputError`` when they cannot be).

    Shoulders, elbows, hips and knees are the chains' upper and middle
    joints (:func:`~autorig_warp.chains.find_chains`), so twist segments do
    not stand in for them; a rig whose chains do not resolve takes the
    joints named like an upper arm and forearm (thigh and shin) on that
    side, and failing those the joints one and two above the hands and feet
    (a foot parented to an IK or floor joint has no knee above it)."""
    from .chains import find_chains
    from .errors import FitError
    from .io.roles import find_roles

    roles = rig.roles or find_roles(rig)
    out = {name: rig.positions[getattr(roles, name)] for name in ("root", "head", "hand_l", "hand_r", "foot_l", "foot_r")}
    try:
        chains = find_chains(rig, roles)
    except FitError:
        chains = None
    for side in ("l", "r"):
        for end, mid, top, limb in (("hand", "elbow", "shoulder", "arm"), ("foot", "knee", "hip", "leg")):
            if chains is not None:
                lb = getattr(chains, f"{limb}_{side}")
                out[f"{mid}_{side}"], out[f"{top}_{side}"] = rig.positions[lb.middle], rig.positions[lb.upper]
                continue
            named = _named_limb(rig, side, ("upper_arm", "forearm") if limb == "arm" else ("thigh", "shin"))
            if len(named) == 2:
                out[f"{top}_{side}"], out[f"{mid}_{side}"] = rig.positions[named[0]], rig.positions[named[1]]
                continue
            j = int(rig.parents[getattr(roles, f"{end}_{side}")])
            if j >= 0:
                out[f"{mid}_{side}"] = rig.positions[j]
                k = int(rig.parents[j])
                if k >= 0:
                    out[f"{top}_{side}"] = rig.positions[k]
    return out


def _named_limb(rig: Rig, side: str, kinds: tuple) -> list:
    """The first joint (in rig order, nearest the root) of each of ``kinds``
    on ``side``, by name (:func:`~autorig_warp.chains._kind`); fewer when a
    kind has no joint, or when the lower one is not below the upper."""
    from .chains import _kind
    from .io.roles import name_words

    found = {}
    for j, name in enumerate(rig.names):
        kind = _kind(name)
        if kind in kinds and kind not in found and name_words(name)[0] == side:
            found[kind] = j
    if len(found) < len(kinds):
        return []
    upper, lower = (found[k] for k in kinds)
    k = int(rig.parents[lower])
    while k >= 0 and k != upper:
        k = int(rig.parents[k])
    return [upper, lower] if k == upper else []


def evaluate_roles(fitted, truth, *, height: float) -> dict:
    """Distance (% of ``height``) between the role joints of two rigs whose
    joint names differ (an artist's skeleton against a fitted template).

    Returns
    -------
    dict
        Role name (:data:`ROLE_JOINTS`) -> percent, for the roles both rigs have.
    """
    from .evaluate import _as_rig  # evaluate re-exports this module's names

    a = role_positions(_as_rig(fitted, "fitted"))
    b = role_positions(_as_rig(truth, "truth"))
    return {r: float(100 * np.linalg.norm(a[r] - b[r]) / height) for r in ROLE_JOINTS if r in a and r in b}
