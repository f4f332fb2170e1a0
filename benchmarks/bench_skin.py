"""Skin weights against ground truth, Blender's bone heat and the nearest bone.

Weights-only protocol (issue 11): the ground-truth rig is given, every weight
set is moved by the same bone transforms, and its deformed vertices are
compared with the ground truth's, in % of the mesh's height.

Weight sets: ``geodesic`` (ours, ``bind``), ``nearest`` (``bind(method=
"nearest")``), ``heat`` (Blender's Automatic Weights on the bones a rig of
joint positions implies, :mod:`_skin_heat`), ``heat-file`` (the same with the
bone tails the anny JSONs store: a stronger heat, anny only) and
``nearest-bone`` (each vertex to its nearest head-tail bone of those, weight
1: the issue's nearest baseline).

Aggregation: a case is one mesh in one pose; per case the mean over all
vertices, the mean over the vertices the pose moves (more than 1e-3 of the
height in the ground truth), the 99th percentile and the max; each printed
number is the MEAN OVER THE CASES of one of them, the worst case's p99 and
max beside in parentheses. This is the protocol of issue 11's heat table:
``heat`` and ``nearest-bone`` on the 10 anny bodies x 7 poses give 0.070 /
0.136 / 1.15 / 2.30 and 0.067 / - / 1.73 / 5.29 against the issue's 0.067 /
0.138 / 1.12 / 2.17 and 0.069 / - / 1.86 / 5.32 (its five posed bodies are
not in ../shared/data; the check line prints both). Until this protocol the
script printed the worst case's max (heat 5.63, twice the issue's 2.17) and
a pooled p99, and gave Blender the JSONs' tails (``heat-file``, whose head
weights are better in spineHead: its mean 0.126 against 0.220).

- anny bodies (``--anny ../shared/data/bodies_dev``): anny's own mixamo
  weights (``weights/``, one file for the whole topology) posed by the seven
  poses of ``posed/`` (their rotations ``R_world`` are, in the README's
  composition G_b = G_parent R_b, local rotations of a rig whose rest
  orientations are the identity). The two bodies of ``posed/`` are checked
  against its posed meshes (the protocol's floor: 2.2e-7 of the height); the
  other bodies take the same rotations about their own joints (T-pose bodies
  dev00's, A-pose dev08's). Per pose and per body, and where the worst 1 % of
  ours lie (which joints the ground truth and ours give those vertices).
- artist characters (``--real ../shared/data/real``): the GLB's own skeleton
  and weights (``load_character``) are the ground truth; the joints the JSON
  marks deforming may get weight; 10 random poses (seed 0: each joint turned
  0-45 degrees about a random axis), and the files' own animations.
- speed: warm ``bind`` on a 13k-vertex body and on the same body subdivided to
  about 300k vertices, beside Blender's heat on the 13k body; peak memory of
  each bind in a fresh process.
- end to end (``--end-to-end``): the rig fitted by ``fit_rig`` with our
  weights against the ground-truth rig with its weights, the same local
  rotations on both.

    python benchmarks/bench_skin.py                               # speed on a bundled body
    python benchmarks/bench_skin.py --anny ../shared/data/bodies_dev --no-speed --poses spineHead,sitCombo
    python benchmarks/bench_skin.py --anny ../shared/data/bodies_dev --real ../shared/data/real --end-to-end
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _skin_heat import blender_tails, heat_weights
from _skin_report import (aggregate, case_stats, print_issue_check, print_per_pose, print_table, print_worst,
                          worst_vertices)

POSES_T = ["elbowL90", "elbowR90", "kneeL90", "armsDown60", "spineHead", "wristFistL", "sitCombo"]
POSES_A = ["elbowL90", "elbowR90", "kneeL90", "armsUp60", "spineHead", "wristFistL", "sitCombo"]
MOVED = 1e-3  # of the height: a vertex the pose moves


# --------------------------------------------------------------------------
# deformation


def lbs(vertices, rig, dense, pose) -> np.ndarray:
    """Linear blend skinning with dense (v, j) weights; a vertex without
    weight stays at rest (Blender's armature modifier does the same)."""
    from autorig_warp.pose import world_transforms

    mats = world_transforms(rig, pose)
    total = dense.sum(axis=1)
    w = dense / np.where(total > 0, total, 1.0)[:, None]
    blend = np.einsum("vj,jab->vab", w, mats[:, :3, :])
    out = np.einsum("vab,vb->va", blend[:, :, :3], vertices) + blend[:, :, 3]
    out[total <= 0] = vertices[total <= 0]
    return out


def random_poses(n_joints: int, count: int = 10, seed: int = 0) -> list:
    """``count`` poses: every joint turned by 0-45 degrees about a random axis."""
    from autorig_warp.pose import axis_angle
    from autorig_warp.types import Pose

    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(count):
        axes = rng.normal(size=(n_joints, 3))
        angles = rng.uniform(0, np.pi / 4, n_joints)
        poses.append(Pose(np.stack([axis_angle(a, t) for a, t in zip(axes, angles)])))
    return poses


def nearest_bone(mesh, rig, deforming, tails) -> np.ndarray:
    """(v, j) weights: each vertex to the deforming joint whose head-tail bone
    is nearest, weight 1 (the issue's nearest-bone baseline)."""
    from autorig_warp.skin.bones import segment_distances

    joints = np.flatnonzero(deforming)
    near = joints[np.argmin(segment_distances(mesh.vertices, rig.positions[joints], tails[joints]), axis=1)]
    dense = np.zeros((len(mesh.vertices), len(rig)))
    dense[np.arange(len(dense)), near] = 1.0
    return dense


# --------------------------------------------------------------------------
# the cases


def anny_cases(folder: Path, bodies: str = "dev*", only=None) -> list:
    """(name, mesh, rig, ground-truth dense weights, [(pose name, Pose, posed mesh or None)], bone tails)
    of the bodies matching ``bodies``, the poses in ``only`` (all when None)."""
    import autorig_warp as ar
    from autorig_warp.types import Pose

    gt = np.load(folder / "weights" / "weights_mixamo.npz")
    rot_of = {}
    for body, poses in (("dev00_male_avg_T", POSES_T), ("dev08_male_avg_A", POSES_A)):
        for p in poses:
            rot_of[(body[-1], p)] = json.loads((folder / "posed" / f"{body}__{p}.json").read_text())["rotations"]
    cases = []
    for mesh_path in sorted(folder.glob(f"{bodies}.ply")):
        name = mesh_path.stem
        if name.startswith("template") or name[-1] not in "TA":
            continue
        mesh = ar.load_mesh(mesh_path)
        rig = ar.load_rig(mesh_path.with_suffix(".json"))
        joints = {j["name"]: j for j in json.loads(mesh_path.with_suffix(".json").read_text())["joints"]}
        tails = np.array([joints[n].get("tail", [np.nan] * 3) for n in rig.names], np.float64)
        tails = None if not np.isfinite(tails).all() else tails
        col = np.array([rig.index(b) for b in gt["bones"]])
        dense = np.zeros((len(mesh.vertices), len(rig)))
        rows = np.repeat(np.arange(len(dense)), gt["index"].shape[1])
        np.add.at(dense, (rows, col[gt["index"]].ravel()), gt["weight"].ravel())
        kind = name[-1]
        poses = []
        for p in POSES_T if kind == "T" else POSES_A:
            if only and p not in only:
                continue
            rot = np.broadcast_to(np.eye(3), (len(rig), 3, 3)).copy()
            for bone, r in rot_of[(kind, p)].items():
                rot[rig.index(bone)] = np.array(r["R_world"])
            posed = folder / "posed" / f"{name}__{p}.ply"
            poses.append((p, Pose(rot), ar.load_mesh(posed).vertices if posed.exists() else None))
        if poses:  # a T-pose body takes no armsUp60
            cases.append((name, mesh, rig, dense, poses, tails))
    return cases


def artist_cases(folder: Path) -> list:
    """(name, mesh, rig, ground-truth dense weights, deforming mask, poses) of
    every JSON + GLB/glTF model whose category is humanoid."""
    from autorig_warp.io.character import load_character

    cases = []
    for meta_path in sorted(folder.glob("*.json")):
        meta = json.loads(meta_path.read_text())
        if not str(meta.get("category", "")).startswith("humanoid"):
            continue
        files = [folder / f for f in meta.get("original_files", [])]
        glb = next((f for f in files if f.suffix in (".glb", ".gltf")), None)
        if glb is None or not glb.exists():
            continue
        try:
            mesh, rig, skin = load_character(glb)
        except Exception as exc:  # noqa: BLE001 - reported, the model skipped
            print(f"  {meta_path.stem}: skipped ({exc})")
            continue
        flags = {j["name"]: bool(j.get("deforming", True)) for j in meta.get("joints", [])}
        gt = skin.dense().astype(np.float64)
        # the rig's own flags (Blender's use_deform, the glTF skin's helpers), not the weights
        deforming = np.array([flags.get(n, True) for n in rig.names])
        cases.append((meta_path.stem, mesh, rig, gt, deforming, random_poses(len(rig)), file_animations(glb, rig)))
    return cases


def file_animations(path: Path, rig, frames: int = 10) -> list:
    """(label, Pose, None) for ``frames`` evenly spread frames of every
    animation the file carries, on ``rig`` (joints matched by name; a file
    whose clip skeleton is not the rig's gives none)."""
    from autorig_warp.errors import InputError
    from autorig_warp.io.gltf_anim import read_gltf_animations
    from autorig_warp.motion import load_motion
    from autorig_warp.types import Pose

    try:
        count = len(read_gltf_animations(path))
    except InputError:
        return []
    out = []
    for a in range(count):
        motion = load_motion(path, animation=a)
        if sorted(motion.rig.names) != sorted(rig.names):
            return []
        col = [motion.rig.index(n) for n in rig.names]
        gap = np.abs(motion.rig.positions[col] - rig.positions).max()
        if gap > 1e-4 * float(np.ptp(rig.positions, axis=0).max()):
            return []  # another frame or rest pose: not comparable
        for k in np.unique(np.linspace(0, len(motion.rotations) - 1, frames).round().astype(int)):
            out.append((f"{motion.name}#{k}", Pose(motion.rotations[k][col], motion.translation[k]), None))
    return out


# --------------------------------------------------------------------------
# evaluation


def _ours(mesh, rig, deforming, resolution):
    from autorig_warp.bind import bind

    names = [n for n, d in zip(rig.names, deforming) if d]
    t = time.perf_counter()
    geo = bind(mesh, rig, joints=names, resolution=resolution)
    seconds = time.perf_counter() - t
    near = bind(mesh, rig, method="nearest", joints=names)
    return {"geodesic": geo.dense().astype(np.float64), "nearest": near.dense().astype(np.float64)}, seconds


def evaluate_case(name, mesh, rig, gt, deforming, poses, others, resolution, keep=False) -> dict:
    """Errors of ours and of each set of ``others`` {method: (v, j) weights}
    under each pose, in % of the height; ``keep`` keeps the per-vertex errors
    and weights for :func:`_skin_report.worst_vertices`."""
    h = mesh.height
    sets, seconds = _ours(mesh, rig, deforming, resolution)
    sets.update(others)
    rows = {m: [] for m in sets}
    errors = {m: [] for m in sets}
    for label, pose, posed in poses:
        truth = lbs(mesh.vertices, rig, gt, pose)
        if posed is not None:  # the shipped posed mesh: our posing of the ground truth must match it
            gap = np.abs(truth - posed).max() / h
            assert gap < 1e-5, f"{name} {label}: ground-truth posing differs from posed/ by {gap:.2e} of the height"
        moved = np.linalg.norm(truth - mesh.vertices, axis=1) > MOVED * h
        for m, dense in sets.items():
            err = np.linalg.norm(lbs(mesh.vertices, rig, dense, pose) - truth, axis=1) / h * 100
            rows[m].append({"pose": label, **case_stats(err, moved)})
            if keep:
                errors[m].append(err.astype(np.float32))
    out = {"name": name, "vertices": len(mesh.vertices), "bind_s": seconds, "rows": rows,
           "unweighted": {m: int((d.sum(axis=1) <= 0).sum()) for m, d in sets.items()}}
    if keep:
        out.update(_errors={m: np.stack(e) for m, e in errors.items()}, _gt=gt.astype(np.float32),
                   _dense={"geodesic": sets["geodesic"].astype(np.float32)}, _names=list(rig.names),
                   _vertices=mesh.vertices, _joints=rig.positions, _height=h, _poses=[p[0] for p in poses])
    return out


def peer_sets(cases: list, deforming: list, tails: list, heat: bool, file_tails: list | None = None) -> list:
    """Per case {method: (v, j) weights} of the peers: nearest-bone, and
    Blender's heat (``heat``; ``heat-file`` too where ``file_tails`` has the
    case's own tails)."""
    out = [{"nearest-bone": nearest_bone(m, r, d, t)} for (m, r), d, t in zip(cases, deforming, tails)]
    if not heat:
        return out
    jobs = [(m, r, d, t) for (m, r), d, t in zip(cases, deforming, tails)]
    extra = [k for k, t in enumerate(file_tails or []) if t is not None]
    runs = heat_weights(jobs + [(*cases[k], deforming[k], file_tails[k]) for k in extra])
    for k, run in enumerate(runs[: len(jobs)]):
        out[k]["heat"] = run[0]
    for k, run in zip(extra, runs[len(jobs):]):
        out[k]["heat-file"] = run[0]
    return out


# --------------------------------------------------------------------------
# speed, memory, end to end


def _subdivided(mesh, target: int):
    import trimesh

    from autorig_warp.types import Mesh

    v, f = mesh.vertices, mesh.faces
    while len(v) * 4 <= target:  # loop subdivision: 4x the faces, about 4x the vertices
        v, f = trimesh.remesh.subdivide(v, f)
    if len(v) < 0.9 * target:
        # the rest by splitting the faces whose edges are longer than a percentile (closed: the
        # new vertices are shared); the percentile found by bisection, within 10 % of the target
        edges = np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=2)
        lo, hi = 0.0, 100.0
        for _ in range(8):
            q = (lo + hi) / 2
            v2, f2 = trimesh.remesh.subdivide_to_size(v, f, max_edge=float(np.percentile(edges, q)), max_iter=10)
            if abs(len(v2) - target) < 0.1 * target:
                break
            lo, hi = (lo, q) if len(v2) < target else (q, hi)
        v, f = v2, f2
    return Mesh(v, f, name=f"{mesh.name} subdivided")


