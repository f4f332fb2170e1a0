"""Benchmark the whole fit: fit_rig() warm, per stage, and the `autorig fit`
process cold and warm.

1. In this process: one warm-up fit (Warp compiles or loads its kernels), then
   ``--repeats`` fits of each body; per stage, the median of FitResult.timings;
   the total is the median of the per-run sums. The mesh is loaded from disk
   every run (the "load" stage), as the command line does.
2. Whole processes: ``python -m autorig_warp fit BODY --out TMP`` timed from
   start to exit, (a) cold: Warp's kernel cache pointed at an empty folder
   (WARP_CACHE_PATH), so the kernels compile; (b) warm: the normal cache,
   after one run has filled it. Median of ``--process-repeats`` runs each.
3. Peak resident memory (``getrusage``'s maxrss) of this process and of the
   largest command-line run.

``--peer PATH`` instead compares this checkout's fit with another checkout's
(a ``git worktree`` of an older commit, say) in the same run: two worker
processes, one importing each checkout's ``autorig_warp`` (PYTHONPATH), each
warmed up by one fit; then ``--repeats`` rounds, in each of which every body
is fitted once by each worker in turn (which one goes first alternates, so
neither gets the quieter moment of a round). Both call
``fit_rig(path, resolution=R)`` with their defaults and ``skin=False`` where
the checkout's fit_rig has that option (an older one does not bind). Printed:
per body the median wall time of the call (the mesh read from disk
included) of both and their ratio, the median of the ratios, and the median
of each stage (FitResult.timings) of both.

    python benchmarks/bench_fit.py
    python benchmarks/bench_fit.py --folder ../shared/data/bodies_dev
    git worktree add /tmp/base 7aa837f
    python benchmarks/bench_fit.py --peer /tmp/base --folder ../shared/data/bodies_dev
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def process_time(args, env) -> float:
    t = time.perf_counter()
    subprocess.run(args, env=env, check=True, capture_output=True)
    return time.perf_counter() - t


def peak_rss_mib(who=None) -> float:
    """Peak resident memory (MiB) of this process, or of its finished children."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF if who is None else resource.RUSAGE_CHILDREN)
    return usage.ru_maxrss / 1024  # kilobytes on Linux


def worker() -> int:
    """One checkout's fits, on request: a JSON line per fit on stdin
    ({"path", "resolution"}) and one back on stdout ({"wall", "timings",
    "module"} or {"error"}). Everything the libraries print goes to stderr."""
    import inspect
    import json

    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    import warp as wp

    wp.config.quiet = True
    wp.config.log_level = wp.LOG_WARNING
    import autorig_warp as ar

    options = {"skin": False} if "skin" in inspect.signature(ar.fit_rig).parameters else {}
    for line in sys.stdin:
        req = json.loads(line)
        try:
            t = time.perf_counter()
            res = ar.fit_rig(req["path"], resolution=req["resolution"], **options)
            wall = time.perf_counter() - t
            reply = {"wall": wall, "timings": res.timings, "module": ar.__file__}
        except Exception as exc:  # reported by the driver, per body
            reply = {"error": f"{type(exc).__name__}: {exc}"}
        out.write(json.dumps(reply) + "\n")
    return 0


