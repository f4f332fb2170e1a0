"""Where the time of a batch goes, mesh by mesh, on the local pool and on
Dask: ``python benchmarks/bench_batch.py --compare`` (see there).

For each mesh: when it was submitted, when it started on its worker, when
it finished there and when its row reached the driver (and so the
manifest); per run the workers' start-up, the idle gaps between meshes on
one worker, the share of the run the workers were busy, and the CPU of all
processes (a LocalCluster's scheduler, nannies and workers included).
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path


def cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its finished children."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


class _Timeline:
    """Capture, around one fit_many, when each mesh's row reached the driver
    (and on Dask when it was submitted and started on its worker), on
    time.monotonic()'s scale. The runner is caught where fit_many makes it."""

    def __init__(self):
        self.runner, self.arrived, self.rows = None, {}, {}

    def __enter__(self):
        from autorig_warp.batch import driver

        self._made, self.t0 = driver._runner, time.monotonic()

        def made(*a, **kw):
            runner, label = self._made(*a, **kw)
            self.runner, run = runner, runner.run

            def timed(tasks):
                for task, row in run(tasks):
                    self.arrived[task[0]], self.rows[task[0]] = time.monotonic(), row
                    yield task, row

            runner.run = timed
            return runner, label

        driver._runner = made
        return self

    def __exit__(self, *exc):
        from autorig_warp.batch import driver

        driver._runner = self._made
        self.t1 = time.monotonic()

    def summary(self) -> dict:
        """Per-mesh steps (medians, ms) and the workers' idle share.

        ``start`` on the local pool is the row's arrival less its time inside
        the worker (so the hand-back is counted in the idle gap); on Dask it
        is the worker's own event."""
        tl = getattr(self.runner, "timeline", {})
        first, gaps, queue_s, back_s, inside = {}, [], [], [], []
        by_worker = {}
        for name, t_arr in self.arrived.items():
            row = self.rows[name]
            total = row["timings_s"].get("total", 0.0)
            start = tl.get(name, {}).get("start", t_arr - total)
            inside.append(total)
            if name in tl and "start" in tl[name]:
                queue_s.append(start - tl[name]["submit"])
                back_s.append(t_arr - start - total)
            by_worker.setdefault(row.get("worker"), []).append((start, start + total, t_arr))
        for spans in by_worker.values():
            spans.sort()
            first[spans[0][0]] = spans[0][0] - self.t0
            gaps += [b[0] - a[1] for a, b in zip(spans, spans[1:])]
        busy = sum(inside) / (len(by_worker) * (self.t1 - self.t0)) if by_worker else 0.0
        med = lambda v: statistics.median(v) * 1e3 if v else float("nan")  # noqa: E731
        out = {"wall_s": self.t1 - self.t0, "first_start_s": min(first.values()), "inside_ms": med(inside),
               "gap_ms": med(gaps), "gap_max_ms": max(gaps) * 1e3 if gaps else float("nan"),
               "gap_sum_s": sum(gaps), "busy": busy, "workers": len(by_worker),
               "tail_s": self.t1 - max(self.arrived.values())}
        if queue_s:
            out.update(submit_to_start_ms=med(queue_s), finish_to_result_ms=med(back_s))
        ups = getattr(self.runner, "startup_s", [])
        if ups:
            out["startup_s"] = "/".join(f"{u:.2f}" for u in ups)
        if "(run)" in tl:
            out["warm_s"] = tl["(run)"]["start"] - tl["(run)"]["submit"]
        return out


def tree_cpu_s() -> float:
    """CPU seconds of this process, of its finished children and of its live
    descendants (a LocalCluster's nannies and workers, alive until it closes)."""
    import psutil

    live = 0.0
    for p in psutil.Process().children(recursive=True):
        try:
            t = p.cpu_times()
            live += t.user + t.system
        except psutil.Error:
            pass
    return cpu_s() + live


