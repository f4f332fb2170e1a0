#!/usr/bin/env python
"""Benchmark of §2 voxelization: ``autorig_warp.voxelize`` next to its peers.

For each mesh and each resolution R (voxels along the height) it prints:

- ours: median wall time of warm calls of ``voxelize(mesh, R)`` (after one
  untimed warm-up call at that R), the whole call: validation, grid, upload,
  both kernels, copy back, fill, the VoxelGrid record. Warp launches on the CPU
  are synchronous, and ``voxelize`` ends with ``.numpy()``, which synchronises
  on any device, so the timer sees all the work.
- trimesh: median wall time of ``mesh.voxelized(pitch).fill()`` at our pitch,
  on the same mesh translated by less than one voxel so that its lattice
  (voxel centres at integer multiples of the pitch) coincides with ours; the
  translation changes nothing in its work. It is slow, so if one call takes
  more than a second only 3 are timed (the count is printed);
  an untimed call comes first.
- ratio: trimesh / ours.
- IoU: intersection over union of the two solids (our non-empty voxels,
  trimesh's filled voxels), voxels matched by the world position of their
  centres (the largest residual of that match is printed too).
- open3d: ``VoxelGrid.create_from_triangle_mesh`` (surface only, no fill),
  when ``import open3d`` works.

Before that it prints the first call (Warp initialisation, kernel compilation
or cache load, one voxelization at R = 150) and whether Warp's kernel cache
already held our kernels. ``--cold`` points the cache at a fresh temporary
folder first, so the kernels are compiled.

Usage::

    python benchmarks/bench_voxelize.py                     # the bundled dev00 body
    python benchmarks/bench_voxelize.py --folder ../shared/data/bodies_dev
    python benchmarks/bench_voxelize.py --cold --repeats 7 --profile
"""

from __future__ import annotations

import argparse
import atexit
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autorig_warp.data import data_path  # noqa: E402
from autorig_warp.types import Mesh  # noqa: E402

RESOLUTIONS = (100, 130, 150, 200)
KERNEL_MODULE = "autorig_warp.kernels.voxel"


def load(path) -> tuple[Mesh, trimesh.Trimesh]:
    """The same vertices and faces as our Mesh and as a trimesh.Trimesh."""
    tm = trimesh.load(path, process=False, force="mesh")
    mesh = Mesh(np.asarray(tm.vertices), np.asarray(tm.faces), name=Path(path).stem)
    return mesh, trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)


def timed(fn, repeats: int):
    """(median seconds, n, last result) of ``repeats`` calls of ``fn``."""
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), len(times), result


def cached_modules(cache_dir) -> set:
    try:
        return {p for p in os.listdir(cache_dir) if p.startswith("wp_" + KERNEL_MODULE + "_")}
    except FileNotFoundError:
        return set()


def trimesh_solid(tm: trimesh.Trimesh, grid, repeats: int):
    """Time trimesh's voxelized(pitch).fill() and put its solid on our lattice.

    Returns (median s, n, (X, Y, Z) bool solid, voxels outside our grid, max residual in voxels).
    """
    pitch = grid.pitch
    # our centres are origin + (i + 0.5) * pitch; shifting the mesh by this
    # puts them on the multiples of the pitch, where trimesh puts its centres
    shift = -(grid.origin + 0.5 * pitch)
    shifted = tm.copy()
    shifted.apply_translation(shift)

    def run():
        return shifted.voxelized(pitch).fill()

    # an untimed first call, which also tells how many calls we can afford
    t0 = time.perf_counter()
    run()
    n = repeats if time.perf_counter() - t0 <= 1.0 else min(repeats, 3)
    med, n, vox = timed(run, n)
    world = np.asarray(vox.points) - shift
    f = (world - grid.origin) / pitch - 0.5
    idx = np.rint(f).astype(np.int64)
    residual = float(np.abs(f - idx).max()) if len(f) else 0.0
    ok = np.all((idx >= 0) & (idx < np.array(grid.shape)), axis=1)
    solid = np.zeros(grid.shape, bool)
    solid[tuple(idx[ok].T)] = True
    return med, n, solid, int((~ok).sum()), residual


def open3d_time(mesh: Mesh, pitch: float, repeats: int):
    try:
        import open3d as o3d
    except ImportError:
        return None
    # open3d wants writeable arrays; the Mesh record's are read-only
    om = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.array(mesh.vertices)), o3d.utility.Vector3iVector(np.array(mesh.faces, np.int32))
    )
    o3d.geometry.VoxelGrid.create_from_triangle_mesh(om, voxel_size=pitch)  # warm-up
    med, _, _ = timed(lambda: o3d.geometry.VoxelGrid.create_from_triangle_mesh(om, voxel_size=pitch), repeats)
    return med


