"""Make the small PNGs the README shows (docs/figures/), from a bundled body.

Each is a stage figure of :mod:`autorig_warp.viz` at R = 150, shrunk and
reduced to a palette so that it stays under ~150 KB; the last is the
resolution study's error plot on the bundled bodies (errors do not depend on
the machine; times would, so they are left out).

    python benchmarks/make_readme_figures.py                 # writes docs/figures/*.png
    python benchmarks/make_readme_figures.py --out /tmp/figs --no-sweep
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BODY = "dev00_male_avg_T"
#: file name -> caption, in README order
CAPTIONS = {
    "surface_voxels.png": "§2: the mesh, its surface voxels at R = 150, and a close-up of the left hand",
    "thinning.png": "§3: thinning peels the filled voxels layer by layer down to a one-voxel curve skeleton",
    "graph.png": "§4.1/§4.3: skeleton points by number of neighbours (end, flow, internal) and the merged junctions",
    "octants.png": "§4.4: the skeleton's box in eight octants; the head, hands and feet assigned from them",
    "fit_paper.png": "§5: the template rig, after scaling in parts (§5.1) and after joint adjustment (§5.2), "
                     "front and side",
    "fit_articulated.png": "beyond the paper: the default method lays each chain along its skeleton path",
    "error_vs_resolution.png": "§6: mean core-22 joint error against R on the bundled bodies",
}
MAX_BYTES = 150_000


def shrink(src: Path, dst: Path, *, width: int = 1500) -> int:
    """Resize ``src`` to at most ``width`` pixels wide, quantize, write ``dst``; returns its size."""
    from PIL import Image

    image = Image.open(src).convert("RGB")
    for w, colors in ((width, 256), (width, 160), (int(width * 0.85), 128), (int(width * 0.7), 96)):
        im = image
        if im.width > w:
            im = im.resize((w, round(im.height * w / im.width)), Image.LANCZOS)
        # the octree keeps small saturated areas (role colours, legend dots) that median cut merges away
        im = im.quantize(colors=colors, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        im.save(dst, format="PNG", optimize=True)
        if dst.stat().st_size <= MAX_BYTES:
            break
    return dst.stat().st_size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    ap.add_argument("--resolution", type=int, default=150)
    ap.add_argument("--no-sweep", action="store_true", help="skip the resolution study's error plot")
    args = ap.parse_args(argv)

    import tempfile

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import autorig_warp as ar
    from autorig_warp import viz
    from autorig_warp.data import data_path, find_bodies

    args.out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="readme_figures_"))
    mesh = ar.load_mesh(data_path(BODY + ".ply"))
    paper = ar.fit_rig(mesh, resolution=args.resolution, method="paper")
    articulated = ar.fit_rig(mesh, resolution=args.resolution, method="articulated")
    figures = {
        "surface_voxels.png": lambda: viz.plot_mesh_voxels(paper.mesh, paper.grid),
        "thinning.png": lambda: viz.plot_thinning(paper.grid),
        "graph.png": lambda: viz.plot_graph(paper.graph, mesh=paper.mesh, skeleton=paper.skeleton),
        "octants.png": lambda: viz.plot_octants(paper.graph, paper.landmarks, mesh=paper.mesh),
        "fit_paper.png": lambda: viz.plot_fit(paper),
        "fit_articulated.png": lambda: viz.plot_fit(articulated),
    }
    written = []
    for name, make in figures.items():
        raw = viz.save(make(), tmp / name)
        written.append((args.out / name, shrink(raw, args.out / name)))
    if not args.no_sweep:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import resolution_sweep as study

        rows, info = study.sweep(find_bodies(data_path()), study.RESOLUTIONS, methods=study.METHODS,
                                 repeats=1, progress=True)
        study.plot(rows, tmp, info=info)
        name = "error_vs_resolution.png"
        written.append((args.out / name, shrink(tmp / name, args.out / name, width=1300)))
    for path, size in written:
        flag = "" if size <= MAX_BYTES else "  (over the budget)"
        print(f"{path}  {size / 1024:.0f} KB  {CAPTIONS[path.name]}{flag}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
