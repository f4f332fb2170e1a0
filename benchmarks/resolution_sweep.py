"""The paper's §6 resolution study: time and accuracy of the whole fit against R.

For every body of a folder (by default the bundled ones) and every resolution R
(voxels along the height; by default 100, 110, ..., 200, the paper's range),
``fit_rig(mesh, template, resolution=R)`` runs ``--repeats`` times after a
warm-up, and the script records:

- per-stage time (s), the median over the repeats, from ``FitResult.timings``
  (voxelize §2, thin §3, graph §4.1/§4.3, correspond §4.4, scale §5.1,
  adjust §5.2; the mesh is loaded once per body, outside the timed fit) and
  their sum, ``total``;
- the grid shape, surface and filled voxel counts, skeleton voxels, graph
  points, end points and junctions;
- whether the fit succeeded (a ``FitError`` is recorded with its message, not
  raised: the paper's method is meant for T-poses and some A-pose bodies fail);
- the mean error over the 22 core joints in % of the body's height
  (:func:`autorig_warp.evaluate.evaluate` against the body JSON's mixamo
  joints, height from its ``"height"``), for the fit and for its §5.1 scaled
  rig, beside the naive height-scaled baseline (which does not depend on R).

Warm-up: Warp loads (or, with an empty kernel cache, compiles) its kernels on
the first launch. One untimed fit at the first resolution runs before any
timing; its time is reported as the cold start of this process (kernels from
the cache). ``--cold`` also times the first fit in a fresh process with an
empty kernel cache (compiling included).

Output (``--out``, default ``out/resolution_sweep``): ``resolution_sweep.csv``
(one row per body and R), ``time_vs_resolution.png`` (per-stage time against
R), ``error_vs_resolution.png`` (core-22 error against R, the paper's best
band 121-149 shaded), ``voxels_vs_resolution.png`` (voxel counts against R);
and on stdout a table in the form of the paper's Table 1 (model, triangles,
resolution in voxels, time) beside the paper's own rows, then the means over
bodies at each R, so that a reader sees where the best resolution lies now.

    python benchmarks/resolution_sweep.py                                   # bundled bodies
    python benchmarks/resolution_sweep.py --folder ../shared/data/bodies_dev
    python benchmarks/resolution_sweep.py --resolutions 100 150 200 --repeats 3 --cold
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: The paper's range, step 10.
RESOLUTIONS = tuple(range(100, 201, 10))
#: FitResult.timings keys that are timed (the mesh is loaded once, outside):
#: "adjust" is §5.2 (method "paper"), "place" the articulated placement.
STAGES = ("voxelize", "thin", "graph", "correspond", "scale", "adjust", "place")
#: Paper section of each stage, for labels.
SECTIONS = {"voxelize": "§2", "thin": "§3", "graph": "§4.1/4.3", "correspond": "§4.4", "scale": "§5.1",
            "adjust": "§5.2", "place": "beyond the paper"}
#: Fit methods of :func:`autorig_warp.fit_rig`; the study is the paper's, the other is for comparison.
METHODS = ("paper", "articulated")
#: Where the paper found the best results (§6).
PAPER_BEST = (121, 149)
#: Table 1 of the paper: model, triangles, resolution (voxels X x Y x Z), time (s).
PAPER_TABLE = (
    ("Woman Mid. Res.", 28820, (130, 143, 23), 5.28006),
    ("Woman Low Res.", 12944, (129, 127, 25), 3.29999),
    ("Man Low Res.", 12944, (129, 127, 25), 3.389999),
    ("Alien Low Res.", 11408, (121, 115, 30), 2.90999),
)
PAPER_MACHINE = "HP Turion 64 X2 laptop, 2 GB, Windows XP, as a Maya plugin (2008)"

CSV_FIELDS = (
    ["body", "pose", "triangles", "method", "resolution", "grid_x", "grid_y", "grid_z", "surface_voxels", "filled_voxels",
     "skeleton_voxels", "graph_points", "end_points", "junctions", "ok", "failure", "core_error_pct",
     "scaled_core_error_pct", "baseline_core_error_pct"]
    + [f"t_{s}_s" for s in STAGES] + ["t_total_s", "repeats", "device"]
)


# ---------------------------------------------------------------------------
# progress


class Progress:
    """A text progress bar on stderr: a redrawn line on a terminal, a line
    every ~5 % otherwise (a log file or a notebook)."""

    def __init__(self, total: int, *, enabled: bool = True, stream=None, width: int = 30):
        self.total, self.done, self.width = max(int(total), 1), 0, width
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()
        self._last_pct = -100.0

    def step(self, label: str = "") -> None:
        self.done += 1
        if not self.enabled:
            return
        frac = self.done / self.total
        elapsed = time.perf_counter() - self.start
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        bar = "#" * int(round(frac * self.width))
        line = (f"[{bar:<{self.width}}] {self.done}/{self.total} {100 * frac:5.1f} %  "
                f"{elapsed:6.1f} s, ~{eta:5.1f} s left  {label}")
        if self.tty:
            self.stream.write("\r" + line[:150].ljust(150))
            if self.done == self.total:
                self.stream.write("\n")
            self.stream.flush()
        elif 100 * frac - self._last_pct >= 5 or self.done == self.total:
            self._last_pct = 100 * frac
            print(line, file=self.stream, flush=True)


# ---------------------------------------------------------------------------
# the sweep


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def measure(mesh, template, truth, height, resolution: int, repeats: int, *, method: str = "paper",
            device: str = "cpu", order: str = "paper") -> dict:
    """Fit ``repeats`` times at one resolution; per-stage medians, counts, errors.

    Returns a dict with the :data:`CSV_FIELDS` that do not name the body.
    """
    from autorig_warp.errors import FitError, InputError
    from autorig_warp.evaluate import evaluate
    from autorig_warp.pipeline import fit_rig

    row = {"method": method, "resolution": int(resolution), "repeats": int(repeats), "device": device}
    times = {s: [] for s in STAGES}
    result = None
    for _ in range(repeats):
        try:
            result = fit_rig(mesh, template, resolution=resolution, method=method, order=order, device=device)
        except (FitError, InputError) as exc:
            row.update(ok=False, failure=_one_line(exc))
            result = None
            break
        for s in STAGES:
            times[s].append(result.timings.get(s, float("nan")))
    if result is None:
        # a failed fit still has a grid and a skeleton to count: rebuild them once, untimed
        row.update(_counts_without_fit(mesh, resolution, device=device, order=order))
        for s in STAGES:
            row[f"t_{s}_s"] = float("nan")
        row["t_total_s"] = float("nan")
        row.setdefault("core_error_pct", float("nan"))
        row.setdefault("scaled_core_error_pct", float("nan"))
        return row
    row.update(ok=True, failure="")
    ran = [s for s in STAGES if np.isfinite(times[s]).all()]
    for s in STAGES:
        row[f"t_{s}_s"] = float(np.median(times[s])) if s in ran else float("nan")
    totals = np.sum([times[s] for s in ran], axis=0)
    row["t_total_s"] = float(np.median(totals))
    grid, graph = result.grid, result.graph
    row.update(
        grid_x=grid.shape[0], grid_y=grid.shape[1], grid_z=grid.shape[2],
        surface_voxels=int(grid.surface.sum()), filled_voxels=int(grid.filled.sum()),
        skeleton_voxels=int(result.skeleton.mask.sum()), graph_points=len(graph.points),
        end_points=len(graph.ends), junctions=len(graph.junctions),
    )
    row["core_error_pct"] = evaluate(result.rig, truth, height=height).core_mean
    row["scaled_core_error_pct"] = evaluate(result.scaled, truth, height=height).core_mean
    return row


def _counts_without_fit(mesh, resolution: int, *, device: str, order: str) -> dict:
    from autorig_warp.errors import InputError
    from autorig_warp.graph import skeleton_graph
    from autorig_warp.thin import thin
    from autorig_warp.voxelize import voxelize

    out = {}
    try:
        grid = voxelize(mesh, resolution, device=device)
        out.update(grid_x=grid.shape[0], grid_y=grid.shape[1], grid_z=grid.shape[2],
                   surface_voxels=int(grid.surface.sum()), filled_voxels=int(grid.filled.sum()))
        skel = thin(grid, order=order, device=device)
        out["skeleton_voxels"] = int(skel.mask.sum())
        graph = skeleton_graph(skel)
        out.update(graph_points=len(graph.points), end_points=len(graph.ends), junctions=len(graph.junctions))
    except InputError:
        pass
    return out


def sweep(bodies, resolutions=RESOLUTIONS, *, methods=("paper",), repeats: int = 5, device: str = "cpu",
          order: str = "paper", progress: bool = True) -> tuple:
    """Run the study.

    Parameters
    ----------
    bodies : list of (name, pose, mesh path, truth path)
        As :func:`find_bodies` returns.
    resolutions : sequence of int
    methods : sequence of str
        Fit methods (:data:`METHODS`); each body and R is fitted with each.
    repeats : int
        Timed fits per body and resolution (the median is kept).
    device, order : str
        As :func:`autorig_warp.fit_rig`.
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    rows : list of dict
        One per body, resolution and method, keys :data:`CSV_FIELDS`.
    info : dict
        ``cold_start_s`` (the warm-up fit), ``load_s`` (mesh loading, per body),
        ``machine``.
    """
    from autorig_warp.data import TEMPLATE_RIG, data_path
    from autorig_warp.evaluate import evaluate, naive_baseline, recorded_height
    from autorig_warp.io.mesh import load_mesh
    from autorig_warp.io.rig import load_rig
    from autorig_warp.pipeline import fit_rig

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    resolutions = [int(r) for r in resolutions]
    methods = list(methods)
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(f"methods must be some of {METHODS}, got {bad}")
    template = load_rig(data_path(TEMPLATE_RIG))
    template_height = recorded_height(data_path(TEMPLATE_RIG).with_suffix(".json"))
    info = {"machine": machine(device), "load_s": {}, "cold_start_s": float("nan")}
    rows = []
    bar = Progress(len(bodies) * len(resolutions) * len(methods), enabled=progress)
    for k, (name, pose, mesh_path, truth_path) in enumerate(bodies):
        t = time.perf_counter()
        mesh = load_mesh(mesh_path)
        info["load_s"][name] = time.perf_counter() - t
        truth = load_rig(truth_path)
        height = recorded_height(truth_path)
        base = naive_baseline(template, mesh, template_height=template_height)
        base_err = evaluate(base, truth, height=height).core_mean
        if k == 0:
            for m in methods:
                t = time.perf_counter()
                try:
                    fit_rig(mesh, template, resolution=resolutions[0], method=m, order=order, device=device)
                except Exception:  # noqa: BLE001 - the warm-up only loads the kernels; failures show below
                    pass
                if m == methods[0]:
                    info["cold_start_s"] = time.perf_counter() - t
        for r in resolutions:
            for m in methods:
                row = {"body": name, "pose": pose, "triangles": len(mesh.faces)}
                row.update(measure(mesh, template, truth, height, r, repeats, method=m, device=device, order=order))
                row["baseline_core_error_pct"] = base_err
                rows.append(row)
                bar.step(f"{name} R={r} {m} {'ok' if row['ok'] else 'FAILED'}")
    return rows, info


def cold_start_fresh(mesh_path, resolution: int = 150, device: str = "cpu") -> dict:
    """The first and second fit in a fresh process with an empty kernel cache (compiling included)."""
    code = (
        "import time, tempfile, warp as wp\n"
        "wp.config.kernel_cache_dir = tempfile.mkdtemp(); wp.config.quiet = True\n"
        "from autorig_warp.io.mesh import load_mesh\n"
        "from autorig_warp.pipeline import fit_rig\n"
        f"mesh = load_mesh({str(mesh_path)!r})\n"
        f"t = time.perf_counter(); fit_rig(mesh, resolution={int(resolution)}, device={device!r}); "
        "a = time.perf_counter() - t\n"
        f"t = time.perf_counter(); fit_rig(mesh, resolution={int(resolution)}, device={device!r}); "
        "b = time.perf_counter() - t\n"
        "print(f'{a:.4f} {b:.4f}')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    first, second = (float(v) for v in out.stdout.split()[-2:])
    return {"first_s": first, "second_s": second, "resolution": resolution}


def machine(device: str = "cpu") -> str:
    """One line naming the machine the numbers come from."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        import warp as wp

        wp.config.quiet = True
        wp.init()
        warp = f"Warp {wp.__version__}"
        if device != "cpu":
            warp += f", {device}: {wp.get_device(device).name}"
    except Exception:  # noqa: BLE001 - the line is informative only
        warp = "Warp ?"
    return f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}, " \
           f"Python {platform.python_version()}, {warp}, device {device}"


