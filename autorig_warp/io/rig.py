"""Load and save rigs: BVH (:mod:`autorig_warp.io.bvh`) and a small JSON form.

The JSON form holds world-space rest positions::

    {"units": "m",
     "joints": [{"name": "Hips", "parent": null, "position": [x, y, z]},
                {"name": "Spine", "parent": "Hips", "position": [x, y, z],
                 "end_site": [x, y, z]}, ...],
     "roles": {"root": "Hips", ...}}            # optional

Read also: a per-joint ``"tail"`` (the bone tail; used as the end site of a
leaf joint, since a non-leaf tail is its child's head), optional per-joint
``"channels"``, and the project's ground-truth body files, whose top-level
``"joints"`` is the mixamo rig and ``"rigs"`` holds named rigs (``rig=``
selects one). Joints may be listed in any order; they are reordered so that
parents come first, keeping the file's order otherwise.
"""

from __future__ import annotations

import heapq
import json
import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..types import Rig
from .atomic import atomic_path, existing_file
from .bvh import format_bvh, read_bvh
from .roles import find_roles

__all__ = ["load_rig", "save_rig", "rig_from_json", "rig_to_json", "RIG_SUFFIXES"]

#: File suffixes :func:`load_rig` and :func:`save_rig` handle.
RIG_SUFFIXES = (".bvh", ".json")


