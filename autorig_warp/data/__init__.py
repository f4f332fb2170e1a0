"""Data the project ships: a few anny bodies with ground-truth joints and the
template rig (see ``data/bodies/README.md`` for their origin and licence)."""

import json
from pathlib import Path

__all__ = ["data_path", "find_bodies", "BODIES", "TEMPLATE_RIG"]

_ROOT = Path(__file__).resolve().parent / "bodies"

#: Bundled bodies: name -> (mesh .ply, ground-truth .json)
BODIES = ("dev00_male_avg_T", "dev01_female_avg_T", "dev08_male_avg_A")
#: The mixamo rig of the neutral template body, T-pose, metres.
TEMPLATE_RIG = "template_rig.bvh"


def data_path(name: str = "") -> Path:
    """Path of a shipped data file (``data_path("dev00_male_avg_T.ply")``) or of
    the folder holding them (no argument)."""
    path = _ROOT / name
    if name and not path.exists():
        have = sorted(p.name for p in _ROOT.iterdir() if p.name != "README.md")
        raise FileNotFoundError(f"no shipped data file {name!r}; shipped: {have}")
    return path


def find_bodies(folder=None) -> list:
    """(name, pose, mesh path, truth JSON path) of the bodies in a folder
    (default: the shipped ones).

    The bodies of its ``manifest.json`` when there is one, else every
    ``NAME.json`` (but ``template*``) with a mesh ``NAME.<suffix>`` beside it.
    The pose comes from the manifest, else the body JSON's ``"pose"``, else "?".
    """
    from ..io.mesh import SUFFIXES

    folder = Path(folder) if folder is not None else _ROOT
    manifest = folder / "manifest.json"
    poses = {}
    if manifest.is_file():
        entries = json.loads(manifest.read_text(encoding="utf-8"))["bodies"]
        names = [str(b["name"]) for b in entries]
        poses = {str(b["name"]): b.get("pose") for b in entries}
    else:
        names = sorted(p.stem for p in folder.glob("*.json") if not p.stem.startswith("template"))
    bodies = []
    for name in names:
        truth = folder / f"{name}.json"
        mesh = next((folder / f"{name}{s}" for s in SUFFIXES if (folder / f"{name}{s}").is_file()), None)
        if mesh is None or not truth.is_file():
            continue
        pose = poses.get(name) or json.loads(truth.read_text(encoding="utf-8")).get("pose") or "?"
        bodies.append((name, str(pose), mesh, truth))
    return bodies