# ---------------------------------------------------------------------------
# reports


def write_csv(rows, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    return path


def read_csv(path) -> list:
    """Rows written by :func:`write_csv`, numbers converted back."""
    ints = {"triangles", "resolution", "grid_x", "grid_y", "grid_z", "surface_voxels", "filled_voxels",
            "skeleton_voxels", "graph_points", "end_points", "junctions", "repeats"}
    rows = []
    with open(path, newline="", encoding="utf-8") as f:
        for raw in csv.DictReader(f):
            row = {}
            for k, v in raw.items():
                if k == "ok":
                    row[k] = v == "True"
                elif k in ints:
                    row[k] = int(v) if v not in ("", None) else None
                elif k.startswith("t_") or k.endswith("_pct"):
                    row[k] = float(v) if v not in ("", None) else float("nan")
                else:
                    row[k] = v
            rows.append(row)
    return rows


def _nan_mean(values) -> float:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(vals)) if vals else float("nan")


def _of(rows, method=None) -> list:
    return [row for row in rows if method is None or row.get("method", "paper") == method]


def methods_in(rows) -> list:
    return list(dict.fromkeys(row.get("method", "paper") for row in rows))


def per_resolution(rows, method: str = "paper") -> list:
    """Means over bodies at each R for one method: one dict per R, sorted by R.
    Times and errors are means over the fits that succeeded."""
    rows = _of(rows, method)
    out = []
    for r in sorted({row["resolution"] for row in rows}):
        at = [row for row in rows if row["resolution"] == r]
        ok = [row for row in at if row["ok"]]
        entry = {
            "resolution": r,
            "bodies": len(at),
            "ok": len(ok),
            "grid": tuple(int(round(_nan_mean([row.get(f"grid_{a}") for row in at]))) for a in "xyz"),
            "core_error_pct": _nan_mean([row["core_error_pct"] for row in ok]),
            "scaled_core_error_pct": _nan_mean([row["scaled_core_error_pct"] for row in ok]),
            "t_total_s": _nan_mean([row["t_total_s"] for row in ok]),
        }
        for s in STAGES:
            entry[f"t_{s}_s"] = _nan_mean([row[f"t_{s}_s"] for row in ok])
        out.append(entry)
    return out


