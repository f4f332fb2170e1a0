"""Tables and the worst-vertex report of bench_skin.py.

Aggregation (issue 11's, reproduced on the anny bodies; see bench_skin.py):
every statistic is computed per case (one mesh in one pose) and then
averaged over the cases; the worst case's p99 and max are printed beside.
"""

from __future__ import annotations

from collections import Counter, defaultdict

import numpy as np

STATS = ("mean", "moved_mean", "p99", "max")
COLUMNS = ("mean / moved-mean / p99 / max, each the mean over the cases (one mesh in one pose: the issue's "
           "aggregation), then (worst case's p99 / max), % of height; moved-mean over the cases that move a vertex")

#: issue 11's Blender heat and nearest-bone numbers on "anny posed bodies (5 bodies x 7 poses)"
#: (quoted from the issue: its five bodies are not in ../shared/data; mean / moved / p99 / max)
ISSUE_ANNY = {"heat": (0.067, 0.138, 1.12, 2.17), "nearest-bone": (0.069, None, 1.86, 5.32)}


def case_stats(err: np.ndarray, moved: np.ndarray) -> dict:
    """mean, moved_mean (when the pose moves some vertex), p99 and max of one case's (v,) errors."""
    out = {"mean": float(err.mean()), "p99": float(np.percentile(err, 99)), "max": float(err.max())}
    if moved.any():
        out["moved_mean"] = float(err[moved].mean())
    return out


def aggregate(rows: list) -> dict:
    """Means over the cases of each statistic, and the worst case's p99 and max."""
    if not rows:
        return {}
    out = {}
    for s in STATS:
        vals = [r[s] for r in rows if s in r]
        out[s] = float(np.mean(vals)) if vals else float("nan")
    out["worst_p99"] = float(np.max([r["p99"] for r in rows]))
    out["worst_max"] = float(np.max([r["max"] for r in rows]))
    return out


def cell(agg: dict) -> str:
    if not agg:
        return "-"
    return (f"{agg['mean']:.3f} / {agg['moved_mean']:.3f} / {agg['p99']:.2f} / {agg['max']:.2f} "
            f"({agg['worst_p99']:.2f} / {agg['worst_max']:.2f})")


def _rows(results: list, method: str, pose: str | None = None) -> list:
    return [row for r in results for row in r["rows"].get(method, []) if pose is None or row["pose"] == pose]


def print_table(title: str, results: list, methods: list) -> None:
    """One row per model, one cell per method, and the unweighted vertex counts."""
    print(f"\n{title}: {COLUMNS}; unweighted vertices")
    print("| model | vertices | " + " | ".join(methods) + " | unweighted (" + ", ".join(methods) + ") |")
    print("|---|---|" + "---|" * (len(methods) + 1))
    for r in results:
        cells = [cell(aggregate(r["rows"].get(m, []))) for m in methods]
        unw = ", ".join(str(r["unweighted"].get(m, "-")) for m in methods)
        print(f"| {r['name']} | {r['vertices']} | " + " | ".join(cells) + f" | {unw} |")


def print_per_pose(title: str, results: list, methods: list) -> dict:
    """One row per pose over the models that take it, then all poses; returns the cells."""
    poses = list(dict.fromkeys(row["pose"] for r in results for row in r["rows"][methods[0]]))
    print(f"\n{title}: {COLUMNS}")
    print("| pose | cases | " + " | ".join(methods) + " |")
    print("|---|---|" + "---|" * len(methods))
    out = {}
    for pose in poses + [None]:
        aggs = {m: aggregate(_rows(results, m, pose)) for m in methods}
        cells = " | ".join(cell(a) for a in aggs.values())
        print(f"| {pose or '**all**'} | {len(_rows(results, methods[0], pose))} | {cells} |")
        out[pose or "all"] = aggs
    return out


def print_issue_check(results: list) -> None:
    """Heat and nearest-bone here beside the issue's table (the protocol check)."""
    cases = sum(len(r["rows"]["geodesic"]) for r in results)
    print("\nprotocol check against issue 11's table (5 bodies x 7 poses, not in shared/; here "
          f"{len(results)} bodies, {cases} cases): mean / moved-mean / p99 / max")
    for m, ref in ISSUE_ANNY.items():
        agg = aggregate(_rows(results, m))
        if not agg:
            continue
        issue = " / ".join("-" if x is None else f"{x:g}" for x in ref)
        print(f"  {m}: here {agg['mean']:.3f} / {agg['moved_mean']:.3f} / {agg['p99']:.2f} / {agg['max']:.2f}; "
              f"issue {issue}")


