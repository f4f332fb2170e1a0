"""The work of one mesh, the same on every worker: fit, write the folder,
measure, and say how it went in one manifest row.

Nothing here raises for a bad mesh: :func:`fit_one` turns every outcome into
a row, so one mesh never stops a batch. The folder is written by the command
line's own :func:`~autorig_warp.cli.fitfolder.write_fit_folder`, built in a
hidden sibling and renamed into place, so ``OUT/<name>/`` is either absent,
the old complete fit, or the new complete fit.
"""

from __future__ import annotations

import functools
import hashlib
import os
import socket
import stat
import time
from pathlib import Path

__all__ = ["fit_one", "file_digest", "worker_id", "warm_up", "restore_after_kill", "clean_leftovers", "FOLDER_FILES",
           "SKIN_FILES", "expected_files"]

#: The files a complete batch folder holds (what one ``autorig fit`` writes,
#: :func:`~autorig_warp.cli.fitfolder.write_fit_folder`), with the skin
#: weights' when the fit binds; a resume redoes a folder that lacks one.
#: Extend them with the files the fit folder gains.
FOLDER_FILES = ("rig.json", "rig.bvh")
SKIN_FILES = ("skin.npz", "character.glb")
# atomic_folder's staging folders are named ".<name>.autorig-tmp-<host>-<pid>-..."
_STAGING = ".autorig-tmp-"

_CHUNK = 1 << 20


def expected_files(settings: dict) -> tuple:
    """The files a complete folder of a fit with ``settings`` holds."""
    return FOLDER_FILES + (SKIN_FILES if settings.get("skin", True) else ())


