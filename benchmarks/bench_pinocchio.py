"""Our fit against Pinocchio (Baran & Popović 2007, "Automatic Rigging and
Animation of 3D Characters") on the same bodies, per body and per body class.

Pinocchio is not part of this project and is never imported or bundled: this
script runs a driver binary built outside the repository (``--pinocchio``)
that reads an OBJ, embeds Pinocchio's ``HumanSkeleton`` the way its DemoUI
does (mesh box normalised, skeleton scaled by 0.7, discrete embedding then
continuous refinement; no skin attachment) and prints its joints in the
mesh's frame, one ``NAME x y z PARENT`` line per joint and ``#seconds T``.
Building it (the team's copy: /work/notes/pinocchio, see its README)::

    sh /work/notes/pinocchio/build.sh    # -> /work/notes/pinocchio/build/pinocchio_rig

Both rigs are scored on the 14 role joints of :data:`autorig_warp.evaluate.ROLE_JOINTS`
("core-14": root, head, and per side shoulder, elbow, hand, hip, knee, foot)
with :func:`autorig_warp.evaluate.evaluate_roles`: distance to the ground
truth's role joints (the body JSON's mixamo ``joints``; for an artist
character its own skeleton) in % of the JSON's ``height``.

Pinocchio's 18 joints play these roles: ``hips`` the root, ``head`` the head
(Pinocchio's head joint is the end of a neck-to-crown bone, not the skull base
of a mixamo ``Head``), ``*hand`` / ``*ankle`` the hands and feet (Pinocchio's
hand joint ends the arm at the hand's far end, a mixamo ``Hand`` is the wrist;
so "-l" columns also give the mean without head and hands, "core-11"), their parents the elbows and knees,
their grandparents (``*shoulder``, ``*thigh``) the shoulders and hips. The side
comes from where the joint landed (+X is the character's left in the frame
the mesh is given in), not from Pinocchio's ``l``/``r`` names.

Ours is ``autorig_warp.fit_rig(..., skin=False)`` (the skin binding is left
out as Pinocchio's attachment is). Timings: ours is the wall time of one fit
after a warm-up fit (mesh loading included); Pinocchio's is the driver's own
embedding time (OBJ parsing excluded) and the process's wall time.

    python benchmarks/bench_pinocchio.py --pinocchio /work/notes/pinocchio/build/pinocchio_rig
    python benchmarks/bench_pinocchio.py --pinocchio PATH --folder ../shared/data/bodies_dev
    python benchmarks/bench_pinocchio.py --pinocchio PATH --real ../shared/data/real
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

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_accuracy import body_class, fmt, one_line  # noqa: E402
from bench_real import front_of  # noqa: E402

BUILD_HINT = "build it with: sh /work/notes/pinocchio/build.sh (see the docstring of benchmarks/bench_pinocchio.py)"

#: Pinocchio HumanSkeleton joint -> chain label of autorig_warp.types.CHAINS
#: (the side of limb joints is decided by where they land).
#: The roles whose joint Pinocchio places by another convention: its head joint
#: ends a neck-to-crown bone (a mixamo Head is the skull base) and its hands
#: end the arm at the hand's far end (a mixamo Hand is the wrist).
LEAVES = ("head", "hand_l", "hand_r")

_CHAIN = {"shoulders": "spine", "back": "spine", "hips": "spine", "head": "head",
          "thigh": "leg", "knee": "leg", "ankle": "leg", "foot": "leg",
          "shoulder": "arm", "elbow": "arm", "hand": "arm"}


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """An OBJ of the mesh as it is (no welding or decimation): Pinocchio's reader."""
    lines = [f"v {x:.7g} {y:.7g} {z:.7g}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def run_pinocchio(binary: Path, vertices: np.ndarray, faces: np.ndarray, timeout: float):
    """Pinocchio's embedded HumanSkeleton for one mesh.

    Parameters
    ----------
    binary : Path
        The driver (see the module docstring).
    vertices : (n, 3) float64, faces : (m, 3) int64
        The mesh, +Y up, facing +Z (Pinocchio's own convention: feet on the
        lowest point, toes towards +Z).

    Returns
    -------
    names : list of str, positions : (18, 3) float64, parents : list of int,
    seconds : float (the driver's embedding time), wall : float (process time)

    Raises
    ------
    RuntimeError
        One line: the driver's message, its exit status or signal, or the timeout.
    """
    with tempfile.TemporaryDirectory() as tmp:
        obj = Path(tmp) / "mesh.obj"
        write_obj(obj, vertices, faces)
        start = time.perf_counter()
        try:
            proc = subprocess.run([str(binary), str(obj)], capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            raise RuntimeError(f"Pinocchio did not finish in {timeout:.0f} s") from None
        wall = time.perf_counter() - start
    if proc.returncode != 0:
        why = proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else ""
        status = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
        raise RuntimeError(f"Pinocchio failed ({status}){': ' + why if why else ''}")
    names, pos, parents, seconds = [], [], [], float("nan")
    for line in proc.stdout.splitlines():
        if line.startswith("#seconds"):
            seconds = float(line.split()[1])
            continue
        w = line.split()
        names.append(w[0])
        pos.append([float(v) for v in w[1:4]])
        parents.append(int(w[4]))
    if len(names) != 18:
        raise RuntimeError(f"Pinocchio printed {len(names)} joints, expected the 18 of HumanSkeleton")
    return names, np.asarray(pos), parents, seconds, wall


def pinocchio_rig(names: list, positions: np.ndarray, parents: list):
    """Pinocchio's joints as a :class:`~autorig_warp.types.Rig` with roles, so
    that :func:`~autorig_warp.evaluate.evaluate_roles` scores it like any rig.

    ``positions`` are in the pipeline frame (+Y up, facing +Z, +X = left):
    each limb's side is the side its hand or ankle landed on."""
    from autorig_warp.types import Rig, RigRoles

    idx = {n: i for i, n in enumerate(names)}
    side = {}
    for pre in ("l", "r"):
        for limb in ("hand", "ankle"):
            side[pre + limb] = "l" if positions[idx[pre + limb], 0] > 0 else "r"
    for pre in ("l", "r"):  # the rest of each limb follows its end
        for part, end in (("shoulder", "hand"), ("elbow", "hand"),
                          ("thigh", "ankle"), ("knee", "ankle"), ("foot", "ankle")):
            side[pre + part] = side[pre + end]
    chain = []
    for n in names:
        kind = _CHAIN.get(n) or _CHAIN[n[1:]]
        chain.append(kind if kind in ("spine", "head") else f"{kind}_{side[n]}")
    ends = {f"{limb}_{side[pre + j]}": idx[pre + j]
            for pre in ("l", "r") for limb, j in (("hand", "hand"), ("foot", "ankle"))}
    if len(ends) != 4:
        raise RuntimeError("Pinocchio put both hands or both feet on the same side of the body")
    roles = RigRoles(root=idx["hips"], head=idx["head"], chain=tuple(chain), **ends)
    # Rig wants parents before children; Pinocchio's makeJoint order already is
    return Rig(names=tuple(names), parents=np.asarray(parents), positions=positions, units="", roles=roles)


def check_mapping(rig) -> None:
    """The role joints :func:`role_positions` takes must be the Pinocchio
    joints the module docstring names (so the comparison means what it says)."""
    from autorig_warp.evaluate import role_positions

    got = role_positions(rig)
    r = rig.roles
    for s in ("l", "r"):
        for end, mid, top in (("hand", "elbow", "shoulder"), ("foot", "knee", "hip")):
            e = getattr(r, f"{end}_{s}")
            m = int(rig.parents[e])
            t = int(rig.parents[m])
            for role, j in ((mid, m), (top, t)):
                if not np.allclose(got[f"{role}_{s}"], rig.positions[j]):
                    raise RuntimeError(f"role {role}_{s} is not Pinocchio's {rig.names[j]}")


def score_one(mesh_path: Path, truth, height: float, front, args) -> dict:
    """Both fits of one mesh: per-role errors (% of height) and seconds, or
    the one-line reason a fit failed."""
    import autorig_warp as ar
    from autorig_warp.evaluate import evaluate_roles
    from autorig_warp.io.mesh import load_mesh
    from autorig_warp.types.result import to_file_frame

    out = {}
    start = time.perf_counter()
    try:
        fitted = ar.fit_rig(mesh_path, resolution=args.resolution, front=front, skin=False)
        out["ours"] = evaluate_roles(fitted.rig_in_file_frame(), truth, height=height)
        out["ours_s"] = time.perf_counter() - start
    except Exception as exc:  # noqa: BLE001 - a failed fit is reported, not fatal
        out["ours_err"] = one_line(exc)
    try:
        mesh = load_mesh(mesh_path, front=front)  # the pipeline frame: +Y up, facing +Z
        names, pos, parents, seconds, wall = run_pinocchio(args.pinocchio, mesh.vertices, mesh.faces, args.timeout)
        rig = pinocchio_rig(names, pos, parents)
        check_mapping(rig)
        out["pin"] = evaluate_roles(to_file_frame(rig, mesh), truth, height=height)
        out["pin_s"], out["pin_wall"] = seconds, wall
    except Exception as exc:  # noqa: BLE001
        out["pin_err"] = one_line(exc)
    return out


def mean(err: dict | None, drop=()) -> float:
    """Mean of a role -> percent dict, leaving out ``drop``; NaN when absent."""
    if not err:
        return float("nan")
    vals = [v for k, v in err.items() if k not in drop]
    return float(np.mean(vals)) if vals else float("nan")


def print_rows(rows: dict, held_out: list) -> None:
    """Per body: core-14 of both, core-11 without :data:`LEAVES`, seconds."""
    print(f"\n  {'body':<28} {'set':>5} {'ours':>6} {'Pin.':>6} {'ours-l':>6} {'Pin.-l':>6} "
          f"{'better':>7} {'ours s':>7} {'Pin. s':>7} {'wall s':>7}")
    for body, r in rows.items():
        o, p = mean(r.get("ours")), mean(r.get("pin"))
        better = "ours" if o < p else "Pin." if p < o else "-"
        held = "-" if not held_out else "held" if any(body.startswith(h) for h in held_out) else "tuned"
        print(f"  {body:<28} {held:>5} {fmt(o, 6)} {fmt(p, 6)} {fmt(mean(r.get('ours'), LEAVES), 6)} "
              f"{fmt(mean(r.get('pin'), LEAVES), 6)} {better:>7} {fmt(r.get('ours_s', np.nan))} "
              f"{fmt(r.get('pin_s', np.nan))} {fmt(r.get('pin_wall', np.nan))}")
        for key in ("ours_err", "pin_err"):
            if key in r:
                print(f"      {'ours' if key == 'ours_err' else 'Pinocchio'} FAILED: {r[key]}")


def print_groups(rows: dict, held_out: list, by_class: bool) -> None:
    """Means over the bodies both methods fitted, by class, pose and split."""
    from autorig_warp.evaluate import ROLE_JOINTS

    groups = {}
    for body, r in rows.items():
        if "ours" not in r or "pin" not in r:
            continue
        keys = ["all fitted by both"]
        if by_class:
            keys += [f"class {body_class(body)}", f"pose {body.rsplit('_', 1)[-1]}",
                     "held out" if any(body.startswith(h) for h in held_out) else "tuned"]
        for key in keys:
            groups.setdefault(key, []).append(r)
    print(f"\n  {'group (mean over bodies)':<28} {'n':>3} {'ours':>6} {'Pin.':>6} {'ours-l':>6} {'Pin.-l':>6} "
          f"{'ours better on':>15} {'ours s':>7} {'Pin. s':>7}")
    for key, rs in groups.items():
        o = [mean(r["ours"]) for r in rs]
        p = [mean(r["pin"]) for r in rs]
        wins = sum(a < b for a, b in zip(o, p))
        print(f"  {key:<28} {len(rs):>3} {fmt(np.mean(o), 6)} {fmt(np.mean(p), 6)} "
              f"{fmt(np.mean([mean(r['ours'], LEAVES) for r in rs]), 6)} "
              f"{fmt(np.mean([mean(r['pin'], LEAVES) for r in rs]), 6)} {f'{wins}/{len(rs)}':>15} "
              f"{fmt(np.median([r['ours_s'] for r in rs]))} {fmt(np.median([r['pin_s'] for r in rs]))}")
    both = groups.get("all fitted by both", [])
    if both:
        print("\n  per role, mean over those bodies (% of height):")
        print("  " + " ".join(f"{k:>10}" for k in ("", *ROLE_JOINTS)))
        for who in ("ours", "pin"):
            vals = [np.mean([r[who][k] for r in both if k in r[who]]) for k in ROLE_JOINTS]
            print("  " + f"{'ours' if who == 'ours' else 'Pinocchio':>10} " + " ".join(fmt(v, 10) for v in vals))


def body_jobs(args) -> list:
    """(name, mesh path, truth rig, height, front) of the body folder's bodies."""
    from autorig_warp.data import find_bodies
    from autorig_warp.evaluate import recorded_height
    from autorig_warp.io.rig import load_rig

    keep = {p.upper() for p in args.poses}
    jobs = []
    for name, pose, mesh, truth in find_bodies(args.folder):
        if "ALL" in keep or pose.upper() in keep:
            jobs.append((name, mesh, load_rig(truth), recorded_height(truth), None))
    return jobs[: args.limit] if args.limit else jobs


def real_jobs(folder: Path) -> list:
    """The humanoids of an artist-character folder (NAME.json + NAME.ply),
    each with the JSON's front axis: Pinocchio cannot detect it."""
    from autorig_warp.io.rig import load_rig

    jobs = []
    for meta_path in sorted(folder.glob("*.json")):
        meta = json.loads(meta_path.read_text())
        ply = meta_path.with_suffix(".ply")
        if ply.exists() and str(meta.get("category", "")).startswith("humanoid"):
            jobs.append((meta["name"], ply, load_rig(meta_path), float(meta["height"]), front_of(meta)))
    return jobs


def main(argv=None) -> int:
    from autorig_warp.data import data_path

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pinocchio", type=Path, required=True, help="the Pinocchio driver binary; " + BUILD_HINT)
    ap.add_argument("--folder", type=Path, default=data_path(), help="bodies: NAME.ply + NAME.json (default: bundled)")
    ap.add_argument("--poses", nargs="+", default=["all"], help="poses to keep (T, A, or all)")
    ap.add_argument("--real", type=Path, default=None, help="also an artist-character folder (e.g. ../shared/data/real)")
    ap.add_argument("--resolution", type=int, default=150)
    ap.add_argument("--limit", type=int, default=0, help="only the first N bodies (0: all)")
    ap.add_argument("--timeout", type=float, default=300., help="seconds allowed to one Pinocchio run")
    ap.add_argument("--held-out", nargs="*", default=["dev05", "dev06", "dev07", "dev08", "dev09"],
                    help="name prefixes of bodies kept out of our tuning (reported apart)")
    args = ap.parse_args(argv)
    if not args.pinocchio.is_file():
        print(f"error: no Pinocchio driver at {args.pinocchio}; {BUILD_HINT}", file=sys.stderr)
        return 2

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import autorig_warp as ar

    jobs = body_jobs(args)
    if not jobs:
        print(f"error: no bodies with pose in {args.poses} in {args.folder}", file=sys.stderr)
        return 2
    ar.fit_rig(jobs[0][1], resolution=args.resolution, skin=False)  # warm-up: Warp loads its kernels
    print(f"core-14 role joints, % of height; ours: fit_rig R={args.resolution}, skin=False; "
          f"Pinocchio: {args.pinocchio}")
    print("  -l: core-11, without head and hands (Pinocchio's head joint ends at the crown, its hands at the hand's"
          " far end;\n      a mixamo Head is the skull base, a Hand the wrist); better: lower core-14;"
          " seconds: ours fit, Pinocchio embedding, Pinocchio process wall")
    print(f"\nbodies of {args.folder} ({len(jobs)})")
    rows = {name: score_one(mesh, truth, h, front, args) for name, mesh, truth, h, front in jobs}
    print_rows(rows, args.held_out)
    print_groups(rows, args.held_out, by_class=True)
    if args.real is not None:
        real = real_jobs(args.real)
        print(f"\nartist characters of {args.real} ({len(real)} humanoids; front axis from the JSON for both)")
        rrows = {name: score_one(mesh, truth, h, front, args) for name, mesh, truth, h, front in real}
        print_rows(rrows, [])
        print_groups(rrows, [], by_class=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