def _blend(w: np.ndarray, names: list, floor: float = 0.05) -> str:
    order = np.argsort(-w)
    return " ".join(f"{names[j].split(':')[-1]} {w[j]:.2f}" for j in order[:4] if w[j] >= floor) or "-"


def worst_vertices(results: list, method: str = "geodesic", fraction: float = 0.01) -> list:
    """Where the worst ``fraction`` of a method's (case, vertex) errors lie.

    The errors of all cases are pooled and cut at their ``1 - fraction``
    quantile; the vertices above it are grouped by (the ground truth's
    dominant joint, the method's dominant joint).

    Parameters
    ----------
    results : list of dict
        :func:`bench_skin.evaluate_case` results kept with ``keep=True``,
        all on one rig's joints (the mean weights are taken over them).

    Returns
    -------
    list of dict, largest group first: ``gt``, ``ours`` (dominant joints),
    ``count``, ``share``, ``err_mean``, ``err_max``, ``poses`` {pose: count},
    ``models``, ``gt_weights`` and ``weights`` (the mean weights, as text),
    ``offset`` (3,) the mean position from the ground truth's dominant
    joint, in % of height.
    """
    keep = [r for r in results if method in r.get("_errors", {})]
    if not keep:
        return []
    names = keep[0]["_names"]
    if any(r["_names"] != names for r in keep):
        raise ValueError("worst_vertices averages weights over models: they must share one rig's joints")
    cut = np.quantile(np.concatenate([r["_errors"][method].ravel() for r in keep]), 1.0 - fraction)
    groups = defaultdict(lambda: {"count": 0, "err": [], "poses": Counter(), "models": set(),
                                  "gt": 0.0, "ours": 0.0, "offset": 0.0})
    for r in keep:
        gt, ours = r["_gt"], r["_dense"][method]
        errors = r["_errors"][method]
        for pose, err in zip(r["_poses"], errors):
            hit = np.flatnonzero(err > cut)
            dom_gt, dom = gt[hit].argmax(axis=1), ours[hit].argmax(axis=1)
            for v, a, b in zip(hit, dom_gt, dom):
                g = groups[(names[a], names[b])]
                g["count"] += 1
                g["err"].append(float(err[v]))
                g["poses"][pose] += 1
                g["models"].add(r["name"])
                g["gt"] = g["gt"] + gt[v]
                g["ours"] = g["ours"] + ours[v]
                g["offset"] = g["offset"] + (r["_vertices"][v] - r["_joints"][a]) / r["_height"] * 100
    total = sum(g["count"] for g in groups.values())
    out = []
    for (a, b), g in sorted(groups.items(), key=lambda kv: -kv[1]["count"]):
        n = g["count"]
        out.append({"gt": a, "ours": b, "count": n, "share": n / total, "err_mean": float(np.mean(g["err"])),
                    "err_max": float(np.max(g["err"])), "poses": dict(g["poses"].most_common()),
                    "models": len(g["models"]), "gt_weights": _blend(g["gt"] / n, names),
                    "weights": _blend(g["ours"] / n, names), "offset": (g["offset"] / n).round(2).tolist()})
    return out


def print_worst(groups: list, method: str, fraction: float, top: int = 12, label: str = "") -> None:
    """The largest ``top`` groups of :func:`worst_vertices`, a table headed by ``label``."""
    total = sum(g["count"] for g in groups)
    print(f"\n{label}worst {fraction:.0%} of {method}'s (case, vertex) errors ({total} pairs), grouped by the dominant "
          f"joint (ground truth -> {method}); mean weights; offset from the ground truth's dominant joint "
          "(x left, y up, z front, % of height)")
    print("| share | gt -> ours | gt weights | ours | err mean / max | poses | models | offset |")
    print("|---|---|---|---|---|---|---|---|")
    for g in groups[:top]:
        short = lambda n: n.split(":")[-1]  # noqa: E731
        poses = ", ".join(f"{p} {c}" for p, c in list(g["poses"].items())[:3])
        print(f"| {g['share']:.1%} | {short(g['gt'])} -> {short(g['ours'])} | {g['gt_weights']} | {g['weights']} | "
              f"{g['err_mean']:.2f} / {g['err_max']:.2f} | {poses} | {g['models']} | "
              + " ".join(f"{x:+.1f}" for x in g["offset"]) + " |")
