"""Joint error of a fitted rig against a ground-truth rig, and a naive baseline.

The measure is the one the project reports: for every joint present in both
rigs (matched by name), the Euclidean distance between the fitted and the true
rest position, as a percentage of the body's height. The summary number is the
mean over the 22 core joints of a Mixamo-style body rig (:data:`CORE_JOINTS`:
spine, neck, head, arms down to the wrists, legs down to the toes); fingers
are left out of it because a curve skeleton at R = 100-200 has no fingers to
place them on, so they follow the hand.

Names are matched after dropping a Mixamo namespace prefix
(``mixamorig:``, ``mixamorig_``, ``mixamorig1:``, and generally ``mixamorig``
followed by optional digits and ``:`` or ``_``); a name without a prefix
matches the same name with one (``Hips`` = ``mixamorig:Hips``). Apart from the
prefix, names are compared exactly, case included.

The naive baseline (:func:`naive_baseline`) is the "single scale factor"
solution the paper sets itself against (§5): the template scaled uniformly by
the height ratio, standing on the mesh's floor, centred on the mesh. A fit
that does not beat it is not worth its stages.

Examples
--------
>>> from autorig_warp.data import data_path
>>> truth = data_path("dev00_male_avg_T.json")
>>> errors = evaluate_files(truth, truth)
>>> errors.core_mean
0.0
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .types import Rig

__all__ = [
    "CORE_JOINTS",
    "JointErrors",
    "FolderErrors",
    "evaluate",
    "evaluate_files",
    "evaluate_folder",
    "naive_baseline",
    "format_report",
    "canonical_name",
    "recorded_height",
    "mean_by_joint",
    "ROLE_JOINTS",
    "role_positions",
    "evaluate_roles",
]

#: The 22 joints of the core mean, without namespace prefix.
CORE_JOINTS = ("Hips", "Spine", "Spine1", "Spine2", "Neck", "Head") + tuple(
    side + part
    for side in ("Left", "Right")
    for part in ("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot", "ToeBase")
)

_PREFIX = re.compile(r"^mixamorig\d*[:_]")

#: How many of the worst joints a report lists.
WORST = 5


def canonical_name(name: str) -> str:
    """The joint name without its Mixamo namespace prefix.

    >>> canonical_name("mixamorig1:LeftArm"), canonical_name("mixamorig_Hips"), canonical_name("Neck")
    ('LeftArm', 'Hips', 'Neck')
    """
    return _PREFIX.sub("", name, count=1)


@dataclass(frozen=True, eq=False)
class JointErrors:
    """Per-joint distances between a fitted rig and the ground truth.

    Attributes
    ----------
    names : tuple of str, length k
        Matched joints, prefix dropped (:func:`canonical_name`), in the truth's order.
    distance : (k,) float64
        Distance fitted - true, in the rigs' units.
    percent : (k,) float64
        ``100 * distance / height``.
    height : float
        The body height the percentages refer to, in the rigs' units.
    height_source : str
        Where ``height`` came from: ``"argument"``, ``"file"`` (the truth
        JSON's ``"height"``) or ``"joint extent"`` (see :func:`evaluate`).
    units : str
        Length unit of the rigs ("" when unknown).
    core : tuple of str
        The :data:`CORE_JOINTS` that matched.
    core_missing : tuple of str
        The :data:`CORE_JOINTS` that did not (absent from either rig).
    fitted_only, truth_only : tuple of str
        Joint names (as written in each rig) without a partner in the other.
    label : str
        What was compared (a body name or file), for reports.
    """

    names: tuple
    distance: np.ndarray
    percent: np.ndarray
    height: float
    height_source: str
    units: str = ""
    core: tuple = ()
    core_missing: tuple = ()
    fitted_only: tuple = ()
    truth_only: tuple = ()
    label: str = ""

    def __post_init__(self):
        for name in ("distance", "percent"):
            arr = np.array(getattr(self, name), dtype=np.float64, copy=True)
            if arr.shape != (len(self.names),):
                raise ValueError(f"JointErrors.{name} must have shape ({len(self.names)},), got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def core_mean(self) -> float:
        """Mean % of height over the matched core joints (NaN when none matched)."""
        return self._mean(self.core)

    @property
    def mean(self) -> float:
        """Mean % of height over every matched joint."""
        return float(self.percent.mean())

    @property
    def max(self) -> float:
        """Largest % of height over every matched joint."""
        return float(self.percent.max())

    @property
    def max_joint(self) -> str:
        """The joint with the largest error."""
        return self.names[int(np.argmax(self.percent))]

    def worst(self, n: int = WORST, *, core_only: bool = False) -> list:
        """The ``n`` joints with the largest error, as ``(name, percent)``, worst first."""
        pairs = self.by_joint(core_only=core_only).items()
        return sorted(pairs, key=lambda kv: -kv[1])[:n]

    def by_joint(self, *, core_only: bool = False) -> dict:
        """Joint name (prefix dropped) -> % of height."""
        keep = set(self.core) if core_only else set(self.names)
        return {n: float(p) for n, p in zip(self.names, self.percent) if n in keep}

    def _mean(self, names) -> float:
        if not names:
            return float("nan")
        index = {n: i for i, n in enumerate(self.names)}
        return float(np.mean([self.percent[index[n]] for n in names]))


@dataclass(frozen=True, eq=False)
class FolderErrors:
    """:class:`JointErrors` of many bodies.

    Attributes
    ----------
    bodies : dict
        Body name -> :class:`JointErrors`, sorted by name.
    missing : tuple of str
        Ground-truth bodies that have no fitted rig.
    unmatched : tuple of str
        Fitted rigs that have no ground-truth file.
    """

    bodies: dict
    missing: tuple = ()
    unmatched: tuple = ()

    @property
    def core_mean(self) -> float:
        """Mean over bodies of each body's core mean (% of height)."""
        return float(np.nanmean([e.core_mean for e in self.bodies.values()]))

    @property
    def mean(self) -> float:
        """Mean over bodies of each body's all-joint mean (% of height)."""
        return float(np.mean([e.mean for e in self.bodies.values()]))

    @property
    def max(self) -> float:
        """Largest single-joint error over every body (% of height)."""
        return float(max(e.max for e in self.bodies.values()))

    def by_joint(self, *, core_only: bool = True) -> dict:
        """Joint -> mean % of height over the bodies that have it (see :func:`mean_by_joint`)."""
        return mean_by_joint(self.bodies.values(), core_only=core_only)


def mean_by_joint(errors, *, core_only: bool = True) -> dict:
    """Mean error of each joint over several bodies, worst first.

    Parameters
    ----------
    errors : iterable of JointErrors
    core_only : bool
        Only the :data:`CORE_JOINTS`.

    Returns
    -------
    dict
        Joint name (prefix dropped) -> mean % of height over the bodies where
        it matched, ordered from the largest mean to the smallest.
    """
    values: dict = {}
    for e in errors:
        for name, pct in e.by_joint(core_only=core_only).items():
            values.setdefault(name, []).append(pct)
    means = {name: float(np.mean(v)) for name, v in values.items()}
    return dict(sorted(means.items(), key=lambda kv: -kv[1]))


# ---------------------------------------------------------------------------
# evaluation


def _as_rig(value, what: str) -> Rig:
    if isinstance(value, Rig):
        return value
    rig = getattr(value, "rig", None)  # a FitResult
    if isinstance(rig, Rig):
        return rig
    raise InputError(f"evaluate: {what} must be a Rig (or a FitResult), got {type(value).__name__}")


def _canonical_index(rig: Rig, what: str) -> dict:
    index: dict = {}
    for i, name in enumerate(rig.names):
        key = canonical_name(name)
        if key in index:
            raise InputError(
                f"evaluate: the {what} rig has joints {rig.names[index[key]]!r} and {name!r}, "
                f"which are the same joint {key!r} once the mixamorig prefix is dropped"
            )
        index[key] = i
    return index


def _points(rig: Rig) -> np.ndarray:
    ends = rig.end_sites[np.all(np.isfinite(rig.end_sites), axis=1)]
    return np.concatenate([rig.positions, ends])


def evaluate(fitted, truth, *, height: float | None = None, label: str = "") -> JointErrors:
    """Distance of each fitted joint to its ground-truth position, in % of height.

    Parameters
    ----------
    fitted : Rig or FitResult
        The rig to judge (a FitResult's ``rig``).
    truth : Rig
        The ground truth, in the same frame and units.
    height : float, optional
        The body height the percentages refer to. Without it, the vertical
        extent of ``truth``'s joints and end sites, which is shorter than the
        body (the head's end site is below the crown, the lowest end site
        above the floor) and so makes percentages larger; pass the body's
        real height when it is known (:func:`evaluate_files` reads the truth
        file's ``"height"``).
    label : str
        Name used in reports.

    Returns
    -------
    JointErrors
        Per joint, the mean over the core joints that matched, the mean over
        every matched joint, the maximum, the worst joints, and the names that
        did not match. A core joint missing from either rig is left out of the
        core mean (which is then the mean over fewer joints) and listed in
        ``core_missing``; the core mean is NaN when no core joint matched.

    Raises
    ------
    InputError
        ``fitted`` or ``truth`` is not a Rig; no joint names match; two
        joints of one rig differ only by prefix; the rigs state different
        units; ``height`` is not a positive finite number.
    """
    return _evaluate(fitted, truth, height, "argument", label)


def _evaluate(fitted, truth, height, source: str, label: str) -> JointErrors:
    fitted = _as_rig(fitted, "fitted")
    truth = _as_rig(truth, "truth")
    if fitted.units and truth.units and fitted.units != truth.units:
        raise InputError(
            f"evaluate: the fitted rig is in {fitted.units!r} and the truth in {truth.units!r}; convert one first"
        )
    fit_index = _canonical_index(fitted, "fitted")
    truth_index = _canonical_index(truth, "truth")
    names = tuple(n for n in truth_index if n in fit_index)
    if not names:
        raise InputError(
            f"evaluate: no joint names match between the fitted rig ({list(fitted.names[:4])}...) "
            f"and the truth ({list(truth.names[:4])}...); names are compared without the mixamorig prefix"
        )
    if height is None:
        ys = _points(truth)[:, 1]
        value, source = float(ys.max() - ys.min()), "joint extent"
        if not value > 0:
            raise InputError("evaluate: the truth joints span no height; pass height= (the body's height)")
    else:
        value = height
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"evaluate: height must be a positive number, got {height!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise InputError(f"evaluate: height must be a positive finite number, got {value!r} ({source})")
    fi = np.array([fit_index[n] for n in names])
    ti = np.array([truth_index[n] for n in names])
    distance = np.linalg.norm(fitted.positions[fi] - truth.positions[ti], axis=1)
    matched = set(names)
    return JointErrors(
        names=names,
        distance=distance,
        percent=100.0 * distance / value,
        height=value,
        height_source=source,
        units=truth.units or fitted.units,
        core=tuple(n for n in CORE_JOINTS if n in matched),
        core_missing=tuple(n for n in CORE_JOINTS if n not in matched),
        fitted_only=tuple(fitted.names[i] for n, i in fit_index.items() if n not in matched),
        truth_only=tuple(truth.names[i] for n, i in truth_index.items() if n not in matched),
        label=label,
    )


def recorded_height(path) -> float | None:
    """The ``"height"`` a JSON rig or body file records, or None.

    Parameters
    ----------
    path : str or os.PathLike
        Any file; only a ``.json`` file with a positive numeric top-level
        ``"height"`` gives a value.

    Returns
    -------
    float or None
    """
    path = Path(path)
    if path.suffix.lower() != ".json" or not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read its JSON: {exc}") from None
    value = data.get("height") if isinstance(data, dict) else None
    if isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value) and value > 0:
        return float(value)
    return None