def bench_mesh(path, args, voxelize):
    mesh, tm = load(path)
    print(f"\nmesh {mesh.name}: {len(mesh.vertices)} vertices, {len(mesh.faces)} faces, height {mesh.height:.4f}")
    print(f"{'R':>5} {'grid':>13} {'ours ms (n)':>14} {'trimesh ms (n)':>16} {'ratio':>7} {'IoU':>6} {'resid':>7} {'open3d ms':>10}")
    rows = []
    for res in args.resolutions:
        voxelize(mesh, res, device=args.device)  # warm-up at this size
        ours, n_ours, grid = timed(lambda: voxelize(mesh, res, device=args.device), args.repeats)
        peer, n_peer, solid, outside, resid = trimesh_solid(tm, grid, args.repeats)
        ours_solid = grid.solid
        iou = (ours_solid & solid).sum() / max(1, (ours_solid | solid).sum())
        o3d = None if args.no_open3d else open3d_time(mesh, grid.pitch, args.repeats)
        o3d_txt = "n/a" if o3d is None else f"{o3d * 1e3:.1f}"
        shape = "x".join(map(str, grid.shape))
        print(
            f"{res:>5} {shape:>13} {ours * 1e3:>9.1f} ({n_ours}) {peer * 1e3:>11.1f} ({n_peer}) "
            f"{peer / ours:>6.1f}x {iou:>6.3f} {resid:>7.1e} {o3d_txt:>10}"
            + (f"  ({outside} trimesh voxels outside our grid)" if outside else "")
        )
        rows.append((res, ours, peer, iou))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh", default=str(data_path("dev00_male_avg_T.ply")), help="a mesh file (default: bundled dev00 body)")
    ap.add_argument("--folder", help="benchmark every .ply in this folder instead of --mesh")
    ap.add_argument("--repeats", type=int, default=5, help="timed calls per measurement (default 5)")
    ap.add_argument("--resolutions", type=int, nargs="+", default=list(RESOLUTIONS))
    ap.add_argument("--device", default="cpu", help='Warp device, e.g. "cuda:0" (default cpu)')
    ap.add_argument("--cold", action="store_true", help="use a fresh, empty Warp kernel cache (compile the kernels)")
    ap.add_argument("--profile", action="store_true", help="cProfile of 10 calls at R=150 on the first mesh")
    ap.add_argument("--no-open3d", action="store_true", help="skip open3d even if it is installed")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")

    paths = sorted(Path(args.folder).glob("*.ply")) if args.folder else [Path(args.mesh)]
    if not paths:
        ap.error(f"no .ply files in {args.folder}")

    t0 = time.perf_counter()
    import warp as wp

    if args.cold:
        cold_dir = tempfile.mkdtemp(prefix="warp-cold-cache-")
        atexit.register(shutil.rmtree, cold_dir, ignore_errors=True)
        wp.config.kernel_cache_dir = cold_dir
    wp.init()
    t_init = time.perf_counter() - t0
    cache_dir = wp.config.kernel_cache_dir
    before = cached_modules(cache_dir)

    from autorig_warp.voxelize import voxelize

    first_mesh, _ = load(paths[0])
    t0 = time.perf_counter()
    voxelize(first_mesh, 150, device=args.device)
    t_first = time.perf_counter() - t0
    compiled = cached_modules(cache_dir) - before
    cache_state = (
        "cold: the kernels were compiled in this call" if compiled else "warm: the compiled kernels were loaded from it"
    )

    print(f"autorig_warp.voxelize benchmark  (warp {wp.__version__}, device {wp.get_device(args.device)}, "
          f"numpy {np.__version__}, trimesh {trimesh.__version__}, {os.cpu_count()} CPUs)")
    print(f"import warp + wp.init(): {t_init * 1e3:.0f} ms")
    print(f"first voxelize call (R=150, {first_mesh.name}): {t_first * 1e3:.0f} ms; kernel cache {cache_dir} was {cache_state}")
    try:
        import open3d  # noqa: F401

        o3d_note = "open3d: VoxelGrid.create_from_triangle_mesh, surface only (no fill), median of the same repeats"
    except ImportError:
        o3d_note = "open3d: not installed (import open3d failed), skipped"
    print(
        "ours: median of --repeats warm calls of voxelize() after a warm-up at each R, perf_counter around "
        "the whole call\ntrimesh: median of mesh.voxelized(pitch).fill() calls at the same pitch "
        "after an untimed one (3 when that took > 1 s), on the mesh shifted < 1 voxel onto our lattice\n"
        "IoU: our non-empty voxels vs trimesh's filled voxels, matched by voxel-centre world position "
        "(resid: largest match residual, voxels)\n" + o3d_note
    )

    all_rows = []
    for path in paths:
        all_rows += bench_mesh(path, args, voxelize)

    if len(paths) > 1:
        print(f"\nover {len(paths)} meshes (median): ")
        for res in args.resolutions:
            r = [row for row in all_rows if row[0] == res]
            print(
                f"  R={res}: ours {statistics.median(x[1] for x in r) * 1e3:.1f} ms, "
                f"trimesh {statistics.median(x[2] for x in r) * 1e3:.1f} ms, "
                f"ratio {statistics.median(x[2] / x[1] for x in r):.1f}x "
                f"(min {min(x[2] / x[1] for x in r):.1f}x), IoU {statistics.median(x[3] for x in r):.3f}"
            )

    if args.profile:
        import cProfile
        import pstats

        print(f"\ncProfile of 10 calls of voxelize({first_mesh.name}, 150), by own time:")
        prof = cProfile.Profile()
        prof.enable()
        for _ in range(10):
            voxelize(first_mesh, 150, device=args.device)
        prof.disable()
        pstats.Stats(prof, stream=sys.stdout).sort_stats("tottime").print_stats(8)


if __name__ == "__main__":
    main()