def load_rig(path, *, roles: dict | None = None, rig: str | None = None) -> Rig:
    """Read a rig's rest pose and find its roles.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.bvh`` or ``.json`` file.
    roles : dict, optional
        ``{role name: joint name}`` for some of :data:`~autorig_warp.types.ROLE_NAMES`,
        overriding detection (see :func:`~autorig_warp.io.roles.find_roles`).
        Without it, roles saved in a JSON file's ``"roles"`` are used.
    rig : str, optional
        For a JSON file with a ``"rigs"`` table (the bundled body files), the
        rig to read, e.g. ``"game_engine"``; without it the top-level ``"joints"``.

    Returns
    -------
    Rig
        ``positions`` (j, 3) world-space rest positions, parents before
        children. ``roles`` is set when they could be found and None when not
        (:func:`~autorig_warp.io.roles.find_roles` then gives the reason).

    Raises
    ------
    InputError
        Missing or unreadable file, unknown suffix, a malformed rig (the
        message names the file and the joint or line), ``rig=`` not in the
        file, or explicit ``roles`` that name unknown roles or joints, or
        leave roles that cannot be found.
    """
    path = existing_file(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        if rig is not None:
            raise InputError(f"{path}: rig={rig!r} selects a rig inside a JSON body file; a BVH file holds one rig")
        result, file_roles = read_bvh(path), None
    elif suffix == ".json":
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: cannot read: {exc}") from None
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
        result, file_roles = _rig_and_roles(data, rig=rig, label=str(path))
    else:
        raise InputError(f"{path}: unknown rig format {path.suffix!r}; expected one of {', '.join(RIG_SUFFIXES)}")

    explicit = roles if roles is not None else file_roles
    if explicit is None:
        try:
            found = find_roles(result)
        except InputError:
            # the fit calls find_roles again and reports what is missing
            found = None
    else:
        try:
            found = find_roles(result, roles=explicit)
        except InputError as exc:
            raise InputError(f"{path}: {exc}") from None
    return result.replace(roles=found)


def save_rig(rig: Rig, path) -> Path:
    """Write a rig to ``.bvh`` or ``.json``, atomically.

    The text goes to a temporary file in the same folder, which then replaces
    ``path`` (``os.replace``), so a failure leaves no half-written file.

    Parameters
    ----------
    rig : Rig
    path : str or os.PathLike
        Its suffix picks the format. The folder must exist.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    InputError
        Not a Rig, unknown suffix, missing folder, or a rig the format cannot
        hold (see :func:`~autorig_warp.io.bvh.format_bvh`).
    """
    if not isinstance(rig, Rig):
        raise InputError(f"save_rig expects a Rig, got {type(rig).__name__}")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        text = format_bvh(rig)
    elif suffix == ".json":
        text = json.dumps(rig_to_json(rig), indent=1) + "\n"
    else:
        raise InputError(f"{path}: unknown rig format {path.suffix!r}; expected one of {', '.join(RIG_SUFFIXES)}")
    folder = path.parent
    if not folder.is_dir():
        raise InputError(f"{path}: the folder {folder} does not exist")
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    return path


def rig_to_json(rig: Rig) -> dict:
    """The JSON form of a rig (see the module notes); floats are written exactly.

    Parameters
    ----------
    rig : Rig

    Returns
    -------
    dict
        ``units``, ``joints`` (name, parent name or None, position, and
        ``end_site`` / ``channels`` where the joint has them), and ``roles``
        (role name -> joint name) when the rig has roles.
    """
    default = Rig(names=rig.names, parents=rig.parents, positions=rig.positions).channels
    joints = []
    for i, name in enumerate(rig.names):
        p = int(rig.parents[i])
        joint = {"name": name, "parent": rig.names[p] if p >= 0 else None, "position": [float(v) for v in rig.positions[i]]}
        if np.all(np.isfinite(rig.end_sites[i])):
            joint["end_site"] = [float(v) for v in rig.end_sites[i]]
        if rig.channels[i] != default[i]:
            joint["channels"] = list(rig.channels[i])
        joints.append(joint)
    out = {"units": rig.units, "joints": joints}
    if rig.roles is not None:
        out["roles"] = {k: rig.names[v] for k, v in rig.roles.as_dict().items()}
    return out


def rig_from_json(data, *, rig: str | None = None, label: str = "<json>") -> Rig:
    """A :class:`Rig` from the JSON form, already parsed (roles not attached).

    Parameters
    ----------
    data : dict
        See the module notes.
    rig : str, optional
        Key in ``data["rigs"]`` to read instead of the top-level joints.
    label : str
        Used in messages (the file path).

    Returns
    -------
    Rig
    """
    return _rig_and_roles(data, rig=rig, label=label)[0]


def _rig_and_roles(data, *, rig, label) -> tuple:
    if not isinstance(data, dict):
        raise InputError(f"{label}: expected a JSON object with a 'joints' list, got a {type(data).__name__}")
    units = data.get("units", "")
    source, where = data, "'joints'"
    if rig is not None:
        rigs = data.get("rigs")
        if not isinstance(rigs, dict):
            raise InputError(f"{label}: rig={rig!r} given but the file has no 'rigs' table")
        if rig not in rigs:
            raise InputError(f"{label}: no rig {rig!r} in 'rigs'; the file has {sorted(rigs)}")
        source, where = rigs[rig], f"'rigs.{rig}.joints'"
        if not isinstance(source, dict):
            raise InputError(f"{label}: 'rigs.{rig}' must be an object with 'joints', got {type(source).__name__}")
        units = source.get("units", units)
    joints = source.get("joints")
    if not isinstance(joints, list) or not joints:
        raise InputError(f"{label}: {where} must be a non-empty list of joints, got {type(joints).__name__}")
    file_roles = source.get("roles")
    if file_roles is not None and not isinstance(file_roles, dict):
        raise InputError(f"{label}: 'roles' must map role names to joint names, got {type(file_roles).__name__}")
    if not isinstance(units, str):
        raise InputError(f"{label}: 'units' must be a string such as 'm' or 'cm', got {units!r}")

    names, parent_names, positions, ends, tails, channels = [], [], [], [], [], []
    for k, joint in enumerate(joints):
        at = f"{label}: {where}[{k}]"
        if not isinstance(joint, dict):
            raise InputError(f"{at} must be an object with name, parent, position; got {type(joint).__name__}")
        name = joint.get("name")
        if not isinstance(name, str) or not name:
            raise InputError(f"{at}: 'name' must be a non-empty string, got {name!r}")
        at = f"{at} ({name!r})"
        if name in names:
            raise InputError(f"{at}: joint name {name!r} is used twice; names must be unique")
        parent = joint.get("parent")
        if parent is not None and not isinstance(parent, str):
            raise InputError(f"{at}: 'parent' must be a joint name or null, got {parent!r}")
        if "position" not in joint:
            raise InputError(f"{at}: missing 'position' [x, y, z]")
        names.append(name)
        parent_names.append(parent)
        positions.append(_vec3(joint["position"], f"{at}: 'position'"))
        ends.append(_vec3(joint["end_site"], f"{at}: 'end_site'") if joint.get("end_site") is not None else None)
        tails.append(_vec3(joint["tail"], f"{at}: 'tail'") if joint.get("tail") is not None else None)
        chans = joint.get("channels")
        if chans is not None and (not isinstance(chans, list) or not all(isinstance(c, str) for c in chans)):
            raise InputError(f"{at}: 'channels' must be a list of channel names, got {chans!r}")
        channels.append(chans)

    order = _parents_first(names, parent_names, label)
    index = {names[k]: i for i, k in enumerate(order)}
    parents = [index[parent_names[k]] if parent_names[k] is not None else -1 for k in order]
    has_child = {p for p in parent_names if p is not None}
    end_sites = np.full((len(order), 3), np.nan)
    for i, k in enumerate(order):
        if ends[k] is not None:
            end_sites[i] = ends[k]
        elif tails[k] is not None and names[k] not in has_child:
            # a leaf bone's tail is where BVH puts its End Site
            end_sites[i] = tails[k]
    chans = None
    if any(c is not None for c in channels):
        default = Rig(names=[names[k] for k in order], parents=parents, positions=np.zeros((len(order), 3))).channels
        chans = [channels[k] if channels[k] is not None else default[i] for i, k in enumerate(order)]
    try:
        result = Rig(
            names=[names[k] for k in order],
            parents=parents,
            positions=[positions[k] for k in order],
            end_sites=end_sites,
            channels=chans,
            units=units,
        )
    except ValueError as exc:
        raise InputError(f"{label}: {exc}") from None
    return result, file_roles


def _vec3(value, what: str) -> list:
    ok = isinstance(value, (list, tuple)) and len(value) == 3
    ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok:
        raise InputError(f"{what} must be 3 finite numbers [x, y, z], got {value!r}")
    return [float(v) for v in value]


def _parents_first(names: list, parent_names: list, label: str) -> list:
    """Indices of the joints in an order where parents come first.

    Kahn's topological sort, always taking the smallest file index that is
    ready, so a file already in parents-first order keeps its order.
    """
    known = set(names)
    missing = [(n, p) for n, p in zip(names, parent_names) if p is not None and p not in known]
    if missing:
        shown = ", ".join(f"{n!r} -> {p!r}" for n, p in missing[:5])
        raise InputError(f"{label}: {len(missing)} joints name a parent that is not in the file: {shown}")
    roots = [n for n, p in zip(names, parent_names) if p is None]
    if len(roots) != 1:
        raise InputError(
            f"{label}: expected exactly one root joint (parent null), found {len(roots)}"
            + (f": {roots[:10]}" if roots else "")
        )
    index = {n: k for k, n in enumerate(names)}
    children = [[] for _ in names]
    for k, p in enumerate(parent_names):
        if p is not None:
            children[index[p]].append(k)
    ready = [index[roots[0]]]
    order = []
    while ready:
        k = heapq.heappop(ready)
        order.append(k)
        for c in children[k]:
            heapq.heappush(ready, c)
    if len(order) != len(names):
        stuck = sorted(set(range(len(names))) - set(order))
        raise InputError(
            f"{label}: the parent links of {[names[k] for k in stuck[:10]]} form a cycle (not reachable from root {roots[0]!r})"
        )
    return order
