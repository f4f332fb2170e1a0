"""Data the project ships: a few anny bodies with ground-truth joints and the
template rig (see ``data/bodies/README.md`` for their origin and licence)."""

from pathlib import Path

__all__ = ["data_path", "BODIES", "TEMPLATE_RIG"]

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
