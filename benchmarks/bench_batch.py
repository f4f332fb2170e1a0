"""Benchmark batch fitting: one `autorig fit` process per mesh against
fit_many on 1 and 2 local workers and on a Dask LocalCluster of 2 workers.

The inputs: the bundled bodies (and those of ``--folder``), repeated to
``--meshes`` files (symbolic links with their truth JSON, so each is a mesh of
its own name). Each way of running is timed from its start to its last row,
start-up included (``total``); ``steady`` is the meshes per minute once the
workers are up (``meshes / (total - slowest worker start-up)``). The
process-per-mesh loop runs ``python -m autorig_warp fit MESH --out DIR`` on
``--process-sample`` of the meshes (it is slow; its per-mesh time is what
scales) and its throughput is per mesh of that sample. The Dask cluster is
started before its clock (a cluster is already up when one submits to it);
the workers' warm-up (imports, Warp kernels) is inside it, as for the pool.

Then where a worker's time goes per mesh (its rows' own clocks: the fit's
stages, the binding, writing, the joint error, the rest) and the ceiling of
the 1-worker ratio those times allow (see :func:`ceiling`); the overheads
that decide a large run: the driver writing one manifest row, and the Dask
scheduler's rate on empty tasks, and an extrapolation to 100,000 meshes on N
machines.

    python benchmarks/bench_batch.py
    python benchmarks/bench_batch.py --folder ../shared/data/bodies_dev

``--compare`` runs only the local pool against Dask (2 workers each, and
Dask with the allocator its nanny's environment sets), in turns, with each
run's per-mesh timeline and the CPU of all processes
(:mod:`batch_timeline`): on a machine others load, the ratio of one pair
swings by a factor of two, so take the median over rounds.

    python benchmarks/bench_batch.py --compare --folder ../shared/data/bodies_dev --meshes 24 --repeats 5
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def make_inputs(folders, count: int, where: Path) -> list:
    """``count`` mesh links (name_k.ply, and name_k.json for the truth) cycling over the bodies."""
    from autorig_warp.data import find_bodies

    bodies = [b for folder in folders for b in find_bodies(folder)]
    where.mkdir(parents=True)
    paths = []
    for k in range(count):
        name, _, mesh, truth = bodies[k % len(bodies)]
        link = where / f"{name}_{k:03d}{mesh.suffix}"
        link.symlink_to(mesh.resolve())
        (where / f"{name}_{k:03d}.json").symlink_to(truth.resolve())
        paths.append(link)
    return paths


def cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its finished children."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def process_loop(paths, resolution: int, out: Path, skin: bool = True) -> tuple:
    t, c = time.perf_counter(), cpu_s()
    for p in paths:
        subprocess.run([sys.executable, "-m", "autorig_warp", "fit", str(p), "--out", str(out / p.stem),
                        "--resolution", str(resolution)] + ([] if skin else ["--no-skin"]),
                       check=True, capture_output=True)
    return time.perf_counter() - t, cpu_s() - c


def batch(paths, out: Path, resolution: int, **kw):
    from autorig_warp.batch import fit_many

    t = time.perf_counter()
    summary = fit_many(paths, out=out, progress=False, resolution=resolution, skin=_SKIN[0], **kw)
    total = time.perf_counter() - t
    assert summary.count("ok") + summary.count("refused") == len(paths), summary.format()
    return total, summary


def cpu_of(run) -> tuple:
    """``run()``'s result and the CPU seconds it took here and in the children that ended within it."""
    c = cpu_s()
    out = run()
    return out, cpu_s() - c


def manifest_append_s(where: Path, rows: int = 300) -> float:
    """Seconds per manifest row, written as the driver writes them."""
    from autorig_warp.batch.manifest import Manifest

    row = {"name": "x" * 20, "input": "/data/" + "y" * 60, "status": "ok", "timings_s": {f"s{i}": 0.1 for i in range(10)}}
    with Manifest(where / "m") as m:
        t = time.perf_counter()
        for i in range(rows):
            m.append({**row, "i": i})
        return (time.perf_counter() - t) / rows