class _Peer:
    """A worker process (:func:`worker`) importing the package of ``root``;
    ``threads``: numpy's BLAS threads in it (None: the environment's)."""

    def __init__(self, root: Path, threads=None):
        env = dict(os.environ, PYTHONPATH=str(root.resolve()))
        if threads:
            env.update({k: str(threads) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")})
        self.root = root
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"], env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, cwd=tempfile.gettempdir())

    def fit(self, path: Path, resolution: int) -> dict:
        import json

        self.proc.stdin.write(json.dumps({"path": str(path), "resolution": resolution}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the worker of {self.root} ended")
        return json.loads(line)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait()


def compare_peer(paths: list, peer: Path, resolution: int, repeats: int, threads=None) -> int:
    """This checkout's fit against ``peer``'s, interleaved (module notes)."""
    here = Path(__file__).resolve().parents[1]
    workers = {"this": _Peer(here, threads), "peer": _Peer(peer, threads)}
    try:
        for name, w in workers.items():
            first = w.fit(paths[0], resolution)  # warm-up: kernels loaded, imports done
            if "error" in first:
                raise RuntimeError(f"{name} ({w.root}): {first['error']}")
            print(f"{name}: {Path(first['module']).parent.parent}")
        runs = {p.stem: {"this": [], "peer": []} for p in paths}
        for k in range(repeats):
            for i, path in enumerate(paths):
                turn = ("this", "peer") if (k + i) % 2 == 0 else ("peer", "this")
                for name in turn:
                    reply = workers[name].fit(path, resolution)
                    if "error" in reply:
                        print(f"  {path.stem}: {name} failed: {reply['error']}")
                        continue
                    runs[path.stem][name].append(reply)
    finally:
        for w in workers.values():
            w.close()
    blas = f"{threads} BLAS thread(s)" if threads else "BLAS threads as the environment sets them"
    print(f"fit_rig(path, resolution={resolution}, skin=False where it binds), median of {repeats} interleaved "
          f"warm runs per body, {blas}; wall time of the call, s")
    print(f"{'body':28s} {'this':>8s} {'peer':>8s} {'ratio':>6s}")
    ratios, stage_runs = [], {"this": [], "peer": []}
    for name, r in runs.items():
        if not r["this"] or not r["peer"]:
            continue
        a = float(np.median([x["wall"] for x in r["this"]]))
        b = float(np.median([x["wall"] for x in r["peer"]]))
        ratios.append(a / b)
        for who in stage_runs:
            stage_runs[who] += [x["timings"] for x in r[who]]
        print(f"{name:28s} {a:8.4f} {b:8.4f} {a / b:6.2f}")
    print(f"median ratio this/peer {np.median(ratios):.3f} over {len(ratios)} bodies "
          f"(min {min(ratios):.3f}, max {max(ratios):.3f})")
    stages = list(dict.fromkeys(s for who in stage_runs.values() for t in who for s in t))
    print("median per stage over all runs, ms:   " + "  ".join(f"{s:>10s}" for s in stages) + "       sum")
    for who, ts in stage_runs.items():
        med = [float(np.median([t.get(s, 0.0) for t in ts])) * 1e3 for s in stages]
        print(f"  {who:35s}" + "  ".join(f"{m:10.2f}" for m in med) + f"  {sum(med):8.2f}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--folder", type=Path, help="folder of .ply bodies (default: the bundled bodies)")
    ap.add_argument("--resolution", type=int, default=150)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--process-repeats", type=int, default=3)
    ap.add_argument("--peer", type=Path, help="another checkout (its repository root) to compare with")
    ap.add_argument("--threads", type=int, help="with --peer: numpy's BLAS threads in both workers (OPENBLAS_NUM_THREADS "
                    "...; on a busy machine OpenBLAS's idle threads spin, and a 27k-element dot product can take 30 ms)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker()

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import autorig_warp as ar
    from autorig_warp.data import BODIES, data_path

    paths = (sorted(p for p in args.folder.glob("*.ply") if not p.name.startswith("template"))
             if args.folder else [data_path(b + ".ply") for b in BODIES])
    if args.peer:
        return compare_peer([Path(p).resolve() for p in paths], args.peer, args.resolution, args.repeats, args.threads)
    print(f"fit_rig at R={args.resolution}: median of {args.repeats} warm runs per body after one warm-up; "
          f"{os.cpu_count()} cores, Warp {wp.config.version}, device cpu")
    ar.fit_rig(paths[0], resolution=args.resolution)  # warm-up
    stages, totals, peers = None, [], []
    for path in paths:
        runs, bare = [], []
        for _ in range(args.repeats):
            try:
                runs.append(ar.fit_rig(path, resolution=args.resolution).timings)
                # the peer, run in turn with it (the machine's load varies):
                # the same fit without the finger pass
                bare.append(ar.fit_rig(path, resolution=args.resolution, fingers=False).timings)
            except ar.FitError as exc:
                print(f"  {path.stem}: fit failed: {exc}")
                break
        if not runs:
            continue
        peers.append((path.stem, float(np.median([sum(r.values()) for r in runs[:len(bare)]])),
                      float(np.median([sum(r.values()) for r in bare]))))
        stages = stages or list(runs[0])
        med = {s: float(np.median([r[s] for r in runs])) for s in stages}
        total = float(np.median([sum(r.values()) for r in runs]))
        totals.append((path.stem, total, med))
    print(f"{'body':28s} {'total s':>8s}  " + "  ".join(f"{s:>10s}" for s in stages))
    for name, total, med in totals:
        print(f"{name:28s} {total:8.4f}  " + "  ".join(f"{med[s]:10.4f}" for s in stages))
    all_total = float(np.median([t for _, t, _ in totals]))
    share = {s: float(np.median([m[s] for _, _, m in totals])) for s in stages}
    print(f"median total {all_total:.4f} s; median share per stage: "
          + ", ".join(f"{s} {100 * share[s] / sum(share.values()):.0f}%" for s in stages))
    print("cost of the finger pass: the same fit with fingers=False run in turn with each fit (medians, s)")
    for name, full, bare in peers:
        print(f"  {name:28s} with {full:.4f}  without {bare:.4f}  ratio {full / bare:.2f}x")
    print(f"  median ratio {np.median([f / b for _, f, b in peers]):.2f}x")
    print(f"peak resident memory of this process after the fits: {peak_rss_mib():.0f} MiB "
          "(Python, numpy, scipy, trimesh and Warp included)")

    body = str(paths[0])
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "autorig_warp", "fit", body, "--out", str(Path(tmp) / "fit"),
               "--resolution", str(args.resolution), "--force"]
        cold, warm = [], []
        for k in range(args.process_repeats):
            env = dict(os.environ, WARP_CACHE_PATH=str(Path(tmp) / f"cache{k}"))
            cold.append(process_time(cmd, env))
        process_time(cmd, dict(os.environ))  # fill the normal cache
        for _ in range(args.process_repeats):
            warm.append(process_time(cmd, dict(os.environ)))
    print(f"`autorig fit {Path(body).name}` whole process (python start, imports, Warp init, fit, writing): "
          f"cold (empty kernel cache) median {np.median(cold):.2f} s of {len(cold)}, "
          f"warm median {np.median(warm):.2f} s of {len(warm)}; peak resident memory of the largest run: "
          f"{peak_rss_mib('children'):.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
