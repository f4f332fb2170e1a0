# %% [markdown]
# # §6 The resolution study
#
# The paper's results "depend directly on the resolution in voxels of the box encapsulating the model": below 100
# voxels along the height the fit is fast but may be inaccurate, above 200 it is slow, and the authors found the
# best results between 121 and 149 (Table 1: 2.9 to 5.3 s per model as a Maya plugin on a 2008 laptop). This
# notebook repeats the study on the bundled bodies, with today's hardware and this implementation: for each
# resolution R, the time of every stage, the voxel counts, whether the fit succeeded and the mean error of the 22
# core joints against the ground truth.
#
# It runs `benchmarks/resolution_sweep.py` (the same study from the command line, on any folder of bodies:
# `python benchmarks/resolution_sweep.py --folder ../shared/data/bodies_dev`). Parameters, from the environment:
#
# * `AUTORIG_NB_RESOLUTIONS`: comma-separated R (default `100,110,...,200`);
# * `AUTORIG_NB_REPEATS`: timed fits per body and R, the median is kept (default 5);
# * `AUTORIG_NB_BODIES`: comma-separated names of bundled bodies (default all three).

# %%
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no start-up banner from Warp
import os
import sys
import tempfile
from pathlib import Path

from IPython.display import Image, display

from autorig_warp import viz
from autorig_warp.data import BODIES, data_path, find_bodies

HERE = Path.cwd()
BENCH = next((p / "benchmarks" for p in (HERE, *HERE.parents) if (p / "benchmarks" / "resolution_sweep.py").is_file()),
             None)
if BENCH is None:
    raise RuntimeError("run this notebook from the repository (notebooks/): benchmarks/resolution_sweep.py not found")
sys.path.insert(0, str(BENCH))
import resolution_sweep as study  # noqa: E402

RESOLUTIONS = [int(r) for r in os.environ.get("AUTORIG_NB_RESOLUTIONS", ",".join(map(str, study.RESOLUTIONS))).split(",")]
REPEATS = int(os.environ.get("AUTORIG_NB_REPEATS", "5"))
NAMES = os.environ.get("AUTORIG_NB_BODIES", ",".join(BODIES)).split(",")
bodies = [b for b in find_bodies(data_path()) if b[0] in NAMES]
print(f"{len(bodies)} bodies: {', '.join(b[0] for b in bodies)}")
print(f"R = {RESOLUTIONS}, {REPEATS} timed fits each")

# %% [markdown]
# ## What R changes
#
# The same body thinned at three resolutions: at low R the limbs are a few voxels thick and the skeleton is
# coarse (at 40-60 voxels some bodies already lose a hand or a foot, and the fit fails); at high R it follows the body
# more closely but picks up more small branches in the face, hands and feet that §4 must clean up.

# %%
import autorig_warp as ar

mesh = ar.load_mesh(bodies[0][2])
shown = sorted({RESOLUTIONS[0], RESOLUTIONS[len(RESOLUTIONS) // 2], RESOLUTIONS[-1]})
p = viz.figure(shape=(1, len(shown)), size=(520 * len(shown), 620))
for k, r in enumerate(shown):
    p.subplot(0, k)
    viz.plot_skeleton(ar.thin(ar.voxelize(mesh, r)), mesh=mesh, plotter=p)
    p.add_text(f"R = {r}", position="lower_left", font_size=14, color="black")
viz.show(p)

# %% [markdown]
# ## The sweep
#
# Each fit runs once untimed first (Warp loads or compiles its kernels on the first launch), then `REPEATS`
# times; every stage's time is the median. Both the paper's method and the package's `"articulated"` method (which
# shares §2-§4.3 and §5.1 and replaces §4.4 and §5.2) are measured.

# %%
rows, info = study.sweep(bodies, RESOLUTIONS, methods=("paper", "articulated"), repeats=REPEATS)
print(info["machine"])
print(f"warm-up (first fit in this kernel): {info['cold_start_s']:.3f} s")

# %% [markdown]
# ## Table 1, then and now
#
# The paper's table, this run's numbers in its form (each body at the R nearest the middle of the paper's best
# band, and at the R where its error is lowest), then the means over bodies at each R.

# %%
print(study.table1(rows, info))

# %% [markdown]
# ## Time against R
#
# The stages that touch voxels, voxelization and thinning, take most of the time. Thinning touches the filled voxels, whose number grows as R³, but only
# border voxels are candidates in each sub-iteration and the number of iterations grows as R, so its time grows
# more slowly. The graph and correspondence stages see only the skeleton's few hundred points.

# %%
out = Path(tempfile.mkdtemp(prefix="resolution_study_"))
pngs = study.plot(rows, out, info=info)
display(Image(filename=str(out / "time_vs_resolution.png")))
display(Image(filename=str(out / "voxels_vs_resolution.png")))

# %% [markdown]
# ## Error against R
#
# The mean core-22 error of each body at each R (a cross at 0 marks a failed fit), the mean over bodies (black) and
# the naive height-scaled baseline (dashed). The grey band is where the paper found its best results.

# %%
display(Image(filename=str(out / "error_vs_resolution.png")))
for method in study.methods_in(rows):
    best = study.best_resolution(rows, method)
    table = {e["resolution"]: e for e in study.per_resolution(rows, method)}
    if best is None:
        print(f"{method}: no resolution fitted every body")
        continue
    e = table[best]
    print(f"{method}: lowest mean core-22 error at R = {best}: {e['core_error_pct']:.2f} % of the height, "
          f"{e['t_total_s'] * 1e3:.0f} ms per fit ({e['ok']}/{e['bodies']} bodies fitted)")

# %% [markdown]
# The study on more bodies (the ten development bodies, two of them in A-pose, where the paper's §4.4 is expected
# to struggle) is a command away; its numbers are in the benchmark's output, not here, because that data set is not
# shipped with the package.