def folder_write_s(where: Path, counts=(100, 10_000)) -> dict:
    """Seconds to write one mesh folder as a batch does (``atomic_folder``
    with ``clean_stale=False``: build, fsync, rename) with ``count`` mesh
    folders already beside it, and seconds of the batch's one clean-up of a
    killed run's leftovers at its start (:func:`autorig_warp.batch.work.clean_leftovers`,
    which lists the folder once). Since commit 964ad58 a folder's write no
    longer lists its parent, so the first should not grow with ``count``."""
    from autorig_warp.batch.work import clean_leftovers
    from autorig_warp.io.atomic import atomic_folder

    out, made, times = where / "scan", 0, {}
    out.mkdir()
    for count in counts:
        while made < count:
            (out / f"mesh_{made:06d}").mkdir()
            made += 1
        t = time.perf_counter()
        for i in range(20):
            with atomic_folder(out / f"new_{count}_{i}", force=True, clean_stale=False) as tmp:
                (tmp / "rig.json").write_text("{}")
        write = (time.perf_counter() - t) / 20
        t = time.perf_counter()
        clean_leftovers(out)
        times[count] = (write, time.perf_counter() - t)
    shutil.rmtree(out)
    return times


def scheduler_rate(client, window: int, tasks: int = 2000) -> float:
    """Empty tasks per second through the Dask scheduler with ``window`` of them in flight."""
    from distributed import as_completed

    def noop(i):
        return i

    t = time.perf_counter()
    ac = as_completed([client.submit(noop, k, pure=False) for k in range(min(window, tasks))])
    k = min(window, tasks)
    for _ in ac:
        if k < tasks:
            ac.add(client.submit(noop, k, pure=False))
            k += 1
    return tasks / (time.perf_counter() - t)


_CLUSTER_START = []
_SKIN = [True]


def _spin(n: int) -> None:
    x = 0
    for i in range(n):
        x += i


def parallel_ceiling(n: int = 10_000_000) -> float:
    """How much more work 2 processes get done than 1 on this machine right
    now (a pure-Python loop): 2.0 on two idle cores, less when others run
    (a CPU share per session caps it at 1.0). The 2-worker target can be met
    only where this is near 2."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")

    def run(k: int) -> float:
        procs = [ctx.Process(target=_spin, args=(n,)) for _ in range(k)]
        t = time.perf_counter()
        for p in procs:
            p.start()
        for p in procs:
            p.join()
        return time.perf_counter() - t

    return 2 * run(1) / run(2)


def local_cluster():
    import distributed

    t = time.perf_counter()
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                       processes=True, silence_logs=40)
    _CLUSTER_START.append(time.perf_counter() - t)
    return cluster


def dask_batch(paths, out: Path, resolution: int):
    """fit_many on a fresh LocalCluster (closed after, so that its workers' CPU is counted)."""
    import distributed

    with local_cluster() as cluster, distributed.Client(cluster) as client:
        return batch(paths, out, resolution, client=client)


def scheduler_rates() -> tuple:
    import distributed

    with local_cluster() as cluster, distributed.Client(cluster) as client:
        return scheduler_rate(client, 4), scheduler_rate(client, 500)


def report_row(label: str, n: int, total: float, cpu: float, startup=None) -> dict:
    steady = total - max(startup) if startup else total
    per_min, steady_min = 60 * n / total, 60 * n / steady
    ups = f", start-up per worker {statistics.median(startup):.2f} s" if startup else ""
    print(f"  {label:<34} {n:3d} meshes {total:7.2f} s  {per_min:6.1f} meshes/min (steady {steady_min:6.1f})  "
          f"CPU {cpu / n:.3f} s/mesh{ups}")
    return {"total": total, "per_min": per_min, "steady_min": steady_min, "n": n, "cpu_per_mesh": cpu / n}


def breakdown(rows) -> dict:
    """Mean seconds per mesh inside a worker, by part, from the manifest rows
    (the worker's own clocks): the fit's stages but the binding, the binding,
    writing the folder, the joint error, and the rest (hashing the input,
    the memory check, the template, the row)."""
    rows = [r for r in rows if r["status"] == "ok"]
    parts = {"fit stages": 0.0, "bind": 0.0, "write": 0.0, "evaluate": 0.0, "rest": 0.0, "total": 0.0}
    for r in rows:
        t = r["timings_s"]
        stages = sum(v for k, v in t.items() if k not in ("total", "write", "evaluate", "bind"))
        parts["fit stages"] += stages
        parts["bind"] += t.get("bind", 0.0)
        parts["write"] += t.get("write", 0.0)
        parts["evaluate"] += t.get("evaluate", 0.0)
        parts["rest"] += t["total"] - stages - t.get("bind", 0.0) - t.get("write", 0.0) - t.get("evaluate", 0.0)
        parts["total"] += t["total"]
    parts = {k: v / max(1, len(rows)) for k, v in parts.items()}
    print("  inside the worker, mean per mesh: " + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in parts.items()))
    return parts


