"""The folder a fit writes, built all-or-nothing.

``write_fit_folder`` is the one place that writes a fit's outputs: the
``fit`` and ``demo`` commands call it, and so can batch fitting or any other
command that writes a fit with more files beside it (``extra_files``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path, PurePosixPath

from ..errors import InputError

__all__ = ["write_fit_folder", "fit_document"]


def fit_document(result) -> dict:
    """rig.json: the fitted rig in the mesh file's frame
    (:func:`~autorig_warp.io.rig.rig_to_json`) with
    the landmarks, each stage's time (s) and the settings of the fit."""
    from ..io.rig import rig_to_json

    doc = rig_to_json(result.rig_in_file_frame())
    marks = result.landmarks
    doc["landmarks"] = {
        name: {"position": [float(v) for v in pos], "octant": marks.octant.get(name)}
        for name, pos in marks.as_dict().items()
    }
    doc["timings_s"] = {k: round(float(v), 6) for k, v in result.timings.items()}
    doc["settings"] = result.settings
    return doc


def _check_extra(name: str) -> PurePosixPath:
    rel = PurePosixPath(name)
    if rel.is_absolute() or not rel.parts or ".." in rel.parts or name.endswith("/"):
        raise InputError(f"extra file {name!r}: expected a relative file name inside the output folder")
    return rel


def _write_character(result, folder: Path) -> list:
    """skin.npz (the weights, one row per vertex of the mesh as loaded) and
    character.glb: the mesh, the fitted rig and the weights as glTF, +Y up
    facing +Z as glTF has it, in metres (:func:`~autorig_warp.io.character.save_character`)."""
    from ..io.character import save_character
    from ..io.skin import save_skin

    mesh = result.bound_mesh if getattr(result, "bound_mesh", None) is not None else result.mesh
    save_skin(result.skin, folder / "skin.npz")
    save_character(folder / "character.glb", mesh, result.rig, result.skin)
    return ["skin.npz", "character.glb"]


def write_fit_folder(
    result,
    out,
    *,
    force: bool = False,
    figures: bool = False,
    extra_files: Mapping[str, bytes | str | Callable[[Path], None]] | None = None,
    clean_stale: bool = True,
) -> list:
    """Write a fit's folder: ``rig.json``, ``rig.bvh``, with skin weights
    ``skin.npz`` and ``character.glb``, optionally the stage figures and any
    extra files, all or nothing.

    The folder is built in a hidden sibling of ``out`` and renamed into place
    at the end (:func:`~autorig_warp.io.atomic.atomic_folder`): an error, a
    Ctrl-C or a kill at any moment leaves ``out`` as it was.

    Parameters
    ----------
    result : FitResult
        From :func:`~autorig_warp.pipeline.fit_rig`.
    out : str or PathLike
        The folder to write.
    force : bool
        Replace an existing ``out`` whole (no file of the old one is kept);
        without it an ``out`` with files in it is refused.
    figures : bool
        Also write a PNG of every stage (:func:`autorig_warp.viz.stage_figures`).
    extra_files : mapping, optional
        More files, by name relative to ``out`` (``"skin.npz"``,
        ``"motion/walk.bvh"``): bytes or str (written as UTF-8) or a callable
        that writes the file at the path it is given.
    clean_stale : bool
        Passed to :func:`~autorig_warp.io.atomic.atomic_folder` (a batch
        passes False: it cleans its folder once, not once a mesh).

    Returns
    -------
    list of Path
        Every file written, under ``out``, in the order written.

    Raises
    ------
    InputError
        ``out`` cannot be written (see
        :func:`~autorig_warp.io.atomic.check_output_folder`), a bad extra
        name, or any error of the writers; OutputConflict when another run
        wrote ``out`` first. Nothing is written then.
    """
    from ..io.atomic import atomic_folder
    from ..io.rig import save_rig

    extras = {name: _check_extra(name) for name in (extra_files or {})}
    with atomic_folder(out, force=force, clean_stale=clean_stale) as tmp:
        (tmp / "rig.json").write_text(json.dumps(fit_document(result), indent=1) + "\n", encoding="utf-8")
        save_rig(result.rig_in_file_frame(), tmp / "rig.bvh")
        names = ["rig.json", "rig.bvh"]
        if getattr(result, "skin", None) is not None:
            names += _write_character(result, tmp)
        if figures:
            from .. import viz

            names += [str(Path(f).relative_to(tmp)) for f in viz.stage_figures(result=result, folder=tmp)]
        for name, rel in extras.items():
            target = tmp.joinpath(*rel.parts)
            target.parent.mkdir(parents=True, exist_ok=True)
            content = extra_files[name]
            if callable(content):
                content(target)
            elif isinstance(content, str):
                target.write_text(content, encoding="utf-8")
            elif isinstance(content, (bytes, bytearray, memoryview)):
                target.write_bytes(bytes(content))
            else:
                raise InputError(f"extra file {name!r}: expected bytes, str or a callable, got {type(content).__name__}")
            names.append(str(rel))
    return [Path(out) / n for n in names]