def evaluate_files(fitted_path, truth_path, *, height: float | None = None) -> JointErrors:
    """:func:`evaluate` on two rig files.

    Parameters
    ----------
    fitted_path : str or os.PathLike
        A ``.json`` or ``.bvh`` rig (:func:`~autorig_warp.io.rig.load_rig`).
    truth_path : str or os.PathLike
        A rig file; for a body ground-truth JSON the top-level ``"joints"``
        (the mixamo rig) is compared.
    height : float, optional
        Overrides the height; without it the truth file's ``"height"``, else
        the truth joints' extent (see :func:`evaluate`).

    Returns
    -------
    JointErrors
        Labelled with the truth file's stem.
    """
    from .io.rig import load_rig

    fitted = load_rig(fitted_path)
    truth = load_rig(truth_path)
    source = "argument"
    if height is None:
        height = recorded_height(truth_path)
        source = "file"
    return _evaluate(fitted, truth, height, source, Path(truth_path).stem)


def _fitted_file(fitted_dir: Path, name: str) -> Path | None:
    for candidate in (
        fitted_dir / name / "rig.json",
        fitted_dir / f"{name}.json",
        fitted_dir / name / "rig.bvh",
        fitted_dir / f"{name}.bvh",
    ):
        if candidate.is_file():
            return candidate
    return None