def _peak_memory(mesh, rig_path: Path, resolution: int) -> tuple:
    """(peak, before) resident memory in MiB of a fresh process that reads
    the mesh (saved here as npz), then binds it once: VmHWM of
    /proc/self/status (a new process image starts its own high-water mark;
    getrusage's ru_maxrss would carry this process's over the fork)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mesh.npz"
        np.savez(path, vertices=mesh.vertices, faces=mesh.faces)
        code = (
            "import re, numpy as np, warp as wp; wp.config.quiet = True; import autorig_warp as ar;"
            "hwm = lambda: int(re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1));"
            "from autorig_warp.bind import bind; from autorig_warp.types import Mesh; d = np.load(%r);"
            "m = Mesh(d['vertices'], d['faces']); r = ar.load_rig(%r); import warp; warp.init();"
            "base = hwm(); bind(m, r, resolution=%d); print(hwm(), base)"
        ) % (str(path), str(rig_path), resolution)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    return int(out[-2]) / 1024, int(out[-1]) / 1024


def speed(mesh_path: Path, rig_path: Path, resolution: int, repeats: int, with_heat: bool, target: int) -> None:
    import autorig_warp as ar
    from autorig_warp.bind import bind

    mesh, rig = ar.load_mesh(mesh_path), ar.load_rig(rig_path)
    big = _subdivided(mesh, target)
    print(f"\nspeed (R = {resolution}, median of {repeats} warm runs after one warm-up)")
    for label, m in (("body", mesh), ("subdivided", big)):
        bind(m, rig, resolution=resolution)
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            bind(m, rig, resolution=resolution)
            times.append(time.perf_counter() - t)
        peak, base = _peak_memory(m, rig_path, resolution)
        print(f"  {label}: {len(m.vertices)} vertices, bind {np.median(times):.3f} s "
              f"(min {min(times):.3f}); peak RSS {peak:.0f} MiB, {peak - base:.0f} MiB above the process before bind")
    if with_heat:
        runs = heat_weights([(mesh, rig, np.ones(len(rig), bool))] * repeats)
        print(f"  Blender heat on the body: {np.median([r[2] for r in runs]):.3f} s (median of {repeats}, "
              "parent_set only)")


def end_to_end(cases: list, resolution: int) -> None:
    """Fitted rig + our weights against the ground-truth rig + its weights."""
    import autorig_warp as ar
    from autorig_warp.bind import bind
    from autorig_warp.types import Pose

    print("\nend to end: fit_rig's rig + our weights vs the ground-truth rig + its weights, same local rotations; "
          "mean / moved-mean / p99 / max, means over the poses, (worst pose's p99 / max)")
    print("| body | mean | moved-mean | p99 | max | worst p99 | worst max |")
    print("|---|---|---|---|---|---|---|")
    for name, mesh, rig, gt, poses, _ in cases:
        fitted = ar.fit_rig(mesh).rig
        skin = bind(mesh, fitted, resolution=resolution)
        h = mesh.height
        where = {n: i for i, n in enumerate(rig.names)}
        rows = []
        for _, pose, _ in poses:
            truth = lbs(mesh.vertices, rig, gt, pose)
            ours_pose = Pose(np.stack([pose.rotations[where[n]] if n in where else np.eye(3) for n in fitted.names]))
            ours = lbs(mesh.vertices, fitted, skin.dense().astype(np.float64), ours_pose)
            err = np.linalg.norm(ours - truth, axis=1) / h * 100
            rows.append(case_stats(err, np.linalg.norm(truth - mesh.vertices, axis=1) > MOVED * h))
        a = aggregate(rows)
        print(f"| {name} | {a['mean']:.3f} | {a['moved_mean']:.3f} | {a['p99']:.2f} | {a['max']:.2f} | "
              f"{a['worst_p99']:.2f} | {a['worst_max']:.2f} |")


def _anny(args, resolution: int, heat: bool, report: dict) -> None:
    only = set(args.poses.split(",")) if args.poses else None
    if only and only - set(POSES_T + POSES_A):
        raise SystemExit(f"unknown poses {sorted(only - set(POSES_T + POSES_A))}; the anny poses: "
                         + ", ".join(dict.fromkeys(POSES_T + POSES_A)))
    cases = anny_cases(args.anny, args.bodies, only)
    if not cases:
        raise SystemExit(f"no anny body matches {args.bodies!r} in {args.anny} with those poses")
    every = [np.ones(len(r), bool) for _, _, r, _, _, _ in cases]
    peers = peer_sets([(m, r) for _, m, r, _, _, _ in cases], every, [blender_tails(r) for _, _, r, _, _, _ in cases],
                      heat, [t for *_, t in cases])
    results = [evaluate_case(n, m, r, gt, d, poses, p, resolution, keep=True)
               for (n, m, r, gt, poses, _), d, p in zip(cases, every, peers)]
    methods = [m for m in ("geodesic", "heat", "heat-file", "nearest", "nearest-bone") if m in results[0]["rows"]]
    print_table(f"anny bodies ({len(results)}), per body", results, methods)
    report["anny_per_pose"] = print_per_pose("anny bodies, per pose (the cases: the bodies in that pose)", results,
                                             methods)
    print_issue_check(results)
    report["anny_worst"] = worst_vertices(results, "geodesic", args.worst)
    print_worst(report["anny_worst"], "geodesic", args.worst)
    report["anny"] = results
    if args.end_to_end:
        end_to_end(cases, resolution)


def _real(args, resolution: int, heat: bool, report: dict) -> None:
    cases = artist_cases(args.real)
    tails = [blender_tails(r) for _, _, r, _, _, _, _ in cases]
    peers = peer_sets([(m, r) for _, m, r, _, _, _, _ in cases], [d for *_, d, _, _ in cases], tails, heat)
    methods = [m for m in ("geodesic", "heat", "nearest", "nearest-bone") if heat or m != "heat"]
    results = [evaluate_case(n, m, r, gt, d, [(f"random{k}", p, None) for k, p in enumerate(poses)], pp, resolution,
                             keep=True) for (n, m, r, gt, d, poses, _), pp in zip(cases, peers)]
    print_table("artist characters, 10 random poses (seed 0)", results, methods)
    report["real_worst"] = {r["name"]: worst_vertices([r], "geodesic", args.worst) for r in results}
    for name, groups in report["real_worst"].items():
        print_worst(groups, "geodesic", args.worst, top=6, label=f"{name}, 10 random poses: ")
    animated = [evaluate_case(n, m, r, gt, d, anims, pp, resolution)
                for (n, m, r, gt, d, _, anims), pp in zip(cases, peers) if anims]
    print_table("artist characters, the files' own animations (10 frames of each)", animated, methods)
    report["real"] = results
    report["real_animations"] = animated


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--anny", type=Path, help="bodies_dev folder (weights/, posed/)")
    ap.add_argument("--bodies", default="dev*", help="glob of the anny bodies' names (default dev*)")
    ap.add_argument("--poses", help="comma-separated anny poses (default all seven)")
    ap.add_argument("--worst", type=float, default=0.01, help="fraction of ours' errors in the worst-vertex report")
    ap.add_argument("--real", type=Path, help="artist characters: NAME.json + the original GLB/glTF")
    ap.add_argument("--resolution", type=int, default=None, help="binding grid (default: bind's)")
    ap.add_argument("--no-heat", action="store_true", help="skip Blender even where bpy is installed")
    ap.add_argument("--no-speed", action="store_true", help="skip the speed and memory section")
    ap.add_argument("--end-to-end", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--big", type=int, default=300_000, help="vertices of the subdivided body")
    ap.add_argument("--out", type=Path, help="write the results as JSON")
    args = ap.parse_args(argv)

    import importlib.util

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
    import autorig_warp as ar
    from autorig_warp.bind import DEFAULT_RESOLUTION

    resolution = args.resolution or DEFAULT_RESOLUTION
    heat = not args.no_heat and importlib.util.find_spec("bpy") is not None
    if not heat:
        why = "--no-heat" if args.no_heat else "bpy not installed: pip install .[blender]"
        print(f"Blender heat: not run ({why})")
    report = {"resolution": resolution}
    if args.anny:
        _anny(args, resolution, heat, report)
    if args.real:
        _real(args, resolution, heat, report)
    if not args.no_speed:
        body = ar.data_path("dev00_male_avg_T.ply")
        speed(body, ar.data_path("dev00_male_avg_T.json"), resolution, args.repeats, heat, args.big)
    if args.out:
        from autorig_warp.io.atomic import atomic_path

        def public(value):  # the per-vertex arrays stay out of the JSON
            if isinstance(value, dict):
                return {k: public(v) for k, v in value.items() if not str(k).startswith("_")}
            return [public(v) for v in value] if isinstance(value, list) else value

        with atomic_path(args.out) as tmp:
            tmp.write_text(json.dumps(public(report), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
