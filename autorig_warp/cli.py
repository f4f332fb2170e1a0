"""The ``autorig`` command.

    autorig demo --out DIR                      rig a bundled body, write rig and figures
    autorig voxelize MESH --resolution R --out GRID.npz
    autorig skeleton MESH --resolution R --out SKEL.npz

A user's mistake (a missing file, a bad argument, a mesh that cannot be rigged)
prints one line on stderr and exits with status 2; nothing is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["main"]


def _save_npz(path: Path, **arrays) -> None:
    from .io.atomic import atomic_path

    if path.suffix.lower() != ".npz":
        raise InputError(f"{path}: the output must be a .npz file")
    if not path.parent.is_dir():
        raise InputError(f"{path}: the folder {path.parent} does not exist")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:  # a file object keeps numpy from appending '.npz'
            np.savez_compressed(f, **arrays)


def _cmd_voxelize(args) -> int:
    from .io.mesh import load_mesh
    from .voxelize import voxelize

    grid = voxelize(load_mesh(args.mesh, up=args.up), args.resolution)
    _save_npz(args.out, labels=grid.labels, origin=grid.origin, pitch=np.float64(grid.pitch))
    counts = np.bincount(grid.labels.ravel(), minlength=3)
    print(f"{args.out}: grid {grid.shape}, pitch {grid.pitch:.6g}, surface {counts[1]}, filled {counts[2:].sum()}")
    return 0


def _cmd_skeleton(args) -> int:
    from .io.mesh import load_mesh
    from .thin import thin
    from .voxelize import voxelize

    grid = voxelize(load_mesh(args.mesh, up=args.up), args.resolution)
    skel = thin(grid, order=args.order)
    _save_npz(args.out, mask=skel.mask, origin=skel.origin, pitch=np.float64(skel.pitch))
    print(f"{args.out}: {int(skel.mask.sum())} skeleton voxels after {skel.iterations} iterations")
    return 0


def _cmd_demo(args) -> int:
    from . import viz
    from .data import BODIES, data_path
    from .io.mesh import load_mesh
    from .thin import thin
    from .voxelize import voxelize

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    body = data_path(BODIES[0] + ".ply")
    mesh = load_mesh(body)
    grid = voxelize(mesh, args.resolution)
    skel = thin(grid)
    _save_npz(out / "grid.npz", labels=grid.labels, origin=grid.origin, pitch=np.float64(grid.pitch))
    _save_npz(out / "skeleton.npz", mask=skel.mask, origin=skel.origin, pitch=np.float64(skel.pitch))
    figures = viz.stage_figures(mesh=mesh, grid=grid, skeleton=skel, folder=out)
    print(f"demo: {body.name} at R={args.resolution}: grid {grid.shape}, {int(skel.mask.sum())} skeleton voxels")
    for f in [out / "grid.npz", out / "skeleton.npz", *figures]:
        print(f"  wrote {f}")
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="autorig", description="Fit an animation rig to a human-like mesh.")
    sub = ap.add_subparsers(dest="command", required=True)

    def mesh_args(p):
        p.add_argument("mesh", type=Path, help="OBJ, PLY, STL, OFF, GLB or glTF file")
        p.add_argument("--resolution", "-r", type=int, default=150, help="voxels along the height (default 150)")
        p.add_argument("--up", default="y", help="the mesh's up axis: x, y, z, -x, -y or -z (default y)")

    p = sub.add_parser("voxelize", help="§2: voxelize a mesh to a labelled grid (.npz: labels, origin, pitch)")
    mesh_args(p)
    p.add_argument("--out", "-o", type=Path, required=True)
    p.set_defaults(func=_cmd_voxelize)

    p = sub.add_parser("skeleton", help="§2-3: voxelize and thin to a curve skeleton (.npz: mask, origin, pitch)")
    mesh_args(p)
    p.add_argument("--order", default="paper", choices=("paper", "distance"))
    p.add_argument("--out", "-o", type=Path, required=True)
    p.set_defaults(func=_cmd_skeleton)

    p = sub.add_parser("demo", help="run the pipeline on a bundled body and write its outputs and figures")
    p.add_argument("--out", "-o", type=Path, default=Path("out/demo"))
    p.add_argument("--resolution", "-r", type=int, default=150)
    p.set_defaults(func=_cmd_demo)
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except (InputError, FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        print(f"autorig: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