def best_resolution(rows, method: str = "paper", *, only_complete: bool = True) -> int | None:
    """The R with the lowest mean core error over bodies for ``method``.

    With ``only_complete``, only the R at which every body that fits at some
    R fits (a mean over fewer bodies is not comparable); ties: the lower R."""
    rows = _of(rows, method)
    table = per_resolution(rows, method)
    if only_complete:
        fits_somewhere = {row["body"] for row in rows if row["ok"]}
        table = [e for e in table
                 if {row["body"] for row in rows if row["resolution"] == e["resolution"] and row["ok"]}
                 >= fits_somewhere] or table
    table = [e for e in table if np.isfinite(e["core_error_pct"])]
    if not table:
        return None
    return min(table, key=lambda e: (round(e["core_error_pct"], 9), e["resolution"]))["resolution"]


def _fmt(v, spec=".3f") -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def table1(rows, info=None) -> str:
    """The paper's Table 1, this run's numbers in its form, and the means over
    bodies at each R (per method), as text."""
    lines = [f"Paper, Table 1 ({PAPER_MACHINE}):"]
    head = f"  {'model':<24} {'triangles':>9}  {'resolution (voxels)':<20} {'time (s)':>9}"
    lines += [head, "  " + "-" * (len(head) - 2)]
    for model, tris, (x, y, z), t in PAPER_TABLE:
        lines.append(f"  {model:<24} {tris:>9}  {f'{x} x {y} x {z}':<20} {t:>9.3f}")
    lines.append(f"  the paper's best resolution: R = {PAPER_BEST[0]}-{PAPER_BEST[1]} voxels along Y")
    paper_mean = float(np.mean([t for *_, t in PAPER_TABLE]))
    resolutions = sorted({row["resolution"] for row in rows})
    mid = min(resolutions, key=lambda r: (abs(r - sum(PAPER_BEST) / 2), r))
    for method in methods_in(rows):
        mrows = _of(rows, method)
        lines.append("")
        where = f"; {info['machine']}" if info else ""
        lines.append(f"This run, method {method!r}: each body at R = {mid} (nearest the middle of the paper's best "
                     f"band, {sum(PAPER_BEST) // 2}) and at its own lowest-error R{where}:")
        head = (f"  {'model':<26} {'triangles':>9}  {'R':>4} {'resolution (voxels)':<20} {'time (s)':>9} "
                f"{'speed-up':>8} {'core-22 err %':>13}")
        lines += [head, "  " + "-" * (len(head) - 2)]
        for body in dict.fromkeys(row["body"] for row in mrows):
            mine = [row for row in mrows if row["body"] == body]
            ok = [row for row in mine if row["ok"]]
            picks = [row for row in mine if row["resolution"] == mid]
            if ok:
                # listed even when it is the R above, so that every body has its lowest-error row
                picks.append(min(ok, key=lambda row: (round(row["core_error_pct"], 9), row["resolution"])))
            for k, row in enumerate(picks):
                shape = f"{row.get('grid_x')} x {row.get('grid_y')} x {row.get('grid_z')}"
                label = (body if k == 0 else "  lowest error")[:26]
                if row["ok"]:
                    speed = paper_mean / row["t_total_s"] if row["t_total_s"] > 0 else float("nan")
                    lines.append(f"  {label:<26} {row['triangles']:>9}  {row['resolution']:>4} {shape:<20} "
                                 f"{row['t_total_s']:>9.4f} {_fmt(speed, '.0f'):>8} {row['core_error_pct']:>13.2f}")
                else:
                    lines.append(f"  {label:<26} {row['triangles']:>9}  {row['resolution']:>4} {shape:<20} "
                                 f"{'failed':>9}   {row['failure'][:80]}")
        lines.append(f"  (speed-up: the paper's mean time, {paper_mean:.2f} s, over this one; the paper's is a Maya"
                     " plugin's on a 2008 laptop)")
        lines.append("")
        lines.append(f"Means over bodies at each R, method {method!r} (time and errors over the fits that succeeded):")
        last = "place" if method != "paper" else "adjust"
        head = (f"  {'R':>4} {'grid (mean)':<14} {'fits':>5} {'total s':>8} {'voxelize':>8} {'thin':>8} "
                f"{'graph':>8} {'corresp':>8} {'scale':>8} {last:>8} {'fit err %':>9} {'§5.1 %':>7}")
        lines += [head, "  " + "-" * (len(head) - 2)]
        best = best_resolution(rows, method)
        for e in per_resolution(rows, method):
            mark = "  <- lowest error" if e["resolution"] == best else ""
            band = " *" if PAPER_BEST[0] <= e["resolution"] <= PAPER_BEST[1] else "  "
            lines.append(
                f"  {e['resolution']:>4} {'x'.join(map(str, e['grid'])):<14} {e['ok']:>2}/{e['bodies']:<2} "
                + " ".join(f"{_fmt(e[k], '.4f'):>8}" for k in
                           ("t_total_s", "t_voxelize_s", "t_thin_s", "t_graph_s", "t_correspond_s", "t_scale_s",
                            f"t_{last}_s"))
                + f" {_fmt(e['core_error_pct'], '.2f'):>9} {_fmt(e['scaled_core_error_pct'], '.2f'):>7}{band}{mark}")
        lines.append("  (* inside the paper's best band; 'lowest error' among the R where every body that fits "
                     "anywhere fits; §5.1 %: the rig after scaling in parts only)")
        failures = [row for row in mrows if not row["ok"]]
        if failures:
            lines.append(f"  failures, method {method!r} ({len(failures)} of {len(mrows)} fits):")
            for body in dict.fromkeys(row["body"] for row in failures):
                rs = [row["resolution"] for row in failures if row["body"] == body]
                msg = next(row["failure"] for row in failures if row["body"] == body)
                lines.append(f"    {body} at R = {', '.join(map(str, rs))}: {msg[:120]}")
    base = _nan_mean({row["body"]: row["baseline_core_error_pct"] for row in rows}.values())
    lines.append("")
    lines.append(f"Naive height-scaled baseline (same at every R): {base:.2f} % core-22 error, mean over the bodies.")
    return "\n".join(lines)


