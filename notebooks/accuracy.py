# %% [markdown]
# # Accuracy on the bundled bodies
#
# How far is each fitted joint from where it should be? The three bundled bodies (two in T-pose, one in A-pose)
# come with ground-truth joints for the Mixamo rig. For each body this notebook fits the template with the paper's
# method (§2-§5) and with the package's default `"articulated"` method, and scores both, the rig after §5.1 scaling
# alone, and the naive solution the paper sets itself against (the template scaled by the height ratio, standing
# on the mesh's floor, centred on it).
#
# The error of a joint is its distance to the truth in % of the body's height; the headline number is the mean over
# the 22 core joints (`autorig_warp.evaluate.CORE_JOINTS`: spine, neck, head, arms to the wrists, legs to the toes).
# The resolution is `AUTORIG_NB_RESOLUTION` (default 150).

# %%
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no start-up banner from Warp
import os

import matplotlib.pyplot as plt
from IPython.display import display
import numpy as np

import autorig_warp as ar
from autorig_warp import viz
from autorig_warp.data import BODIES, data_path
from autorig_warp.errors import FitError
from autorig_warp.evaluate import CORE_JOINTS, evaluate, mean_by_joint, naive_baseline, recorded_height

R = int(os.environ.get("AUTORIG_NB_RESOLUTION", "150"))
template = ar.load_rig(data_path("template_rig.bvh"))
template_height = recorded_height(data_path("template_rig.json"))
METHODS = ("paper", "articulated")
print(f"R = {R}; bodies: {', '.join(BODIES)}")

# %%
errors = {m: {} for m in METHODS + ("§5.1 scaled", "baseline")}
fits, meshes, truths, failures = {}, {}, {}, {}
for body in BODIES:
    mesh = ar.load_mesh(data_path(body + ".ply"))
    truth = ar.load_rig(data_path(body + ".json"))
    height = recorded_height(data_path(body + ".json"))
    meshes[body], truths[body] = mesh, truth
    base = naive_baseline(template, mesh, template_height=template_height)
    errors["baseline"][body] = evaluate(base, truth, height=height, label=body)
    for method in METHODS:
        try:
            result = ar.fit_rig(mesh, template, resolution=R, method=method)
        except FitError as exc:
            failures[(body, method)] = str(exc)
            continue
        fits[(body, method)] = result
        errors[method][body] = evaluate(result.rig, truth, height=height, label=body)
        if method == "paper":
            errors["§5.1 scaled"][body] = evaluate(result.scaled, truth, height=height, label=body)

columns = list(errors)
print(f"core-22 mean error, % of the height (R = {R})")
print(f"{'body':<22}" + "".join(f"{c:>14}" for c in columns))
for body in BODIES:
    cells = [errors[c][body].core_mean if body in errors[c] else float("nan") for c in columns]
    print(f"{body:<22}" + "".join(f"{v:>14.2f}" if np.isfinite(v) else f"{'failed':>14}" for v in cells))
print(f"{'mean':<22}" + "".join(f"{np.mean([e.core_mean for e in errors[c].values()]):>14.2f}"
                                if errors[c] else f"{'n/a':>14}" for c in columns))
for (body, method), msg in failures.items():
    print(f"FAILED {body}, {method}: {msg}")

# %% [markdown]
# ## Per joint
#
# The mean over the bodies of each core joint's error, for each method. Where the paper's method is worse than the
# baseline, the culprit is usually §5.2: a joint moved to the *nearest* skeleton voxel can slide along the limb
# (an elbow pulled toward the shoulder), or jump to another limb.

# %%
per_joint = {c: mean_by_joint(errors[c].values()) for c in columns if errors[c]}
joints = list(CORE_JOINTS)
fig, ax = plt.subplots(figsize=(13, 4.6), constrained_layout=True)
width = 0.8 / len(per_joint)
colors = {"paper": "#E69F00", "articulated": "#0072B2", "§5.1 scaled": "#CC79A7", "baseline": "#999999"}
for k, (c, values) in enumerate(per_joint.items()):
    ax.bar(np.arange(len(joints)) + (k - (len(per_joint) - 1) / 2) * width,
           [values.get(j, np.nan) for j in joints], width, label=c, color=colors.get(c))
ax.set_xticks(np.arange(len(joints)), joints, rotation=60, ha="right", fontsize=8)
ax.set_ylabel("error, % of height (mean over bodies)")
ax.set_title(f"per-joint error of the 22 core joints, R = {R}")
ax.grid(True, axis="y", alpha=0.3)
ax.legend()
plt.show()

# %% [markdown]
# ## Worst joints
#
# The five core joints farthest from the truth, per body and method.

# %%
for method in METHODS + ("baseline",):
    for body, e in errors[method].items():
        worst = ", ".join(f"{n} {p:.1f}" for n, p in e.worst(5, core_only=True))
        print(f"{method:<12} {body:<22} core {e.core_mean:5.2f} %   worst: {worst}")

# %% [markdown]
# ## Where the errors are
#
# The worst body of the paper's method: each fitted joint (blue) linked by a red line to its true position (green),
# the worst joints named; then the same body with the articulated method.

# %%
if errors["paper"]:
    worst_body = max(errors["paper"], key=lambda b: errors["paper"][b].core_mean)
    display(viz.show(viz.plot_errors(fits[(worst_body, "paper")].rig, truths[worst_body], mesh=meshes[worst_body],
                                     errors=errors["paper"][worst_body],
                                     title=f"paper's method on {worst_body}: core-22 mean "
                                           f"{errors['paper'][worst_body].core_mean:.2f} % of the height")))
    if (worst_body, "articulated") in fits:
        display(viz.show(viz.plot_errors(fits[(worst_body, "articulated")].rig, truths[worst_body],
                                         mesh=meshes[worst_body], errors=errors["articulated"][worst_body],
                                         title=f"articulated method on {worst_body}: core-22 mean "
                                               f"{errors['articulated'][worst_body].core_mean:.2f} % of the height")))

# %% [markdown]
# For the ten development bodies (not shipped), run
# `python benchmarks/bench_accuracy.py --folder ../shared/data/bodies_dev --poses all` from the repository.