def _as_environ_says() -> None:
    """In a Dask worker: the thresholds its nanny's MALLOC_TRIM_THRESHOLD_=65536
    left (trim at 64 KiB, mmap at glibc's 128 KiB, not dynamic), as before
    :func:`autorig_warp.batch.cluster.restore_malloc`."""
    import ctypes

    from autorig_warp.batch import cluster

    mallopt = ctypes.CDLL(None).mallopt
    mallopt(cluster._M_MMAP_THRESHOLD, 128 << 10)
    mallopt(cluster._M_TRIM_THRESHOLD, 65536)


class _Unrestored:
    """fit_many's Dask warm-up plugin, then the worker's allocator put back as
    its environment had it: the 'before' of restore_malloc, in the same run."""

    def __enter__(self):
        from autorig_warp.batch import cluster

        base = self._base = cluster.WarpWarmUp

        class Plugin(base):
            async def setup(self, worker):
                await super().setup(worker)
                _as_environ_says()

        cluster.WarpWarmUp = Plugin
        return self

    def __exit__(self, *exc):
        from autorig_warp.batch import cluster

        cluster.WarpWarmUp = self._base


def compare(paths, tmp: Path, resolution: int, repeats: int, batch, local_cluster) -> None:
    """The local pool (2 workers), Dask (a LocalCluster of 2) and Dask with
    its workers' allocator as the nanny's environment sets it (before
    :func:`~autorig_warp.batch.cluster.restore_malloc`), in turns, ``repeats``
    times each; the ratios in each round and each run's timeline.
    ``batch`` and ``local_cluster`` are bench_batch's (fit_many timed; a
    LocalCluster of 2 one-thread workers)."""
    import distributed

    ratios, before_ratios, cpu = [], [], {"dask": [], "before": []}
    for k in range(repeats):
        load = os.getloadavg()
        c = tree_cpu_s()
        with _Timeline() as local:
            t_local, _ = batch(paths, tmp / f"cmp_local_{k}", resolution, jobs=2)
        c_local, c = tree_cpu_s() - c, None
        with local_cluster() as cluster, distributed.Client(cluster) as client:
            c = tree_cpu_s()
            with _Timeline() as dask:
                t_dask, _ = batch(paths, tmp / f"cmp_dask_{k}", resolution, client=client)
            c_dask = tree_cpu_s() - c
        with local_cluster() as cluster, distributed.Client(cluster) as client, _Unrestored():
            c = tree_cpu_s()
            with _Timeline() as before:
                t_before, _ = batch(paths, tmp / f"cmp_before_{k}", resolution, client=client)
            c_before = tree_cpu_s() - c
        ratios.append(t_local / t_dask)
        before_ratios.append(t_local / t_before)
        n = len(paths)
        cpu["dask"].append(c_dask / c_local)
        cpu["before"].append(c_before / c_local)
        print(f"  run {k}: load average {load[0]:.2f} {load[1]:.2f}; local {t_local:6.2f} s, dask {t_dask:6.2f} s, "
              f"dask as its environment set malloc {t_before:6.2f} s; dask/local throughput {ratios[-1]:.3f}x "
              f"(environ's malloc {before_ratios[-1]:.3f}x); CPU per mesh (all processes) local {c_local / n:.3f} s, "
              f"dask {c_dask / n:.3f} s, environ's malloc {c_before / n:.3f} s")
        for label, tl in (("local", local), ("dask", dask), ("dask-environ-malloc", before)):
            print(f"    {label:5s} " + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                                              for k, v in tl.summary().items()))
    for what, r in (("dask/local", ratios), ("dask with its environment's malloc/local", before_ratios)):
        print(f"  {what} throughput: median {statistics.median(r):.3f}x over {repeats} pairs "
              f"(min {min(r):.3f}, max {max(r):.3f})")
    for what, r in (("dask", cpu["dask"]), ("dask with its environment's malloc", cpu["before"])):
        print(f"  CPU of all processes, {what} / local: median {statistics.median(r):.3f} "
              f"(min {min(r):.3f}, max {max(r):.3f}; less sensitive to the others' load than wall time)")
    print(f"  load average now {os.getloadavg()[0]:.2f}")
