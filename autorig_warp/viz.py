"""pyvista figures of each stage record.

Each ``plot_*`` function takes a stage record, adds it to a ``pyvista.Plotter``
(a new off-screen one unless ``plotter=`` is given) and returns the plotter;
``save(plotter, path)`` writes a PNG. pyvista is imported here only, so the
rest of the package does not need a display or VTK to run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = [
    "plot_mesh_voxels", "plot_filled", "plot_thinning", "plot_skeleton", "plot_graph", "plot_octants",
    "plot_rig", "plot_fit", "save", "stage_figures",
]

WINDOW = (900, 900)
COLORS = {"mesh": "#d9c8b4", "surface": "#5b8fd9", "filled": "#e07b39", "skeleton": "#1a1a1a"}


def _pv():
    import pyvista as pv

    pv.OFF_SCREEN = True  # figures are files; no window is ever opened
    return pv


def _plotter(plotter=None, title: str | None = None):
    pv = _pv()
    if plotter is None:
        plotter = pv.Plotter(off_screen=True, window_size=WINDOW)
        plotter.set_background("white")
    if title:
        plotter.add_text(title, font_size=11, color="black", position="upper_left")
    return plotter


def voxel_cells(mask: np.ndarray, origin, pitch: float):
    """The set voxels of a boolean (X, Y, Z) mask as a pyvista mesh of cubes."""
    pv = _pv()
    img = pv.ImageData(dimensions=np.array(mask.shape) + 1, spacing=(pitch,) * 3, origin=tuple(origin))
    img.cell_data["on"] = np.asarray(mask, np.uint8).ravel(order="F")  # VTK is x-fastest
    return img.threshold(0.5, scalars="on")


def _mesh_polydata(mesh):
    pv = _pv()
    faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).ravel()
    return pv.PolyData(np.asarray(mesh.vertices), faces)


def _front_camera(plotter, view: str = "front"):
    # +Y up, the character faces +Z: "front" looks down -Z, "side" looks down -X
    if view == "front":
        plotter.view_xy()
    elif view == "side":
        plotter.view_zy()
    plotter.camera.zoom(1.15)


def plot_mesh_voxels(mesh, grid, *, plotter=None, view: str = "front"):
    """The mesh (left) beside its surface voxels (right), §2."""
    pv = _pv()
    p = plotter or pv.Plotter(off_screen=True, window_size=(1400, 800), shape=(1, 2))
    p.set_background("white")
    p.subplot(0, 0)
    p.add_text(f"mesh: {len(mesh.faces)} triangles", font_size=11, color="black")
    p.add_mesh(_mesh_polydata(mesh), color=COLORS["mesh"], smooth_shading=True)
    _front_camera(p, view)
    p.subplot(0, 1)
    n = int(grid.surface.sum())
    p.add_text(f"§2 surface voxels (label 1): {n}\ngrid {grid.shape}, pitch {grid.pitch:.4g}", font_size=11, color="black")
    p.add_mesh(voxel_cells(grid.surface, grid.origin, grid.pitch), color=COLORS["surface"], show_edges=True,
               edge_color="#24406b", line_width=0.5)
    _front_camera(p, view)
    p.link_views()
    return p


def plot_filled(grid, *, plotter=None, cut_axis: int = 2):
    """A cut-away of the grid: the back half of the surface voxels (blue,
    translucent) and the filled interior voxels (orange) that go on to
    thinning, §2."""
    p = _plotter(plotter, f"§2 filled voxels (label 2, orange): {int(grid.filled.sum())}; "
                          "surface cut open (blue)")
    keep = np.zeros(grid.shape, bool)
    mid = grid.shape[cut_axis] // 2
    sl = [slice(None)] * 3
    sl[cut_axis] = slice(0, mid)
    keep[tuple(sl)] = True
    p.add_mesh(voxel_cells(grid.surface & keep, grid.origin, grid.pitch), color=COLORS["surface"], opacity=0.25)
    p.add_mesh(voxel_cells(grid.filled & keep, grid.origin, grid.pitch), color=COLORS["filled"], show_edges=True,
               edge_color="#6b3414", line_width=0.5)
    _front_camera(p, "front")
    p.camera.Azimuth(25)
    p.camera.Elevation(15)
    return p


def plot_skeleton(skeleton, *, mesh=None, plotter=None, view: str = "front"):
    """The curve skeleton (§3) as voxel cubes inside the translucent mesh."""
    p = _plotter(plotter, f"§3 curve skeleton: {int(skeleton.mask.sum())} voxels, "
                          f"{skeleton.iterations} thinning iterations")
    if mesh is not None:
        p.add_mesh(_mesh_polydata(mesh), color=COLORS["mesh"], opacity=0.18, smooth_shading=True)
    p.add_mesh(voxel_cells(skeleton.mask, skeleton.origin, skeleton.pitch), color=COLORS["skeleton"])
    _front_camera(p, view)
    return p


def plot_thinning(grid, *, iterations=(0, 2, 4, None), source: str = "filled", plotter=None):
    """Thinning progress (§3): the volume after the given numbers of full
    iterations (``None``: run to the end), side by side."""
    from .thin import thin

    pv = _pv()
    n = len(iterations)
    p = plotter or pv.Plotter(off_screen=True, window_size=(450 * n, 700), shape=(1, n))
    p.set_background("white")
    for k, it in enumerate(iterations):
        skel = thin(grid, source=source, max_iterations=it)
        p.subplot(0, k)
        label = "input (filled voxels)" if it == 0 else ("final skeleton" if it is None else f"after {it} iterations")
        p.add_text(f"§3 {label}\n{int(skel.mask.sum())} voxels", font_size=10, color="black")
        p.add_mesh(voxel_cells(skel.mask, skel.origin, skel.pitch), color=COLORS["filled"] if it != None else COLORS["skeleton"],
                   show_edges=it is not None and it > 0, edge_color="#6b3414", line_width=0.3)
        _front_camera(p, "front")
    p.link_views()
    return p


KIND_COLORS = {1: "#d62728", 2: "#9a9a9a", 3: "#1f5fbf"}
KIND_NAMES = {1: "end point (1 neighbour)", 2: "flow point (2)", 3: "internal point (> 2)"}


def plot_graph(graph, *, mesh=None, plotter=None, view: str = "front"):
    """The skeleton graph (§4.1, §4.3): points coloured by kind, the merged
    junctions as large blue balls, inside the translucent mesh."""
    pv = _pv()
    p = _plotter(plotter, f"§4.1 point classes, §4.3 merged junctions: {len(graph.ends)} end points, "
                          f"{len(graph.junctions)} junctions after merging")
    if mesh is not None:
        p.add_mesh(_mesh_polydata(mesh), color=COLORS["mesh"], opacity=0.15, smooth_shading=True)
    for kind, color in KIND_COLORS.items():
        sel = graph.kind == kind
        if sel.any():
            p.add_mesh(pv.PolyData(graph.positions[sel]), color=color, point_size=7 if kind != 2 else 4,
                       render_points_as_spheres=True, label=f"{KIND_NAMES[kind]}: {int(sel.sum())}")
    if len(graph.junctions):
        r = 2.5 * graph.pitch
        balls = pv.PolyData(graph.positions[graph.junctions]).glyph(geom=pv.Sphere(radius=r), scale=False, orient=False)
        p.add_mesh(balls, color=KIND_COLORS[3], opacity=0.6, label="merged junction")
    p.add_legend(bcolor="white", face="circle", size=(0.32, 0.16), loc="lower right")
    _front_camera(p, view)
    return p


ROLE_COLORS = {"head": "#9467bd", "hand_l": "#2ca02c", "hand_r": "#ff7f0e", "foot_l": "#17becf",
               "foot_r": "#e377c2", "root": "#000000"}
ROLE_LABELS = {"head": "head", "hand_l": "left hand (+X)", "hand_r": "right hand (-X)", "foot_l": "left foot",
               "foot_r": "right foot", "root": "root (gravity centre)"}


def plot_octants(graph, landmarks, *, mesh=None, plotter=None):
    """The bounding-box octants (§4.4) with the end points and the head,
    hands and feet assigned to them."""
    pv = _pv()
    p = _plotter(plotter, "§4.4 octants of the skeleton's box: Q1 upper / Q2 lower,\n"
                          "1..4 counter-clockwise from +X+Z seen from above")
    lo, hi = landmarks.box
    c = (lo + hi) / 2
    pad = 2 * graph.pitch
    lo, hi = lo - pad, hi + pad
    p.add_mesh(pv.Box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])), style="wireframe", color="#444444")
    for axis in range(3):
        normal = np.eye(3)[axis]
        size = np.delete(hi - lo, axis)
        plane = pv.Plane(center=c, direction=normal, i_size=size[0] if axis != 0 else size[1],
                         j_size=size[1] if axis != 0 else size[0])
        p.add_mesh(plane, color="#bbbbbb", opacity=0.12)
    if mesh is not None:
        p.add_mesh(_mesh_polydata(mesh), color=COLORS["mesh"], opacity=0.1)
    p.add_mesh(pv.PolyData(graph.positions), color=COLORS["skeleton"], point_size=3, render_points_as_spheres=True)
    ends = graph.positions[graph.ends]
    p.add_mesh(pv.PolyData(ends), color=KIND_COLORS[1], point_size=9, render_points_as_spheres=True,
               label=f"end points: {len(ends)}")
    for role, pos in landmarks.as_dict().items():
        ball = pv.Sphere(radius=3 * graph.pitch, center=pos)
        octant = landmarks.octant.get(role, "")
        p.add_mesh(ball, color=ROLE_COLORS[role], label=f"{ROLE_LABELS[role]} {octant}")
    p.add_legend(bcolor="white", face="circle", size=(0.3, 0.25), loc="lower right")
    _front_camera(p, "front")
    p.camera.Azimuth(30)
    p.camera.Elevation(20)
    return p


def _rig_polydata(rig):
    pv = _pv()
    lines = [(2, int(p), i) for i, p in enumerate(rig.parents) if p >= 0]
    pts = np.asarray(rig.positions)
    ends = [(i, e) for i, e in enumerate(rig.end_sites) if np.isfinite(e).all()]
    allpts = np.vstack([pts] + [e[None] for _, e in ends]) if ends else pts
    lines += [(2, i, len(pts) + k) for k, (i, _) in enumerate(ends)]
    return pv.PolyData(allpts, lines=np.array(lines).ravel()), pv.PolyData(pts)


def plot_rig(rig, *, mesh=None, plotter=None, color="#1f5fbf", title=None):
    """A rig as bones (lines) and joints (balls) over the translucent mesh."""
    p = _plotter(plotter, title)
    if mesh is not None:
        p.add_mesh(_mesh_polydata(mesh), color=COLORS["mesh"], opacity=0.2, smooth_shading=True)
    bones, joints = _rig_polydata(rig)
    p.add_mesh(bones, color=color, line_width=3)
    p.add_mesh(joints, color=color, point_size=9, render_points_as_spheres=True)
    return p


def plot_fit(result, *, view: str = "front"):
    """§5 in three panels over the mesh: the template rig as given, after
    scaling in parts (§5.1), after joint adjustment (§5.2)."""
    pv = _pv()
    p = pv.Plotter(off_screen=True, window_size=(1500, 750), shape=(1, 3))
    p.set_background("white")
    panels = [
        (result.template, "#7f7f7f", "template rig (as given)"),
        (result.scaled, "#ff7f0e", "§5.1 after scaling in parts"),
        (result.rig, "#1f5fbf", "§5.2 after joint adjustment"),
    ]
    for k, (rig, color, title) in enumerate(panels):
        p.subplot(0, k)
        plot_rig(rig, mesh=result.mesh, plotter=p, color=color, title=title)
        if k == 2:
            p.add_mesh(_pv().PolyData(result.graph.positions), color=COLORS["skeleton"], point_size=3,
                       render_points_as_spheres=True)
        _front_camera(p, view)
    p.link_views()
    return p


def save(plotter, path) -> Path:
    """Render off screen and write a PNG; returns the path."""
    from .io.atomic import atomic_path
    from PIL import Image  # pyvista depends on pillow

    path = Path(path)
    image = plotter.screenshot(return_img=True)
    plotter.close()
    with atomic_path(path) as tmp:
        Image.fromarray(image).save(tmp, format="PNG")
    return path


def stage_figures(*, result=None, mesh=None, grid=None, skeleton=None, folder, thinning=True) -> list:
    """Write the figure of every stage record given (or of a whole FitResult);
    returns the PNG paths."""
    folder = Path(folder)
    if result is not None:
        mesh, grid, skeleton = result.mesh, result.grid, result.skeleton
    written = []
    if mesh is not None and grid is not None:
        written.append(save(plot_mesh_voxels(mesh, grid), folder / "1_surface_voxels.png"))
    if grid is not None:
        written.append(save(plot_filled(grid), folder / "2_filled_voxels.png"))
        if thinning:
            written.append(save(plot_thinning(grid), folder / "3_thinning.png"))
    if skeleton is not None:
        written.append(save(plot_skeleton(skeleton, mesh=mesh), folder / "3_skeleton.png"))
    if result is not None:
        written.append(save(plot_graph(result.graph, mesh=mesh), folder / "4_graph.png"))
        written.append(save(plot_octants(result.graph, result.landmarks, mesh=mesh), folder / "4_octants.png"))
        written.append(save(plot_fit(result), folder / "5_fit.png"))
        written.append(save(plot_fit(result, view="side"), folder / "5_fit_side.png"))
    return written
