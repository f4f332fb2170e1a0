"""The ``autorig`` command.

    autorig demo --out DIR                      rig a bundled body, write rig and figures
    autorig fit MESH [--rig RIG] --out DIR [--resolution R] [--figures]
    autorig eval FITTED TRUTH                   joint error (files, or folders of fits)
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

    grid = voxelize(load_mesh(args.mesh, up=args.up, front=args.front), args.resolution)
    _save_npz(args.out, labels=grid.labels, origin=grid.origin, pitch=np.float64(grid.pitch))
    counts = np.bincount(grid.labels.ravel(), minlength=3)
    print(f"{args.out}: grid {grid.shape}, pitch {grid.pitch:.6g}, surface {counts[1]}, filled {counts[2:].sum()}")
    return 0


def _cmd_skeleton(args) -> int:
    from .io.mesh import load_mesh
    from .thin import thin
    from .voxelize import voxelize

    grid = voxelize(load_mesh(args.mesh, up=args.up, front=args.front), args.resolution)
    skel = thin(grid, order=args.order)
    _save_npz(args.out, mask=skel.mask, origin=skel.origin, pitch=np.float64(skel.pitch))
    print(f"{args.out}: {int(skel.mask.sum())} skeleton voxels after {skel.iterations} iterations")
    return 0


def _write_fit(result, out: Path) -> list:
    """Write rig.json (rig, landmarks, timings, settings) and rig.bvh into
    ``out``, each atomically; the folder is made only now, after the fit."""
    import json

    from .io.atomic import atomic_path
    from .io.rig import rig_to_json, save_rig

    out.mkdir(parents=True, exist_ok=True)
    doc = rig_to_json(result.rig)
    marks = result.landmarks
    doc["landmarks"] = {
        name: {"position": [float(v) for v in pos], "octant": marks.octant.get(name)}
        for name, pos in marks.as_dict().items()
    }
    doc["timings_s"] = {k: round(float(v), 6) for k, v in result.timings.items()}
    doc["settings"] = result.settings
    with atomic_path(out / "rig.json") as tmp:
        tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    save_rig(result.rig, out / "rig.bvh")
    return [out / "rig.json", out / "rig.bvh"]


def _roles(text: str | None) -> dict | None:
    """``"head=Head,hand_l=L_wrist"`` -> {"head": "Head", "hand_l": "L_wrist"}."""
    if not text:
        return None
    pairs = [p.split("=", 1) for p in text.split(",") if p.strip()]
    if any(len(p) != 2 or not p[0].strip() or not p[1].strip() for p in pairs):
        raise InputError(f"--roles must look like 'head=JOINT,hand_l=JOINT,...', got {text!r}")
    return {k.strip(): v.strip() for k, v in pairs}


def _cmd_fit(args) -> int:
    from .io.rig import load_rig
    from .pipeline import fit_rig

    if args.out.exists() and not args.out.is_dir():
        raise InputError(f"{args.out}: --out must be a folder, and this is a file")
    roles = _roles(args.roles)
    if roles and args.rig is None:
        raise InputError("--roles names joints of the rig given with --rig; the bundled template needs none")
    rig = load_rig(args.rig, roles=roles) if args.rig is not None else None
    result = fit_rig(args.mesh, rig, resolution=args.resolution, method=args.method, order=args.order,
                     up=args.up, front=args.front)
    written = _write_fit(result, args.out)
    if args.figures:
        from . import viz

        written += viz.stage_figures(result=result, folder=args.out)
    total = sum(result.timings.values())
    print(f"fitted {len(result.rig)} joints to {Path(args.mesh).name} at R={args.resolution} in {total:.3f} s")
    for f in written:
        print(f"  wrote {f}")
    return 0


def _cmd_demo(args) -> int:
    from . import viz
    from .data import BODIES, data_path
    from .evaluate import evaluate_files, format_report
    from .pipeline import fit_rig

    body = data_path(BODIES[0] + ".ply")
    result = fit_rig(body, resolution=args.resolution)
    out = Path(args.out)
    written = _write_fit(result, out)
    if not args.no_figures:
        written += viz.stage_figures(result=result, folder=out)
    errors = evaluate_files(out / "rig.json", data_path(BODIES[0] + ".json"))
    total = sum(result.timings.values())
    print(f"demo: fitted the bundled template rig ({len(result.rig)} joints) to {body.name} at R={args.resolution} "
          f"in {total:.3f} s (stages: " + ", ".join(f"{k} {v:.3f}" for k, v in result.timings.items()) + ")")
    print(format_report(errors))
    for f in written:
        print(f"  wrote {f}")
    return 0


def _cmd_eval(args) -> int:
    from .evaluate import evaluate_files, evaluate_folder, format_report

    fitted, truth = Path(args.fitted), Path(args.truth)
    if fitted.is_dir() != truth.is_dir():
        raise InputError(f"eval takes two files or two folders, got {fitted} and {truth}")
    errors = evaluate_folder(fitted, truth) if fitted.is_dir() else evaluate_files(fitted, truth)
    print(format_report(errors))
    return 0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="autorig", description="Fit an animation rig to a human-like mesh.")
    sub = ap.add_subparsers(dest="command", required=True)

    def mesh_args(p):
        p.add_argument("mesh", type=Path, help="OBJ, PLY, STL, OFF, GLB or glTF file")
        p.add_argument("--resolution", "-r", type=int, default=150, help="voxels along the height (default 150)")
        p.add_argument("--up", default="y", help="the mesh's up axis: x, y, z, -x, -y or -z (default y)")
        p.add_argument("--front", default=None, help="the axis the character faces (default: +z for y-up files)")

    p = sub.add_parser("voxelize", help="§2: voxelize a mesh to a labelled grid (.npz: labels, origin, pitch)")
    mesh_args(p)
    p.add_argument("--out", "-o", type=Path, required=True)
    p.set_defaults(func=_cmd_voxelize)

    p = sub.add_parser("skeleton", help="§2-3: voxelize and thin to a curve skeleton (.npz: mask, origin, pitch)")
    mesh_args(p)
    p.add_argument("--order", default="paper", choices=("paper", "distance"))
    p.add_argument("--out", "-o", type=Path, required=True)
    p.set_defaults(func=_cmd_skeleton)

    p = sub.add_parser("fit", help="fit a rig to a mesh; writes DIR/rig.json and DIR/rig.bvh")
    mesh_args(p)
    p.add_argument("--rig", type=Path, default=None, help="rig to fit (.bvh or .json; default: the bundled mixamo template)")
    p.add_argument("--roles", default=None,
                   help="joints of --rig that play each role, when their names do not say: "
                        "'root=J,head=J,hand_l=J,hand_r=J,foot_l=J,foot_r=J' (any of them)")
    p.add_argument("--out", "-o", type=Path, required=True, help="output folder")
    p.add_argument("--method", default="articulated", choices=("articulated", "paper"),
                   help="articulated (default): joints along each limb's path; paper: the method as published")
    p.add_argument("--order", default="paper", choices=("paper", "distance"), help="thinning candidate order")
    p.add_argument("--figures", action="store_true", help="also write a PNG figure of every stage")
    p.set_defaults(func=_cmd_fit)

    p = sub.add_parser("eval", help="joint error of a fitted rig against a ground-truth rig (files or folders)")
    p.add_argument("fitted", type=Path, help="fitted rig (.json/.bvh) or a folder of fits (NAME/rig.json)")
    p.add_argument("truth", type=Path, help="ground-truth rig (.json) or a folder of them (NAME.json)")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("demo", help="fit the template rig to a bundled body; write rig, figures and its error")
    p.add_argument("--out", "-o", type=Path, default=Path("out/demo"))
    p.add_argument("--resolution", "-r", type=int, default=150)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.set_defaults(func=_cmd_demo)
    return ap


def _quiet_warp() -> None:
    """Initialise Warp without its banner: stdout is for our results. The
    native CUDA-driver warning of a machine without a GPU goes to stderr
    straight from C, so stderr is pointed at /dev/null around wp.init()."""
    import os

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            wp.init()
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    _quiet_warp()
    try:
        return args.func(args)
    except (InputError, FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        print(f"autorig: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