STAGE_COLORS = {"voxelize": "#0072B2", "thin": "#E69F00", "graph": "#009E73", "correspond": "#CC79A7",
                "scale": "#56B4E9", "adjust": "#D55E00", "place": "#7B3294", "total": "#111111"}
METHOD_STYLES = {"paper": "-", "articulated": "--"}


def plot(rows, out, *, info=None) -> list:
    """Write ``time_vs_resolution.png``, ``error_vs_resolution.png`` and
    ``voxels_vs_resolution.png`` into ``out``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    methods = methods_in(rows)
    first = methods[0]
    bodies = list(dict.fromkeys(row["body"] for row in rows))
    written = []
    subtitle = info["machine"] if info else ""

    def band(ax):
        ax.axvspan(*PAPER_BEST, color="#dddddd", alpha=0.6, lw=0,
                   label=f"the paper's best R, {PAPER_BEST[0]}-{PAPER_BEST[1]}")

    # time against R: each stage (mean over bodies), and the total per body
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12.5, 6), constrained_layout=True)
    band(a1)
    for method in methods:
        table = per_resolution(rows, method)
        rs = np.array([e["resolution"] for e in table])
        stages = [s for s in STAGES if np.isfinite([e[f"t_{s}_s"] for e in table]).any()]
        for s in stages + ["total"]:
            if method != first and s in ("voxelize", "thin", "graph"):
                continue  # the same stages run whatever the method
            ys = np.array([e[f"t_{s}_s"] for e in table]) * 1e3
            label = (f"{s} ({SECTIONS[s]})" if s != "total" else "total") + (f", {method}" if len(methods) > 1 and
                                                                              s in ("total", "correspond", "scale")
                                                                              else "")
            a1.plot(rs, ys, "o" + METHOD_STYLES.get(method, "-"), color=STAGE_COLORS[s],
                    lw=2.4 if s == "total" else 1.4, ms=3.5, label=label)
    a1.set_yscale("log")
    a1.set_xlabel("resolution R (voxels along the height)")
    a1.set_ylabel("time per fit (ms; median of repeats, mean over bodies)")
    a1.set_title("time of each stage against R" + (" (dashed: articulated)" if len(methods) > 1 else ""))
    a1.grid(True, which="both", alpha=0.3)
    a1.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, frameon=False)
    band(a2)
    for body in bodies:
        mine = sorted((row for row in _of(rows, first) if row["body"] == body), key=lambda row: row["resolution"])
        a2.plot([row["resolution"] for row in mine], [row["t_total_s"] * 1e3 for row in mine], "o-", ms=3, lw=1.2,
                label=body)
    a2.set_xlabel("resolution R (voxels along the height)")
    a2.set_ylabel("total time per fit (ms)")
    a2.set_title(f"total time per body, method {first!r} (the paper: 2900-5300 ms)")
    a2.grid(True, alpha=0.3)
    a2.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, frameon=False)
    fig.suptitle(f"§6 resolution study, time ({subtitle})", fontsize=9)
    written.append(out / "time_vs_resolution.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)

    # error against R, one panel per method
    fig, axes = plt.subplots(1, len(methods), figsize=(7 * len(methods), 6.2), constrained_layout=True,
                             sharey=True, squeeze=False)
    base = _nan_mean({row["body"]: row["baseline_core_error_pct"] for row in rows}.values())
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, method in zip(axes[0], methods):
        band(ax)
        mrows = _of(rows, method)
        for k, body in enumerate(bodies):
            mine = sorted((row for row in mrows if row["body"] == body), key=lambda row: row["resolution"])
            color = colors[k % len(colors)]
            ax.plot([row["resolution"] for row in mine],
                    [row["core_error_pct"] if row["ok"] else np.nan for row in mine],
                    "o-", ms=3.5, lw=1.1, alpha=0.85, color=color, label=body)
            failed = [row["resolution"] for row in mine if not row["ok"]]
            if failed:
                ax.scatter(failed, [0.0] * len(failed), marker="x", color=color, s=45, zorder=5)
        table = per_resolution(rows, method)
        ax.plot([e["resolution"] for e in table], [e["core_error_pct"] for e in table], "k-", lw=2.6,
                label="mean over the fits that succeeded")
        ax.axhline(base, color="#D55E00", ls="--", lw=1.5, label=f"naive height-scaled baseline ({base:.2f} %)")
        best = best_resolution(rows, method)
        if best is not None:
            ax.axvline(best, color="#009E73", lw=1.8, ls=":", label=f"lowest mean error: R = {best}")
        nfail = sum(not row["ok"] for row in mrows)
        ax.set_title(f"method {method!r}: core-22 error against R"
                     + (f"\n(x at 0: the fit failed, {nfail} of {len(mrows)})" if nfail else ""))
        ax.set_xlabel("resolution R (voxels along the height)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, frameon=False)
    axes[0][0].set_ylabel("mean error of the 22 core joints (% of body height)")
    axes[0][0].set_ylim(bottom=-0.2)
    written.append(out / "error_vs_resolution.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)

    # voxel counts against R (log-log: surface ~ R^2, filled ~ R^3, skeleton ~ R)
    fig, ax = plt.subplots(figsize=(7.5, 4.8), constrained_layout=True)
    frows = _of(rows, first)
    rs = sorted({row["resolution"] for row in frows})
    for key, color, label in (("filled_voxels", "#E69F00", "filled (label 2)"),
                              ("surface_voxels", "#0072B2", "surface (label 1)"),
                              ("skeleton_voxels", "#111111", "skeleton (after §3)")):
        ys = [_nan_mean([row.get(key) for row in frows if row["resolution"] == r]) for r in rs]
        ax.plot(rs, ys, "o-", color=color, label=label)
        if len(rs) > 1 and all(np.isfinite(ys)) and min(ys) > 0:
            slope = np.polyfit(np.log(rs), np.log(ys), 1)[0]
            ax.annotate(f"~ R^{slope:.2f}", (rs[-1], ys[-1]), textcoords="offset points", xytext=(6, -3), fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(rs)
    ax.set_xticklabels([str(r) for r in rs], fontsize=7)
    ax.minorticks_off()
    ax.set_xlim(rs[0] * 0.97, rs[-1] * 1.12)
    ax.set_xlabel("resolution R (voxels along the height, log scale)")
    ax.set_ylabel("voxels (mean over bodies, log scale)")
    ax.set_title("voxel counts against R, with the fitted power of R")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend()
    written.append(out / "voxels_vs_resolution.png")
    fig.savefig(written[-1], dpi=100)
    plt.close(fig)
    return written


# ---------------------------------------------------------------------------


def main(argv=None) -> int:
    from autorig_warp.data import data_path

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--folder", type=Path, default=None, help="folder of bodies with .json ground truth "
                    "(default: the bundled bodies)")
    ap.add_argument("--resolutions", type=int, nargs="+", default=list(RESOLUTIONS),
                    help="resolutions R (default 100 110 ... 200)")
    ap.add_argument("--repeats", type=int, default=5, help="timed fits per body and R; the median is kept (default 5)")
    ap.add_argument("--out", type=Path, default=Path("out/resolution_sweep"), help="folder for the CSV and PNGs")
    ap.add_argument("--device", default="cpu", help="Warp device (default cpu)")
    ap.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS,
                    help="fit methods: the paper's, and the articulated one beside it (default both)")
    ap.add_argument("--order", default="paper", choices=("paper", "distance"), help="thinning candidate order")
    ap.add_argument("--cold", action="store_true", help="also time the first fit in a fresh process with an empty "
                    "kernel cache (compiling included)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)

    folder = args.folder or data_path()
    if not folder.is_dir():
        print(f"error: {folder} is not a folder", file=sys.stderr)
        return 2
    from autorig_warp.data import find_bodies

    bodies = find_bodies(folder)
    if not bodies:
        print(f"error: no body (NAME.json with a mesh NAME.ply/.obj/... beside it) in {folder}", file=sys.stderr)
        return 2
    if args.repeats < 1 or any(r < 16 for r in args.resolutions):
        print("error: --repeats must be >= 1 and every resolution >= 16", file=sys.stderr)
        return 2
    print(f"§6 resolution study: {len(bodies)} bodies from {folder}, R = {' '.join(map(str, args.resolutions))}, "
          f"methods {', '.join(args.methods)}, {args.repeats} timed fits each after a warm-up, device {args.device}, "
          f"thinning order {args.order}")
    rows, info = sweep(bodies, args.resolutions, methods=args.methods, repeats=args.repeats, device=args.device,
                       order=args.order, progress=not args.no_progress)
    print(f"machine: {info['machine']}")
    print(f"cold start (first fit in this process, R = {args.resolutions[0]}, kernels from Warp's cache): "
          f"{info['cold_start_s']:.3f} s; mesh loading per body: "
          f"{np.median(list(info['load_s'].values())):.3f} s (median, not in the times below)")
    if args.cold:
        cold = cold_start_fresh(bodies[0][2], 150, args.device)
        print(f"cold start in a fresh process, empty kernel cache (compiling included), R = 150: "
              f"first fit {cold['first_s']:.3f} s, second {cold['second_s']:.3f} s")
    print()
    print(table1(rows, info))
    csv_path = write_csv(rows, args.out / "resolution_sweep.csv")
    pngs = plot(rows, args.out, info=info)
    print()
    for p in [csv_path, *pngs]:
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