def ceiling(process_s: float, total_s: float, summary) -> None:
    """What 1-worker ratio the per-mesh work allows.

    One process per mesh costs P = S + w (S its start-up: interpreter,
    imports, Warp, first use; w the mesh's work); a batch of n costs
    U + n (w + h) + E (U the worker's start-up, h the hand-over, E the
    end). The ratio n P / (U + n (w + h) + E) tends to P / (w + h): the 10x
    target needs w + h <= P / 10 however many meshes, and at n meshes
    w + h <= (n P / 10 - U - E) / n.
    """
    rows = [r for r in summary.rows.values() if r["status"] == "ok"]
    n = len(summary.rows)
    inside = sum(r["timings_s"]["total"] for r in rows) / max(1, len(rows))
    up = max(summary.startup_s) if summary.startup_s else 0.0
    rest = total_s - up - n * inside  # hand-over, the driver's own start and the workers' end
    need_n = (n * process_s / 10 - up - max(rest, 0.0)) / n
    print(f"  ceiling: one process per mesh P = {process_s:.2f} s; in the batch w = {inside:.3f} s a mesh inside "
          f"the worker, worker start-up U = {up:.2f} s, the rest {rest:.2f} s in all; ratio now "
          f"{n * process_s / total_s:.2f}x, with no start-up nor hand-over {process_s / inside:.2f}x. "
          f"10x needs w <= {process_s / 10 * 1e3:.0f} ms a mesh (any n), <= {need_n * 1e3:.0f} ms at n = {n}")