def file_digest(path) -> dict:
    """Content hash and stat of an input file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    dict
        ``content_hash`` ("sha256:<hex>"), ``size`` (bytes) and ``mtime_ns``;
        the stat lets a resume skip re-reading a file that did not change
        (as git's index and rsync's quick check do).
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        st = os.fstat(f.fileno())
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return {"content_hash": "sha256:" + h.hexdigest(), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def worker_id() -> str:
    """``host:pid`` of this process, recorded in each row it writes."""
    return f"{socket.gethostname()}:{os.getpid()}"


def warm_up(device: str = "cpu") -> float:
    """Make a worker ready: import the stages, load (or compile, the first
    time on a machine) the Warp kernel modules, and fit a bundled body at a
    small resolution, which also loads what the stages import on first use
    (the mesh readers, scipy's parts), then write and evaluate that fit in a
    throw-away folder (the glTF writer, the evaluation), so that no mesh
    pays for it (the first mesh's write and evaluation took ~0.05 s more
    than the others' without). Returns the seconds it took."""
    t = time.perf_counter()
    import tempfile

    import warp as wp

    from ..data import BODIES, data_path
    from ..kernels import skin as skin_kernels
    from ..kernels import thin as thin_kernels
    from ..kernels import voxel as voxel_kernels
    from ..pipeline import fit_rig

    _quiet_init(wp)
    for module in (voxel_kernels, thin_kernels, skin_kernels):
        wp.load_module(module, device=device)
    mesh = Path(data_path(BODIES[0] + ".ply"))
    result = fit_rig(mesh, resolution=48, device=device)
    try:
        from ..cli.fitfolder import write_fit_folder

        with tempfile.TemporaryDirectory(prefix="autorig-warm-up-") as tmp:
            write_fit_folder(result, Path(tmp) / mesh.stem, force=True)
            _joint_error(mesh, Path(tmp) / mesh.stem / "rig.json")
    except Exception:  # noqa: BLE001 - only a head start: the meshes' own writes say what is wrong
        pass
    return time.perf_counter() - t


def _quiet_init(wp) -> None:
    """wp.init() without its banner, nor the CUDA-driver warning that a
    machine without a GPU prints from C: a worker's stderr is for errors
    (the command line's quiet start-up, :func:`autorig_warp.cli.runtime.init_warp`)."""
    from ..cli.runtime import _init_warp

    _init_warp(verbose=False)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 400 else text[:397] + "..."


def _by_role(rig_json: Path, truth: Path):
    """Role-matched error of a fit against an artist's rig with a ``height``, or None."""
    from ..evaluate import evaluate_roles, recorded_height
    from ..io.rig import load_rig

    try:
        height = recorded_height(truth)
        by_role = evaluate_roles(load_rig(rig_json), load_rig(truth), height=height) if height else {}
    except (ValueError, OSError, KeyError):
        return None
    if not by_role:
        return None
    worst = max(by_role, key=by_role.get)
    return {"matched": "roles", "mean_pct": sum(by_role.values()) / len(by_role), "max_pct": by_role[worst],
            "max_joint": worst, "roles": len(by_role)}


def _joint_error(mesh_path: Path, rig_json: Path):
    """Joint error against ``NAME.json`` beside the mesh, or (None, note).

    Joints matched by name (:func:`~autorig_warp.evaluate.evaluate_files`,
    the 22 core joints' mean); a truth in another convention (an artist's
    skeleton, with its ``height``) by role
    (:func:`~autorig_warp.evaluate.evaluate_roles`)."""
    truth = mesh_path.with_suffix(".json")
    if not truth.is_file():
        return None, None
    from ..evaluate import evaluate_files

    try:
        err = evaluate_files(rig_json, truth)
        value = {"matched": "names", "core_mean_pct": err.core_mean, "mean_pct": err.mean, "max_pct": err.max,
                 "max_joint": err.max_joint}
    except (ValueError, OSError, KeyError) as exc:  # another convention, or not a rig at all
        value = _by_role(rig_json, truth)
        if value is None:
            return None, f"{truth.name}: {_one_line(exc)}"
    value["truth"] = truth.name
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in value.items()}, None


@functools.lru_cache(maxsize=1)
def _template():
    """The bundled template with its roles, read once per worker, not once
    per mesh (what ``fit_rig(rig=None)`` would read each time)."""
    from ..io.roles import find_roles
    from ..pipeline import default_template

    template = default_template()
    return template.replace(roles=find_roles(template))


def fit_one(path, out_dir, settings: dict) -> dict:
    """Fit one mesh into ``out_dir`` and return its manifest row; never raises
    for a bad mesh.

    Parameters
    ----------
    path : str or os.PathLike
        The mesh file.
    out_dir : str or os.PathLike
        Its folder, ``OUT/<name>``; built as a hidden sibling and renamed
        into place only when complete (an existing one is replaced whole).
    settings : dict
        ``rig`` (a :class:`~autorig_warp.types.Rig`, or None for the bundled
        template) and the keyword arguments of
        :func:`~autorig_warp.pipeline.fit_rig` (``resolution``, ``method``, ...).

    Returns
    -------
    dict
        ``name``, ``input``, ``status`` ("ok"; "refused": a
        :class:`~autorig_warp.errors.FitError`, the mesh is not one the method
        can rig; "failed": anything else, the input could not be read or an
        internal error), ``reason`` (one line, None when ok),
        ``content_hash``, ``size``, ``mtime_ns``, ``timings_s`` (the stages,
        ``write``, ``evaluate`` and ``total``), ``worker`` and
        ``joint_error`` (% of height, where ``NAME.json`` lies beside the
        mesh; otherwise None, with ``eval_note`` saying why when a truth
        was there but could not be compared).
    """
    from ..cli.fitfolder import write_fit_folder
    from ..errors import FitError, InputError
    from ..pipeline import fit_rig

    clock = time.perf_counter
    t0 = clock()
    path, folder = Path(path), Path(out_dir)
    options = {k: v for k, v in settings.items() if k != "rig"}
    row = {"name": folder.name, "input": str(path), "status": "failed", "reason": None, "worker": worker_id(),
           "timings_s": {}, "joint_error": None}
    try:
        row.update(file_digest(path))
        result = fit_rig(path, settings.get("rig") or _template(), **options)
        row["timings_s"] = {k: round(float(v), 6) for k, v in result.timings.items()}
        t = clock()
        # leftovers of killed runs are cleaned once per batch and after each killed worker:
        # cleaning per folder would list the whole batch folder for every mesh (quadratic)
        write_fit_folder(result, folder, force=True, clean_stale=False)
        row["timings_s"]["write"] = round(clock() - t, 6)
        t = clock()
        row["joint_error"], note = _joint_error(path, folder / "rig.json")
        if note:
            row["eval_note"] = note
        row["timings_s"]["evaluate"] = round(clock() - t, 6)
        row["status"] = "ok"
    except FitError as exc:
        row["status"], row["reason"] = "refused", _one_line(exc)
    except (InputError, OSError) as exc:
        row["reason"] = _one_line(exc)
    except MemoryError:
        row["reason"] = "out of memory"
    except Exception as exc:  # a bug must not stop the batch; the row says what it was
        row["reason"] = f"internal error: {type(exc).__name__}: {_one_line(exc)}"
    row["timings_s"]["total"] = round(clock() - t0, 6)
    return row


def restore_after_kill(folder) -> None:
    """Remove what a worker killed while writing ``folder`` left: its staging
    sibling (a dead process's; ``folder`` itself is the old fit or absent)."""
    from ..io.atomic import remove_stale

    remove_stale(Path(folder))


def clean_leftovers(out) -> None:
    """:func:`restore_after_kill` for every folder of a batch folder ``out``."""
    out = Path(out)
    for p in out.iterdir():
        if p.is_dir() and p.name.startswith(".") and _STAGING in p.name:
            restore_after_kill(out / p.name[1:p.name.index(_STAGING)])


def is_regular_file(path) -> bool:
    """True for a plain file (hashing a FIFO or a device would block)."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return False