def _truth_names(truth_dir: Path) -> list:
    manifest = truth_dir / "manifest.json"
    if manifest.is_file():
        try:
            bodies = json.loads(manifest.read_text(encoding="utf-8"))["bodies"]
            return [str(b["name"]) for b in bodies]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(f"{manifest}: expected {{'bodies': [{{'name': ...}}, ...]}}: {exc}") from None
    return sorted(p.stem for p in truth_dir.glob("*.json") if not p.stem.startswith("template"))


def evaluate_folder(fitted_dir, truth_dir) -> FolderErrors:
    """:func:`evaluate_files` for every body that has both a fit and a truth.

    Layout: the truth of body ``NAME`` is ``truth_dir/NAME.json``. Its fitted
    rig is the first of ``fitted_dir/NAME/rig.json``, ``fitted_dir/NAME.json``,
    ``fitted_dir/NAME/rig.bvh``, ``fitted_dir/NAME.bvh`` that exists. The
    bodies expected are those of ``truth_dir/manifest.json`` when there is one,
    else every ``*.json`` in ``truth_dir`` except ``template*``; a fitted
    ``NAME.json`` / ``NAME/`` without a truth is listed in ``unmatched``.

    Parameters
    ----------
    fitted_dir, truth_dir : str or os.PathLike

    Returns
    -------
    FolderErrors
        Per-body :class:`JointErrors`, the means over bodies, and the bodies
        missing on either side.

    Raises
    ------
    InputError
        A folder does not exist, or no body has both a fit and a truth.
    """
    fitted_dir, truth_dir = Path(fitted_dir), Path(truth_dir)
    for folder in (fitted_dir, truth_dir):
        if not folder.is_dir():
            raise InputError(f"evaluate_folder: {folder} is not a folder")
    expected = _truth_names(truth_dir)
    bodies, missing = {}, []
    for name in sorted(expected):
        fitted = _fitted_file(fitted_dir, name)
        truth = truth_dir / f"{name}.json"
        if fitted is None or not truth.is_file():
            missing.append(name)
            continue
        bodies[name] = evaluate_files(fitted, truth)
    candidates = {p.stem for p in fitted_dir.iterdir() if p.suffix.lower() in (".json", ".bvh")}
    candidates |= {p.name for p in fitted_dir.iterdir() if p.is_dir() and _fitted_file(fitted_dir, p.name)}
    unmatched = tuple(sorted(n for n in candidates if n not in bodies and not (truth_dir / f"{n}.json").is_file()))
    if not bodies:
        raise InputError(
            f"evaluate_folder: no body has both a fitted rig in {fitted_dir} and a truth in {truth_dir} "
            f"(expected e.g. {fitted_dir / (expected[0] if expected else 'NAME') / 'rig.json'})"
        )
    return FolderErrors(bodies=bodies, missing=tuple(missing), unmatched=unmatched)


# kept here for callers of the earlier layout (they lived in this module)
from .baseline import naive_baseline  # noqa: E402
from .report import format_report  # noqa: E402
from .role_errors import ROLE_JOINTS, evaluate_roles, role_positions  # noqa: E402