def extrapolate(per_mesh_s: float, cores: int, row_s: float, sched_rate: float, startup_s: float,
                written: int, files: int) -> None:
    """100,000 meshes on N machines of ``cores`` workers, from the measured per-mesh time."""
    meshes = 100_000
    print(f"\n100,000 meshes, from {per_mesh_s * 1000:.0f} ms per mesh per worker (measured above), "
          f"{cores} workers per machine, {startup_s:.1f} s worker start-up:")
    limits = {"driver writing manifest rows": 1 / row_s, "Dask scheduler (empty tasks, 500 in flight)": sched_rate}
    for n in (1, 10, 100, 1000):
        rate = n * cores / per_mesh_s
        capped = min([rate] + list(limits.values()))
        hours = (meshes / capped + startup_s) / 3600
        limit = "workers" if capped == rate else min(limits, key=limits.get)
        print(f"  N = {n:5d}: {capped:8.0f} meshes/s -> {hours * 60:8.1f} min  (bound by: {limit})")
    for what, cap in limits.items():
        print(f"  the {what} caps at {cap:.0f} meshes/s: reached with {cap * per_mesh_s / cores:.0f} machines")
    print(f"  not measured here: the shared file system. Each mesh is read once (its size) and writes "
          f"{written / 1e3:.0f} kB in {files} files, a folder and a rename (measured on one folder above); at "
          f"hundreds of meshes/s that is {written * 300 / 1e6:.0f} MB/s and ~{(files + 2) * 300} metadata "
          "operations/s, where a network file system's metadata rate is the likely first limit")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--folder", type=Path, action="append", default=[], help="more bodies (NAME.ply + NAME.json)")
    ap.add_argument("--meshes", type=int, default=40)
    ap.add_argument("--resolution", type=int, default=150)
    ap.add_argument("--process-sample", type=int, default=8, help="meshes run as one process each")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--no-skin", action="store_true", help="fit the rig only, as autorig fit --no-skin")
    ap.add_argument("--compare", action="store_true",
                    help="only the local pool against Dask (2 workers each), in turns, with their timelines")
    args = ap.parse_args(argv)

    from autorig_warp.data import data_path

    _SKIN[0] = not args.no_skin
    tmp = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    paths = make_inputs([data_path()] + args.folder, args.meshes, tmp / "in")
    print(f"{len(paths)} meshes at R = {args.resolution}{' (rig only)' if args.no_skin else ', rig and skin'} "
          f"({os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f} at the start: other work on the machine slows every row), in {tmp}")
    # the Warp kernel cache is filled once, so no way of running pays the first compile
    process_loop(paths[:1], args.resolution, tmp / "warm", _SKIN[0])
    if args.compare:
        from batch_timeline import compare

        compare(paths, tmp, args.resolution, args.repeats, batch, local_cluster)
        return 0

    print(f"\nthroughput, start-up included (fit_many: median of {args.repeats} runs, interleaved; CPU: "
          "user + system of every process, start-up included):")
    sample = paths[: args.process_sample]
    total, cpu = process_loop(sample, args.resolution, tmp / "proc", _SKIN[0])
    proc = report_row(f"one process per mesh ({len(sample)} of them)", len(sample), total, cpu)
    runs = {"1 worker": [], "2 workers": [], "dask": []}
    for k in range(args.repeats):
        runs["1 worker"].append(cpu_of(lambda: batch(paths, tmp / f"j1_{k}", args.resolution, jobs=1)))
        runs["2 workers"].append(cpu_of(lambda: batch(paths, tmp / f"j2_{k}", args.resolution, jobs=2)))
        if not args.no_dask:
            runs["dask"].append(cpu_of(lambda: dask_batch(paths, tmp / f"dask_{k}", args.resolution)))

    def median_run(label, key):
        (total, summary), cpu = sorted(runs[key], key=lambda r: r[0][0])[len(runs[key]) // 2]
        return report_row(label, len(paths), total, cpu, summary.startup_s), summary

    one, s1 = median_run("fit_many, 1 worker", "1 worker")
    two, _ = median_run("fit_many, 2 workers", "2 workers")
    dask, rate, rate_2 = None, float("inf"), None
    if not args.no_dask:
        dask, _ = median_run("Dask LocalCluster, 2 workers", "dask")
        print(f"  (each LocalCluster took {statistics.median(_CLUSTER_START):.2f} s to start, outside its clock; "
              "its CPU includes the scheduler's and the nannies')")
        rate_2, rate = scheduler_rates()

    print(f"\ntargets (load average now {os.getloadavg()[0]:.1f}; 2 processes get {parallel_ceiling():.2f}x "
          "the work of 1 done on this machine now, a pure-Python loop: the ceiling of the 2-worker ratio):")
    checks = [("fit_many 1 worker vs one process per mesh", "per_min", one, proc, 10.0),
              ("fit_many 2 workers vs 1 worker", "per_min", two, one, 1.7)]
    if dask:
        checks.append(("Dask LocalCluster vs local pool (2 workers)", "per_min", dask, two, 1 / 1.15))
    for what, key, a, b, target in checks:
        ratio = a[key] / b[key]
        print(f"  {what:<46} {ratio:6.2f}x  (target >= {target:.2f}x: {'met' if ratio >= target else 'NOT met'}); "
              f"CPU per mesh {a['cpu_per_mesh']:.3f} s vs {b['cpu_per_mesh']:.3f} s")
    row_s = manifest_append_s(tmp)
    scan = folder_write_s(tmp)
    print("one folder written as the batch writes it (no listing of the batch folder): "
          + ", ".join(f"{w * 1e3:.2f} ms with {n:,} folders beside it" for n, (w, _) in scan.items())
          + "; the batch's one clean-up at its start: "
          + ", ".join(f"{c * 1e3:.1f} ms for {n:,} folders" for n, (_, c) in scan.items())
          + f" (~{scan[max(scan)][1] / max(scan) * 1e5:.1f} s once at 100,000)")
    print(f"\noverheads: manifest row {row_s * 1e3:.3f} ms (append, fsync twice a second); "
          + (f"Dask scheduler, empty tasks: {rate_2:.0f}/s with 4 in flight as fit_many keeps on 2 workers "
             f"(round-trip bound), {rate:.0f}/s with 500 in flight as on a large cluster (scheduler, client "
             "and workers sharing this machine's cores: a lower bound)" if dask else "Dask not run"))
    per_mesh = 60.0 / one["steady_min"]
    inside = statistics.median(r["timings_s"]["total"] for r in s1.rows.values())
    print(f"per mesh, 1 worker: {per_mesh * 1e3:.0f} ms of wall time once started, of which {inside * 1e3:.0f} ms "
          "inside the worker (median; read, fit, write, evaluate); the rest is the hand-over")
    breakdown(s1.rows.values())
    ceiling(proc["total"] / proc["n"], one["total"], s1)
    folder = next(p for p in (tmp / "j1_0").iterdir() if p.is_dir())
    written = sum(f.stat().st_size for f in folder.iterdir())
    extrapolate(per_mesh, os.cpu_count() or 1, row_s, rate, statistics.median(s1.startup_s),
                written, len(list(folder.iterdir())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
