"""pyvista figures of each stage record.

Each ``plot_*`` function takes a stage record, adds it to a ``pyvista.Plotter``
(a new off-screen one unless ``plotter=`` is given) and returns the plotter;
``save(plotter, path)`` writes a PNG. pyvista is imported here only, so the
rest of the package does not need a display or VTK to run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_mesh_voxels", "plot_filled", "plot_skeleton", "save", "stage_figures"]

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


def stage_figures(*, mesh=None, grid=None, skeleton=None, folder) -> list:
    """Write the figure of every stage record given; returns the PNG paths."""
    folder = Path(folder)
    written = []
    if mesh is not None and grid is not None:
        written.append(save(plot_mesh_voxels(mesh, grid), folder / "1_surface_voxels.png"))
    if grid is not None:
        written.append(save(plot_filled(grid), folder / "2_filled_voxels.png"))
    if skeleton is not None:
        written.append(save(plot_skeleton(skeleton, mesh=mesh), folder / "3_skeleton.png"))
    return written
