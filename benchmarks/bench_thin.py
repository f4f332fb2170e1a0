"""Benchmark §3 thinning against scikit-image's skeletonize (Lee 1994).

For each body and each resolution R, the filled voxels of ``voxelize(mesh, R)``
are thinned by ``thin_mask`` (both orders) and by ``skimage.morphology.skeletonize``
on the same boolean volume, in the same process, interleaved. Each time is the
median of ``--repeats`` runs after one warm-up run (Warp compiles its kernels on
the first launch; that cold first call is timed separately, in a fresh process
with an empty kernel cache when ``--cold`` is given).

Reported per run: time (s, median), time ratio ours / scikit-image, skeleton
voxels, end points (1 neighbour) and branch points (> 2 neighbours) on 26
neighbours, Euler numbers (26-connectivity) of input and results, 26-components,
and the mean distance (voxels) of skeleton voxels to the medial axis, taken as
the ridge of the Euclidean distance transform: voxels whose distance value is
a local maximum (>= both neighbours) along at least 7 of the 13 lattice
directions.

    python benchmarks/bench_thin.py                      # bundled bodies
    python benchmarks/bench_thin.py --folder ../shared/data/bodies_dev --cold
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage

RESOLUTIONS = (100, 130, 150, 200)


def median_time(fn, repeats: int) -> tuple:
    times, result = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), result


def point_counts(skel: np.ndarray) -> tuple:
    nbrs = ndimage.convolve(skel.astype(np.int32), np.ones((3, 3, 3), np.int32), mode="constant") - 1
    return int((skel & (nbrs == 1)).sum()), int((skel & (nbrs > 2)).sum())


def medial_ridge(volume: np.ndarray) -> np.ndarray:
    dist = ndimage.distance_transform_edt(np.pad(volume, 1))
    ridge = np.zeros(dist.shape, bool)
    core = (slice(1, -1),) * 3
    dirs = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1), (0, 1, 1), (0, 1, -1),
            (1, 1, 1), (1, 1, -1), (1, -1, 1), (1, -1, -1)]
    votes = np.zeros(dist.shape, np.int32)
    for d in dirs:
        fwd = np.roll(dist, shift=tuple(-np.array(d)), axis=(0, 1, 2))
        bwd = np.roll(dist, shift=d, axis=(0, 1, 2))
        votes += (dist >= fwd) & (dist >= bwd)
    # a medial voxel is a local maximum across the shape in most directions: a
    # tube's axis in all 13 but those along it, a slab's mid-plane in 9 of 13
    ridge = (votes >= 7) & (dist > 0)
    return ridge[core]


def distance_to(mask_from: np.ndarray, target: np.ndarray) -> float:
    if not mask_from.any() or not target.any():
        return float("nan")
    return float(ndimage.distance_transform_edt(~target)[mask_from].mean())


def cold_start(mesh_path: Path) -> str:
    """Time the first thin() call in a fresh process with an empty kernel cache."""
    code = (
        "import time, warp as wp, tempfile; wp.config.kernel_cache_dir = tempfile.mkdtemp(); wp.config.quiet = True\n"
        "from autorig_warp.io.mesh import load_mesh; from autorig_warp.voxelize import voxelize\n"
        "from autorig_warp.thin import thin\n"
        f"g = voxelize(load_mesh({str(mesh_path)!r}), 150)\n"
        "t = time.perf_counter(); thin(g); t1 = time.perf_counter() - t\n"
        "t = time.perf_counter(); thin(g); t2 = time.perf_counter() - t\n"
        "print(f'{t1:.3f} {t2:.4f}')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    first, second = out.stdout.split()[-2:]
    return f"cold first thin() at R=150 (empty kernel cache, includes compiling): {first} s; second call {second} s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--folder", type=Path, help="folder of .ply bodies (default: the bundled bodies)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--resolutions", type=int, nargs="+", default=list(RESOLUTIONS))
    ap.add_argument("--cold", action="store_true", help="also time a cold start in a fresh process")
    args = ap.parse_args(argv)

    import warp as wp

    wp.config.quiet = True
    from skimage.measure import euler_number
    from skimage.morphology import skeletonize

    from autorig_warp.data import BODIES, data_path
    from autorig_warp.io.mesh import load_mesh
    from autorig_warp.thin import thin_mask
    from autorig_warp.voxelize import voxelize

    if args.folder:
        paths = sorted(p for p in args.folder.glob("*.ply") if not p.name.startswith("template"))
    else:
        paths = [data_path(b + ".ply") for b in BODIES]
    print(f"bodies: {len(paths)}; resolutions {args.resolutions}; median of {args.repeats} warm runs each "
          f"(after one warm-up), ours and scikit-image interleaved in one process; {os.cpu_count()} cores")
    if args.cold:
        print(cold_start(paths[0]))

    header = ("body", "R", "filled", "ours_s", "dist_s", "skimage_s", "ratio", "vox o/d/s", "ends o/d/s",
              "branch o/d/s", "euler in/o/d/s", "comps in/o/s", "medial o/d/s")
    print(" | ".join(header))
    ratios = {r: [] for r in args.resolutions}
    for path in paths:
        mesh = load_mesh(path)
        for r in args.resolutions:
            vol = voxelize(mesh, r).filled
            thin_mask(vol)  # warm-up (compiles once per process)
            thin_mask(vol, order="distance")
            skeletonize(vol)
            t_ours, (ours, _) = median_time(lambda: thin_mask(vol), args.repeats)
            t_dist, (dist, _) = median_time(lambda: thin_mask(vol, order="distance"), args.repeats)
            t_sk, sk = median_time(lambda: skeletonize(vol).astype(bool), args.repeats)
            ratios[r].append(t_ours / t_sk)
            ridge = medial_ridge(vol)
            pc = [point_counts(s) for s in (ours, dist, sk)]
            eul = [euler_number(s, connectivity=3) for s in (vol, ours, dist, sk)]
            comps = [ndimage.label(s, np.ones((3, 3, 3)))[1] for s in (vol, ours, sk)]
            med = [distance_to(s, ridge) for s in (ours, dist, sk)]
            row = (
                path.stem, r, int(vol.sum()), f"{t_ours:.4f}", f"{t_dist:.4f}", f"{t_sk:.4f}", f"{t_ours / t_sk:.2f}",
                "/".join(str(int(s.sum())) for s in (ours, dist, sk)),
                "/".join(str(p[0]) for p in pc), "/".join(str(p[1]) for p in pc),
                "/".join(str(e) for e in eul), "/".join(str(c) for c in comps),
                "/".join(f"{m:.2f}" for m in med),
            )
            print(" | ".join(str(x) for x in row), flush=True)
    print("\nmedian time ratio ours('paper' order) / scikit-image, per R over bodies:")
    for r, vals in ratios.items():
        print(f"  R={r}: {np.median(vals):.2f}x  (min {min(vals):.2f}, max {max(vals):.2f})")
    print("o = ours, order='paper'; d = ours, order='distance'; s = scikit-image skeletonize (Lee 1994)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
