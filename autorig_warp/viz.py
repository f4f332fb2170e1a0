"""pyvista figures of each stage record.

One function per stage record; each builds an off-screen ``pyvista.Plotter``
(or, for the one-panel figures, draws into the current panel of the one given
as ``plotter=``) and returns it. :func:`save` renders a plotter to a PNG,
:func:`show` displays it in a notebook, :func:`stage_figures` writes the
figure of every stage of a fit into a folder (``autorig fit ... --figures``).

- :func:`plot_mesh_voxels` (Mesh, VoxelGrid; §2): the mesh, its surface
  voxels, and a close-up of the left hand's triangles over its voxels;
- :func:`plot_filled` (VoxelGrid; §2): a cut-away of the filled interior and
  slices of the labels (empty / surface / filled);
- :func:`plot_thinning` (VoxelGrid; §3): the volume after chosen numbers of
  thinning iterations, down to the skeleton;
- :func:`plot_skeleton` (SkeletonVoxels; §3): the curve skeleton in the
  translucent mesh, front and side;
- :func:`plot_graph` (SkeletonGraph; §4.1, §4.3): end / flow / internal
  points, the merged junctions, what the clean-up removed, a close-up;
- :func:`plot_octants` (Landmarks; §4.4): the box octants and the head,
  hands and feet assigned in them, front and from above;
- :func:`plot_rig` (Rig): one rig over the translucent mesh;
- :func:`plot_fit` (FitResult; §5): the template, after scaling in parts
  (§5.1) and after joint adjustment (§5.2), front and side;
- :func:`plot_errors` (fitted and true Rig): each joint linked to its truth.

Frame (DESIGN.md): +Y up, the character faces +Z, +X is its LEFT. The
"front" view looks at the character's face, so its left hand is on the right
of the picture, as when facing a person; "side" looks at its right side (it
faces right); "top" looks down with its front at the bottom of the picture.
Orthographic projection is used for these views, so lengths in the picture
compare.

Colours are the Okabe-Ito palette (distinguishable with colour-vision
deficiencies); each figure says in its text what each colour is.

pyvista is imported here only, so the rest of the package needs neither VTK
nor a display; no window is ever opened (``pv.OFF_SCREEN = True``).
"""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path

import numpy as np

__all__ = [
    "plot_mesh_voxels",
    "plot_filled",
    "plot_thinning",
    "plot_skeleton",
    "plot_graph",
    "plot_octants",
    "plot_rig",
    "plot_fit",
    "save",
    "show",
    "to_png",
    "stage_figures",
    "plot_errors",
    "figure",
    "voxel_cells",
    "FIGURES",
]

#: File names :func:`stage_figures` writes, in order, with what each shows.
FIGURES = {
    "1_surface_voxels.png": "§2 the mesh, its surface voxels (label 1) and a close-up of the left hand",
    "2_filled_voxels.png": "§2 the filled interior (label 2): a cut-away and three slices",
    "3_thinning.png": "§3 thinning progress: the volume after 0, 1, 2, ... iterations down to the skeleton",
    "3_skeleton.png": "§3 the curve skeleton inside the mesh, front and side",
    "4_graph.png": "§4.1/§4.3 end / flow / internal points, the merged junctions, a close-up of the chest",
    "4_octants.png": "§4.4 the skeleton's box in eight octants, and the head, hands and feet found in them",
    "5_fit.png": "§5 the template rig, after scaling in parts (§5.1) and after joint adjustment (§5.2, or the "
                 "articulated placement), front and side",
}

# Okabe-Ito, plus greys
BLUE, ORANGE, GREEN, VERMILLION, SKY, PURPLE, YELLOW, PINK = (
    "#0072B2", "#E69F00", "#009E73", "#D55E00", "#56B4E9", "#7B3294", "#F0E442", "#CC79A7",
)
COLORS = {
    "mesh": "#d9c8b4",
    "surface": BLUE,
    "filled": ORANGE,
    "skeleton": "#1a1a1a",
    "removed": PINK,
    "template": "#7f7f7f",
    "scaled": ORANGE,
    "fitted": BLUE,
    "truth": GREEN,
    "empty": "#f4f4f4",
}
#: §4.1 point kinds (types.END, FLOW, INTERNAL)
KIND_COLORS = {1: VERMILLION, 2: "#9a9a9a", 3: BLUE}
KIND_NAMES = {1: "end point (1 neighbour)", 2: "flow point (2 neighbours)", 3: "internal point (3 or more)"}
ROLE_COLORS = {"head": PURPLE, "hand_l": GREEN, "hand_r": ORANGE, "foot_l": SKY, "foot_r": VERMILLION, "root": "#000000"}
ROLE_LABELS = {"head": "head", "hand_l": "left hand", "hand_r": "right hand", "foot_l": "left foot",
               "foot_r": "right foot", "root": "root"}
#: §4.4 quadrant colours, 1..4 counter-clockwise seen from above from (+X, +Z)
QUADRANT_COLORS = {"1": GREEN, "2": ORANGE, "3": PURPLE, "4": SKY}

TEXT = "#111111"
TITLE_SIZE = 13
NOTE_SIZE = 11


# ---------------------------------------------------------------------------
# plumbing


_QUIETED = False


def _pv():
    import pyvista as pv

    global _QUIETED
    pv.OFF_SCREEN = True  # figures are files; no window is ever opened
    if not _QUIETED:
        _QUIETED = True
        if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            # without a display VTK first tries an X window and logs "bad X server connection" before it
            # renders off screen anyway; only VTK's log of warnings is hushed, errors still show
            try:
                from vtkmodules.vtkCommonCore import vtkLogger

                vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
            except ImportError:
                pass
    return pv


def _new(window, shape=(1, 1), **kwargs):
    pv = _pv()
    p = pv.Plotter(off_screen=True, window_size=list(window), shape=shape, border=True,
                   border_color="#cccccc", border_width=1.0, **kwargs)
    p.set_background("white")
    # wide figures are shown shrunk to a page's width: their text is drawn larger
    p._autorig_text_scale = float(np.clip((window[0] / 1400) ** 0.5, 1.0, 1.5))
    return p


def _font(p, size: float) -> int:
    return int(round(size * getattr(p, "_autorig_text_scale", 1.0)))


def figure(shape=(1, 1), size=(900, 900), **kwargs):
    """A new off-screen plotter with a white background, ``shape`` panels and
    ``size`` (width, height) pixels, for figures of your own: the one-panel
    functions (``plot_skeleton``, ``plot_rig``, ...) draw into its current
    panel with ``plotter=`` (pick one with ``plotter.subplot(row, col)``)."""
    return _new(size, shape=shape, **kwargs)


def _plotter(plotter, window=(900, 900)):
    """The given plotter (draw into its current panel) or a new one-panel one."""
    return plotter if plotter is not None else _new(window)


def _title(p, text: str, size: int = TITLE_SIZE) -> None:
    p.add_text(text, position="upper_left", font_size=_font(p, size), color=TEXT)


def _note(p, text: str, size: int = NOTE_SIZE, where: str = "lower_left") -> None:
    p.add_text(text, position=where, font_size=_font(p, size), color="#333333")


def _legend(p, entries, *, loc: str = "lower right", width: float | None = None, row: float = 0.045) -> None:
    """A legend of (label, colour) entries in the current panel, sized so the
    labels fit (VTK scales the text to the box).

    The box is placed here rather than by pyvista's ``loc``, which (0.49)
    measures a right-hand legend's offset by its height instead of its width."""
    entries = [(str(t), c) for t, c in entries]
    if not entries:
        return
    longest = max(len(t) for t, _ in entries)
    aspect = _viewport_aspect(p)
    if width is None:
        width = 0.03 + 0.0115 * longest / aspect
    width = min(0.96, width)
    height = min(0.9, row * len(entries))
    legend = p.add_legend(labels=[[t, c] for t, c in entries], bcolor="white", border=True, face="circle",
                          loc=None, size=(width, height), background_opacity=0.85)
    gap = 0.015
    x = 1 - width - gap if "right" in loc else gap
    y = 1 - height - gap if "upper" in loc else gap
    legend.SetPosition(x, y)
    legend.SetPosition2(width, height)


def _bounds_of(points) -> np.ndarray:
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    return np.stack([pts.min(axis=0), pts.max(axis=0)])


def _viewport_aspect(p) -> float:
    """Width over height of the current panel, in pixels."""
    x0, y0, x1, y1 = p.renderer.GetViewport()
    w, h = p.window_size
    return max(1e-6, (x1 - x0) * w) / max(1e-6, (y1 - y0) * h)


#: view -> (camera direction from the focus, up, screen-right axis, screen-up axis)
_VIEWS = {
    "front": ((0, 0, 1), (0, 1, 0), 0, 1),
    "side": ((-1, 0, 0), (0, 1, 0), 2, 1),
    "top": ((0, 1, 0), (0, 0, -1), 0, 2),
}


def _set_view(p, view: str, bounds=None, *, zoom: float = 1.0, parallel: bool | None = None,
              margin: float = 1.06, headroom: float = 0.09, footroom: float = 0.0) -> None:
    """Point the camera of the current panel at ``bounds`` (2, 3).

    ``view``: "front" (looking at the face, along -Z), "side" (from the
    character's right, along +X; it faces right), "top" (down, along -Y, its
    front at the bottom),
    "iso" (front, turned 35 degrees towards its left and raised 20,
    perspective). Orthographic views are fitted to the panel with ``margin``
    ``headroom`` and ``footroom`` (fractions of the panel height kept free at
    the top for the title and at the bottom for a note)."""
    if bounds is None:
        b = np.array(p.bounds).reshape(3, 2).T
    else:
        b = np.asarray(bounds, np.float64).reshape(2, 3)
    centre = b.mean(axis=0)
    extent = b[1] - b[0]
    dist = 4.0 * float(np.linalg.norm(extent) + 1e-9)
    if parallel is None:
        parallel = view != "iso"
    if view in _VIEWS:
        direction, up, right_axis, up_axis = _VIEWS[view]
        aspect = _viewport_aspect(p)
        half_up = max(extent[up_axis] / 2, extent[right_axis] / 2 / aspect) * margin
        scale = half_up / (1 - headroom - footroom) / zoom
        focus = centre.copy()
        # shift the picture off the title (down) and the note (up)
        focus += np.asarray(up, np.float64) * scale * (headroom - footroom)
        p.camera_position = [tuple(focus + dist * np.asarray(direction, np.float64)), tuple(focus), up]
        p.renderer.ResetCameraClippingRange()
        if parallel:
            p.enable_parallel_projection()
            p.camera.parallel_scale = scale
        else:
            p.reset_camera(bounds=(b[0, 0], b[1, 0], b[0, 1], b[1, 1], b[0, 2], b[1, 2]))
            p.camera.zoom(zoom)
        # reset_camera would refit; the clipping range must still hold the scene
        p.renderer.ResetCameraClippingRange()
        return
    if view != "iso":
        raise ValueError(f"view must be 'front', 'side', 'top' or 'iso', got {view!r}")
    az, el = np.radians(35), np.radians(20)
    d = np.array([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
    p.camera_position = [tuple(centre + dist * d), tuple(centre), (0, 1, 0)]
    if parallel:
        p.enable_parallel_projection()
    p.reset_camera(bounds=(b[0, 0], b[1, 0], b[0, 1], b[1, 1], b[0, 2], b[1, 2]))
    if zoom != 1.0:
        p.camera.zoom(zoom)


def _panel_width(bounds, height_px: int, view: str = "front", *, lo: int = 380, hi: int = 1000) -> int:
    """A panel width (pixels) at which :func:`_set_view` fits ``bounds`` seen
    in ``view`` to the panel's height (so panels of one figure share a scale)."""
    b = np.asarray(bounds, np.float64).reshape(2, 3)
    _, _, right, up = _VIEWS.get(view, _VIEWS["front"])
    ext = b[1] - b[0]
    aspect = ext[right] / max(ext[up], 1e-9)
    # _set_view fits the height when the panel's width / height >= aspect
    return int(np.clip(np.ceil(height_px * aspect * 1.01), lo, hi))


def voxel_cells(mask: np.ndarray, origin, pitch: float):
    """The set voxels of a boolean (X, Y, Z) mask as a pyvista grid of cubes
    (an empty one when nothing is set)."""
    pv = _pv()
    mask = np.asarray(mask, bool)
    img = pv.ImageData(dimensions=np.array(mask.shape) + 1, spacing=(pitch,) * 3, origin=tuple(origin))
    img.cell_data["on"] = mask.astype(np.uint8).ravel(order="F")  # VTK is x-fastest
    return img.threshold(0.5, scalars="on")


#: Material of flat-faced objects (voxels, boxes, balls): pyvista's default
#: light kit leaves faces at an angle to it dark enough to change the hue.
SHADE = dict(ambient=0.45, diffuse=0.65, specular=0.0)


def _add_voxels(p, mask, origin, pitch, color, **kwargs) -> bool:
    if not np.any(mask):
        return False
    p.add_mesh(voxel_cells(mask, origin, pitch), color=color, **{**SHADE, **kwargs})
    return True


def _mesh_polydata(mesh):
    pv = _pv()
    faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).ravel()
    return pv.PolyData(np.asarray(mesh.vertices), faces)


def _add_mesh(p, mesh, opacity: float = 0.18, **kwargs) -> None:
    if mesh is not None:
        p.add_mesh(_mesh_polydata(mesh), color=COLORS["mesh"], opacity=opacity, smooth_shading=True, **kwargs)


def _points(p, points, color, size: float, **kwargs) -> None:
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(pts):
        p.add_mesh(_pv().PolyData(pts), color=color, point_size=size, render_points_as_spheres=True, **kwargs)


def _balls(p, points, radius: float, color, **kwargs) -> None:
    pv = _pv()
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if len(pts):
        balls = pv.PolyData(pts).glyph(geom=pv.Sphere(radius=radius, theta_resolution=16, phi_resolution=16),
                                       scale=False, orient=False)
        p.add_mesh(balls, color=color, smooth_shading=True, **{**SHADE, **kwargs})


def _labels(p, points, texts, color=TEXT, size: int = 12, **kwargs) -> None:
    p.add_point_labels(np.asarray(points, np.float64).reshape(-1, 3), list(texts), font_size=_font(p, size),
                       text_color=color, shape_color="white", shape_opacity=0.75, show_points=False,
                       always_visible=True, bold=False, **kwargs)


def _shape(grid) -> str:
    return "x".join(str(s) for s in grid.shape)


def _resolution(grid) -> int:
    # the voxelizer puts the body's R voxels between two margin voxels
    return int(grid.shape[1] - 2)


# ---------------------------------------------------------------------------
# §2


def plot_mesh_voxels(mesh, grid, *, view: str = "front", closeup: bool = True):
    """The mesh, its surface voxels and a close-up of both (§2).

    Parameters
    ----------
    mesh : Mesh
    grid : VoxelGrid
        ``voxelize(mesh, R)``.
    view : {"front", "side"}
    closeup : bool
        Add a third panel: the left hand's mesh edges over its surface voxels,
        to show that every voxel a triangle passes through is marked.

    Returns
    -------
    pyvista.Plotter
    """
    n = 3 if closeup else 2
    body = mesh.bounds
    w = _panel_width(body, 760, view)
    p = _new((w * n, 760), shape=(1, n))
    p.subplot(0, 0)
    _title(p, f"input mesh\n{len(mesh.faces)} triangles, {len(mesh.vertices)} vertices")
    p.add_mesh(_mesh_polydata(mesh), color=COLORS["mesh"], smooth_shading=True)
    _set_view(p, view, body)
    p.subplot(0, 1)
    surface = grid.surface
    _title(p, f"§2 surface voxels (label 1, blue): {int(surface.sum())}\n"
              f"every voxel a triangle passes through")
    _add_voxels(p, surface, grid.origin, grid.pitch, COLORS["surface"], show_edges=True, edge_color="#4d9ad6",
                line_width=0.5)
    _note(p, f"grid {_shape(grid)} voxels, R = {_resolution(grid)} along the height;\n"
             f"cubic voxels, edge = height / R = {grid.pitch:.4g} mesh units")
    _set_view(p, view, body, footroom=0.07)
    if closeup:
        p.subplot(0, 2)
        verts = np.asarray(mesh.vertices)
        tip = verts[np.argmax(verts[:, 0])]  # the left hand's finger tips (+X)
        half = 0.07 * mesh.height
        lo, hi = tip - half, tip + half
        lo[0] = tip[0] - 1.6 * half
        hi[0] = tip[0] + 0.2 * half
        _title(p, "close-up: left hand\nmesh edges (black) over its surface voxels")
        idx = np.argwhere(surface)
        centres = grid.centers(idx)
        inside = np.all((centres >= lo - grid.pitch) & (centres <= hi + grid.pitch), axis=1)
        sub = np.zeros(grid.shape, bool)
        sub[tuple(idx[inside].T)] = True
        _add_voxels(p, sub, grid.origin, grid.pitch, COLORS["surface"], opacity=0.3, show_edges=True,
                    edge_color="#1d3f66", line_width=1.0)
        pd = _mesh_polydata(mesh).clip_box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]), invert=False)
        if pd.n_points:
            p.add_mesh(pd, color="#222222", style="wireframe", line_width=0.8)
        _set_view(p, view, np.stack([lo, hi]))
    return p


def _slice_image(labels2d: np.ndarray, origin, pitch: float, axes: tuple):
    """A flat pyvista ImageData of one slice of labels, lying in world space
    on the plane spanned by ``axes`` (two of 0, 1, 2) at the slice's centre."""
    pv = _pv()
    dims = [1, 1, 1]
    spacing = [pitch] * 3
    dims[axes[0]] = labels2d.shape[0] + 1
    dims[axes[1]] = labels2d.shape[1] + 1
    img = pv.ImageData(dimensions=dims, spacing=spacing, origin=tuple(origin))
    # cells: x fastest among the two axes in VTK order
    first, second = sorted(axes)
    arr = labels2d if axes[0] == first else labels2d.T
    img.cell_data["label"] = np.asarray(arr, np.uint8).ravel(order="F")
    return img


def _add_slice(p, grid, axis: int, index: int, *, edges: bool = True) -> None:
    """Draw the labels of one slice: empty light grey, surface blue, filled orange."""
    labels = np.take(grid.labels, index, axis=axis)
    labels = np.minimum(labels, 2)  # 2+ all mean filled
    axes = tuple(a for a in range(3) if a != axis)
    origin = np.array(grid.origin, np.float64)
    origin[axis] += (index + 0.5) * grid.pitch
    img = _slice_image(labels, origin, grid.pitch, axes)
    for value, color in ((0, COLORS["empty"]), (1, COLORS["surface"]), (2, COLORS["filled"])):
        part = img.threshold((value - 0.5, value + 0.5), scalars="label")
        if part.n_cells:
            p.add_mesh(part, color=color, show_edges=edges, edge_color="#ffffff" if value == 0 else "#555555",
                       line_width=0.3, lighting=False)


def plot_filled(grid, *, heights=(0.3, 0.62)):
    """The filled voxels (§2): a cut-away of the body and slices through it.

    Panel 1: the front half of the grid removed, so the cut shows the filled
    interior (orange) inside its one-voxel surface shell (blue). Panel 2: the
    vertical slice through the body's middle. Panels 3-4: horizontal slices at
    the given fractions of the height. Only the orange voxels go on to
    thinning (§3); surface voxels keep limbs closer than a voxel apart.

    Parameters
    ----------
    grid : VoxelGrid
    heights : sequence of float
        Heights (fractions of the grid height) of the horizontal slices.

    Returns
    -------
    pyvista.Plotter
    """
    filled = grid.filled
    surface = grid.surface
    n_h = len(heights)
    # the body's middle along z: where most filled voxels are
    zcount = filled.sum(axis=(0, 1))
    zmid = int(np.argmax(zcount)) if zcount.any() else grid.shape[2] // 2
    rows = max(n_h, 1)
    groups = [(np.s_[:], 0), (np.s_[:], 1)] + [(r, 2) for r in range(n_h)]
    p = _new((1800, 800), shape=(rows, 3), groups=groups, col_weights=[1, 1.25, 1.15])
    lo = grid.origin
    hi = grid.origin + np.array(grid.shape) * grid.pitch

    p.subplot(0, 0)
    _title(p, f"§2 filled voxels (label 2, orange): {int(filled.sum())}\n"
              f"cut open: the front half removed")
    keep = np.zeros(grid.shape, bool)
    keep[:, :, : zmid + 1] = True
    _add_voxels(p, surface & keep, grid.origin, grid.pitch, COLORS["surface"])
    _add_voxels(p, filled & keep, grid.origin, grid.pitch, COLORS["filled"])
    _note(p, f"blue: surface voxels (label 1), {int(surface.sum())}\n"
             "only orange voxels are thinned (§3)")
    _set_view(p, "iso", np.stack([lo, hi]), zoom=1.25, parallel=False)

    rows_j = [int(np.clip(round(f * (grid.shape[1] - 1)), 0, grid.shape[1] - 1)) for f in heights]
    p.subplot(0, 1)
    _title(p, f"vertical slice through the middle\n(z = {zmid} of {grid.shape[2]}), front view")
    _add_slice(p, grid, 2, zmid, edges=grid.shape[1] <= 200)
    z_front = grid.origin[2] + (zmid + 1) * grid.pitch
    for j, frac in zip(rows_j, heights):
        y = grid.origin[1] + (j + 0.5) * grid.pitch
        line = _pv().Line((lo[0], y, z_front), (hi[0], y, z_front))
        p.add_mesh(line, color="#222222", line_width=1.5)
        _labels(p, [(lo[0], y, z_front)], [f"y = {j}"], size=14)
    _note(p, "light grey: empty (label 0)\nblue: surface (1)   orange: filled (2)")
    _set_view(p, "front", np.stack([lo, hi]), footroom=0.08, headroom=0.12)

    for r, (frac, j) in enumerate(zip(heights, rows_j)):
        p.subplot(r, 2)
        _title(p, f"horizontal slice y = {j} ({frac:.0%} of the height), from above", size=NOTE_SIZE + 1)
        _add_slice(p, grid, 1, j, edges=True)
        occupied = np.argwhere(grid.labels[:, j, :] > 0)
        sl_lo, sl_hi = lo.copy(), hi.copy()
        if len(occupied):
            pad = 6
            i0, k0 = occupied.min(axis=0) - pad
            i1, k1 = occupied.max(axis=0) + pad + 1
            sl_lo[0], sl_hi[0] = grid.origin[0] + max(i0, 0) * grid.pitch, grid.origin[0] + min(i1, grid.shape[0]) * grid.pitch
            sl_lo[2], sl_hi[2] = lo[2], hi[2]
        sl_lo[1] = sl_hi[1] = grid.origin[1] + (j + 0.5) * grid.pitch
        _set_view(p, "top", np.stack([sl_lo, sl_hi]), headroom=0.14)
    return p


# ---------------------------------------------------------------------------
# §3


def _thinning_steps(total: int) -> list:
    """0, 1, 2, then about half way, then the end (None)."""
    steps = [0] + [k for k in (1, 2) if k < total]
    if total >= 6:
        steps.append(total // 2)
    return steps + [None]


def plot_thinning(grid, *, iterations=None, source: str = "filled", order: str = "paper", device: str = "cpu"):
    """Thinning progress (§3): the volume after chosen numbers of iterations.

    Each iteration peels one layer of voxels in six sub-iterations (up, down,
    north, south, east, west) but never a voxel whose removal would split the
    volume, fill a hole or cut a limb end; what is left at the end is a curve
    one voxel thin.

    Parameters
    ----------
    grid : VoxelGrid
    iterations : sequence of int or None, optional
        Full iterations after which to show the volume; ``None`` in it is the
        end. Default: 0, 1, 2, about half way, and the end.
    source, order, device
        As :func:`~autorig_warp.thin.thin`.

    Returns
    -------
    pyvista.Plotter
    """
    from .thin import thin

    final = thin(grid, source=source, order=order, device=device)
    if iterations is None:
        iterations = _thinning_steps(final.iterations)
    iterations = list(iterations)
    n = len(iterations)
    volume = grid.filled if source == "filled" else grid.solid
    start = int(volume.sum())
    idx = np.argwhere(volume)
    if len(idx):
        bounds = np.stack([grid.centers(idx.min(axis=0)), grid.centers(idx.max(axis=0))]) + [[-grid.pitch], [grid.pitch]]
    else:
        bounds = np.stack([grid.origin, grid.origin + np.array(grid.shape) * grid.pitch])
    p = _new((_panel_width(bounds, 560, hi=520) * n, 560), shape=(1, n))
    for k, it in enumerate(iterations):
        skel = final if it is None or it >= final.iterations else (
            thin(grid, source=source, order=order, max_iterations=it, device=device))
        p.subplot(0, k)
        left = int(skel.mask.sum())
        if it == 0:
            label = f"§3 start: the {source} voxels"
        elif it is None or it >= final.iterations:
            label = f"end: curve skeleton\nafter {final.iterations} iterations"
        else:
            label = f"after {it} iteration{'s' if it > 1 else ''}"
        _title(p, f"{label}\n{left} voxels ({100.0 * left / max(start, 1):.1f} %)")
        is_final = it is None or it >= final.iterations
        if k > 0:  # what has been peeled, for comparison
            _add_voxels(p, volume, grid.origin, grid.pitch, COLORS["filled"], opacity=0.07)
        _add_voxels(p, skel.mask, skel.origin, skel.pitch, COLORS["skeleton"] if is_final else COLORS["filled"])
        _set_view(p, "front", bounds, headroom=0.13, footroom=0.12)
    p.subplot(0, 0)
    _note(p, "orange: voxels still in the volume\nfaint: the start\nblack: the final skeleton")
    return p


def plot_skeleton(skeleton, *, mesh=None, plotter=None, view: str | None = None):
    """The curve skeleton (§3) as black voxels in the translucent mesh.

    Parameters
    ----------
    skeleton : SkeletonVoxels
    mesh : Mesh, optional
    plotter : pyvista.Plotter, optional
        Draw into its current panel, with ``view`` ("front" by default).
    view : {"front", "side"}, optional
        Without a plotter and without a view: front and side panels.

    Returns
    -------
    pyvista.Plotter
    """
    from scipy import ndimage

    views = [view or "front"] if plotter is not None or view else ["front", "side"]
    pts = skeleton.points
    bounds = mesh.bounds if mesh is not None else (_bounds_of(pts) if len(pts) else None)
    if plotter is None:
        widths = [_panel_width(bounds, 800, v, lo=300) if bounds is not None else 800 for v in views]
        p = _new((sum(widths), 800), shape=(1, len(views)), col_weights=widths)
    else:
        p = plotter
    n = int(skeleton.mask.sum())
    _, parts = ndimage.label(skeleton.mask, structure=np.ones((3, 3, 3)))
    for k, v in enumerate(views):
        if plotter is None:
            p.subplot(0, k)
        if k == 0:
            _title(p, f"§3 curve skeleton (black): {n} voxels\n"
                      f"{skeleton.iterations} thinning iterations, {parts} piece{'s' if parts != 1 else ''}")
        else:
            _title(p, "side (its right)")
        _add_mesh(p, mesh, 0.2)
        _add_voxels(p, skeleton.mask, skeleton.origin, skeleton.pitch, COLORS["skeleton"])
        _set_view(p, v, bounds, zoom=1.0)
    return p


# ---------------------------------------------------------------------------
# §4


def _junction_focus(graph) -> int:
    """The junction to zoom on: the one with the most internal points merged
    into it (ties: the highest, the chest)."""
    best, key = -1, None
    for j in graph.junctions:
        k = (int(np.sum(graph.merged == j)), float(graph.positions[j, 1]))
        if key is None or k > key:
            best, key = int(j), k
    return best


def _edges_polydata(positions, edges):
    pv = _pv()
    if len(edges) == 0:
        return None
    lines = np.hstack([np.full((len(edges), 1), 2), np.asarray(edges)]).ravel()
    return pv.PolyData(np.asarray(positions, np.float64), lines=lines)


def _draw_graph(p, graph, *, small: float, big: float, junction_radius: float) -> list:
    """Points by kind, merged points, junction balls; returns legend entries."""
    kind = graph.kind
    entries = []
    sizes = {1: big, 2: small, 3: big * 0.9}
    for k in (2, 3, 1):
        sel = kind == k
        if sel.any():
            _points(p, graph.positions[sel], KIND_COLORS[k], sizes[k])
            entries.append((f"{KIND_NAMES[k]}: {int(sel.sum())}", KIND_COLORS[k]))
    if len(graph.junctions):
        _balls(p, graph.positions[graph.junctions], junction_radius, BLUE, opacity=0.35)
        away = np.flatnonzero((graph.merged >= 0) & (graph.merged != np.arange(len(graph.merged))))
        if len(away):
            _points(p, graph.positions[away], SKY, big * 0.9)
            links = np.stack([away, graph.merged[away]], axis=1)
            pd = _edges_polydata(graph.positions, links)
            p.add_mesh(pd, color=SKY, line_width=3)
            entries.append((f"internal point merged into a junction: {len(away)}", SKY))
        entries.append((f"junction after merging (§4.3): {len(graph.junctions)}", BLUE))
    entries.sort(key=lambda e: [KIND_COLORS[1], KIND_COLORS[2], KIND_COLORS[3], SKY, BLUE].index(e[1]))
    return entries


def plot_graph(graph, *, mesh=None, skeleton=None, plotter=None, view: str = "front", closeup: bool = True,
               merge_fraction: float | None = None):
    """The skeleton graph (§4.1, §4.3).

    Skeleton points coloured by their number of neighbours (§4.1): end points
    (red) are limb ends, flow points (grey) lie along a limb, internal points
    (blue) are where limbs meet. Internal points closer than the merge
    distance collapse into one junction (§4.3; large translucent ball, with
    the merged points in light blue linked to it). With ``skeleton``, the
    voxels the clean-up removed before classifying (small pieces apart,
    spurs, tips: see :mod:`autorig_warp.graph`) are shown in pink. With
    ``closeup``, a second panel zooms on the junction with the most merged
    points, its edges drawn, and the merge distance as a circle.

    Parameters
    ----------
    graph : SkeletonGraph
    mesh : Mesh, optional
    skeleton : SkeletonVoxels, optional
        The thinned voxels the graph was built from.
    plotter : pyvista.Plotter, optional
        Draw the whole-body panel into its current panel (no close-up).
    view : {"front", "side"}
    closeup : bool
    merge_fraction : float, optional
        For the circle: merge distance over the height (default the graph
        stage's :data:`~autorig_warp.graph.DEFAULT_MERGE_FRACTION`).

    Returns
    -------
    pyvista.Plotter
    """
    from .graph import DEFAULT_MERGE_FRACTION

    merge_fraction = DEFAULT_MERGE_FRACTION if merge_fraction is None else float(merge_fraction)
    focus = _junction_focus(graph) if closeup and plotter is None else -1
    two = focus >= 0
    if plotter is not None:
        p = plotter
    elif two:
        p = _new((1500, 950), shape=(2, 2), groups=[(np.s_[:], 0)], col_weights=[1.15, 1], row_weights=[3, 1])
    else:
        p = _new((900, 950))
    if skeleton is not None:
        height = (skeleton.mask.shape[1] - 2) * skeleton.pitch
    elif mesh is not None:
        height = mesh.height
    else:
        height = float(np.ptp(graph.positions[:, 1])) if len(graph.positions) else 1.0
    removed = None
    if skeleton is not None:
        removed = skeleton.mask.copy()
        if len(graph.points):
            removed[tuple(graph.points.T)] = False
    bounds = mesh.bounds if mesh is not None else (_bounds_of(graph.positions) if len(graph.positions) else None)

    if plotter is None:
        p.subplot(0, 0)
    _title(p, f"§4.1 skeleton points by neighbours: {len(graph.ends)} end points, "
              f"{int(np.sum(graph.kind == 3))} internal\n"
              f"§4.3 internal points closer than {merge_fraction:.3g} x height merged: "
              f"{len(graph.junctions)} junction{'s' if len(graph.junctions) != 1 else ''}")
    _add_mesh(p, mesh, 0.13)
    entries = _draw_graph(p, graph, small=4, big=11, junction_radius=2.5 * graph.pitch)
    if removed is not None and removed.any():
        _add_voxels(p, removed, skeleton.origin, skeleton.pitch, COLORS["removed"], opacity=0.8)
        entries.append((f"removed before classifying: {int(removed.sum())} voxels", COLORS["removed"]))
    if not two:
        _legend(p, entries, loc="lower right")
    _note(p, f"clean-up first: {graph.dropped_components} small pieces dropped,\n"
             f"{graph.pruned_spurs} spurs pruned, {graph.loops_broken} loop edges cut")
    _set_view(p, view, bounds, headroom=0.1, footroom=0.04)

    if two:
        p.subplot(0, 1)
        centre = graph.positions[focus]
        radius = merge_fraction * height
        half = 1.15 * radius
        lo, hi = centre - half, centre + half
        _title(p, f"close-up of a junction: edges between 26-neighbours,\n"
                  f"the merge distance ({merge_fraction:.3g} x height) as a circle")
        inside = np.all((graph.positions >= lo) & (graph.positions <= hi), axis=1)
        keep = np.flatnonzero(inside)
        edges = graph.edges[np.all(inside[graph.edges], axis=1)] if len(graph.edges) else graph.edges
        pd = _edges_polydata(graph.positions, edges)
        if pd is not None:
            p.add_mesh(pd, color="#555555", line_width=2)
        sub_kind = graph.kind[keep]
        for k, size in ((2, 9), (3, 18), (1, 18)):
            sel = keep[sub_kind == k]
            _points(p, graph.positions[sel], KIND_COLORS[k], size)
        away = keep[(graph.merged[keep] >= 0) & (graph.merged[keep] != keep)]
        if len(away):
            _points(p, graph.positions[away], SKY, 18)
            pd = _edges_polydata(graph.positions, np.stack([away, graph.merged[away]], axis=1))
            p.add_mesh(pd, color=SKY, line_width=4)
        _balls(p, graph.positions[focus], 1.2 * graph.pitch, BLUE, opacity=0.5)
        # labels beside the points, on the side away from each other
        mine = away[graph.merged[away] == focus]
        side = np.sign(graph.positions[mine, 0].mean() - centre[0]) if len(mine) else 1.0
        side = side or 1.0
        _labels(p, [centre + [-side * 5 * graph.pitch, -1.5 * graph.pitch, 0]], ["junction"], size=14)
        for q in mine:
            _labels(p, [graph.positions[q] + [side * 7 * graph.pitch, 1.5 * graph.pitch, 0]], ["merged into it"], size=14)
        circle = _pv().Circle(radius=radius, resolution=96)
        circle = circle.translate(centre, inplace=False)
        if view == "side":
            circle = circle.rotate_y(90, point=centre, inplace=False)
        p.add_mesh(circle.extract_feature_edges(boundary_edges=True, feature_edges=False, manifold_edges=False),
                   color=BLUE, line_width=2)
        if removed is not None:
            idx = np.argwhere(removed)
            if len(idx):
                c = skeleton.origin + (idx + 0.5) * skeleton.pitch
                near = np.all((c >= lo) & (c <= hi), axis=1)
                sub = np.zeros(removed.shape, bool)
                sub[tuple(idx[near].T)] = True
                _add_voxels(p, sub, skeleton.origin, skeleton.pitch, COLORS["removed"], opacity=0.6)
        _set_view(p, view, np.stack([lo, hi]), headroom=0.12)
        p.subplot(1, 1)
        _legend(p, entries, loc="upper left", width=0.72, row=0.15)
    return p


def plot_octants(graph, landmarks, *, mesh=None):
    """The octants of §4.4 and the head, hands and feet assigned in them.

    The skeleton's bounding box is split at its centre into eight octants:
    Q1 the upper four, Q2 the lower four; 1 = front left (+X, +Z), 2 = front
    right, 3 = back right, 4 = back left (counter-clockwise in the X-Z plane
    drawn with Z up, i.e. seen from below). The head is the
    highest end point in Q1, the left hand the end point farthest to +X in
    Q1-1 / Q1-4, the right hand farthest to -X in Q1-2 / Q1-3, each foot the
    lowest end point in the lower octants of its side. Top panel: the front
    view (upper / lower, left / right); bottom panel: seen from above (front /
    back, the quadrant numbers).

    Parameters
    ----------
    graph : SkeletonGraph
    landmarks : Landmarks
    mesh : Mesh, optional

    Returns
    -------
    pyvista.Plotter
    """
    pv = _pv()
    lo, hi = np.asarray(landmarks.box, np.float64)
    c = (lo + hi) / 2
    pad = 1.5 * graph.pitch
    lo, hi = lo - pad, hi + pad
    depth, width = hi[2] - lo[2], hi[0] - lo[0]
    top_weight = max(0.6, min(1.5, 3.6 * depth / width))
    p = _new((1100, 1150), shape=(2, 1), row_weights=[3, top_weight])
    roles = list(landmarks.as_dict().items())
    # landmarks of autorig_warp.place.correspond_tree name the pelvis and chest points too
    tree = "pelvis" in landmarks.index
    used = {landmarks.index[r] for r in ("head", "hand_l", "hand_r", "foot_l", "foot_r") if r in landmarks.index}
    spare = [int(e) for e in graph.ends if int(e) not in used]
    for row, view in enumerate(("front", "top")):
        p.subplot(row, 0)
        for upper in (True, False):
            for quad in "1234":
                xs = (c[0], hi[0]) if quad in "14" else (lo[0], c[0])
                zs = (c[2], hi[2]) if quad in "12" else (lo[2], c[2])
                ys = (c[1], hi[1]) if upper else (lo[1], c[1])
                box = pv.Box(bounds=(xs[0], xs[1], ys[0], ys[1], zs[0], zs[1]))
                if view == "top" and upper:
                    # a checkerboard of greys: the quadrant numbers say which is which
                    p.add_mesh(box, color="#c8c8c8" if quad in "13" else "#e6e6e6", opacity=0.5, lighting=False)
                p.add_mesh(box.extract_feature_edges(), color="#555555", line_width=1.5)
        _add_mesh(p, mesh, 0.15)
        _points(p, graph.positions, COLORS["skeleton"], 3)
        _points(p, graph.positions[spare], KIND_COLORS[1], 12)
        for role, pos in roles:
            _balls(p, pos, 2.6 * graph.pitch, ROLE_COLORS[role])
        if view == "front":
            # octant names where the front view sees them: at the outer corners
            spots, names = [], []
            for upper in (True, False):
                for side in ("+", "-"):
                    x = hi[0] - 0.13 * width if side == "+" else lo[0] + 0.13 * width
                    y = hi[1] - 0.03 * (hi[1] - lo[1]) if upper else lo[1] + 0.05 * (hi[1] - lo[1])
                    q = ("1", "4") if side == "+" else ("2", "3")
                    h = "1" if upper else "2"
                    spots.append((x, y, hi[2]))
                    names.append(f"Q{h}-{q[0]} (front) / Q{h}-{q[1]} (back)")
            _labels(p, spots, names, size=13)
            marks = [pos for _, pos in roles]
            root_text = " (pelvis)" if tree else " (gravity centre)"
            texts = [ROLE_LABELS[r] + (f" in {landmarks.octant[r]}" if r in landmarks.octant else root_text)
                     for r, _ in roles]
            _labels(p, marks, texts, size=14)
            if tree:
                chest = landmarks.index.get("chest")
                if chest is not None and 0 <= chest < len(graph.positions):
                    _balls(p, graph.positions[chest], 2.0 * graph.pitch, "#555555")
                    _labels(p, [graph.positions[chest]], ["chest"], size=14)
                _title(p, "§4.4 the skeleton's box in eight octants (Q1 upper, Q2 lower), for reference: the fit's method\n"
                          "found these by the tree's shape instead (lowest end points = feet, most upright = head, "
                          "farthest out = hands)")
            else:
                _title(p, "§4.4 the skeleton's box, split at its centre into eight octants (Q1 upper, Q2 lower):\n"
                          "head = highest end point in Q1, hands = farthest to each side in Q1, feet = lowest in Q2")
            if spare:
                _note(p, f"red: {len(spare)} end point{'s' if len(spare) > 1 else ''} left unmatched")
            _set_view(p, "front", np.stack([lo, hi]), headroom=0.1)
        else:
            spots, names = [], []
            for quad in "1234":
                x = hi[0] - 0.1 * width if quad in "14" else lo[0] + 0.1 * width
                z = hi[2] - 0.25 * depth if quad in "12" else lo[2] + 0.25 * depth
                spots.append((x, hi[1], z))
                names.append(f"{quad}: {'+' if quad in '14' else '-'}X {'+' if quad in '12' else '-'}Z "
                             f"({'front' if quad in '12' else 'back'} {'left' if quad in '14' else 'right'})")
            _labels(p, spots, names, size=13)
            _title(p, "seen from above, the front at the bottom: 1 = front left, 2 = front right, 3 = back right, "
                      "4 = back left", size=NOTE_SIZE + 1)
            view_box = np.stack([lo, hi])
            if mesh is not None:
                view_box = np.stack([np.minimum(lo, mesh.bounds[0]), np.maximum(hi, mesh.bounds[1])])
            _set_view(p, "top", view_box, headroom=0.16, margin=1.02)
    return p


# ---------------------------------------------------------------------------
# §5


def _rig_polydata(rig):
    pv = _pv()
    pts = np.asarray(rig.positions)
    lines = [(2, int(par), i) for i, par in enumerate(rig.parents) if par >= 0]
    ends = [(i, e) for i, e in enumerate(rig.end_sites) if np.isfinite(e).all()]
    allpts = np.vstack([pts] + [e[None] for _, e in ends]) if ends else pts
    lines += [(2, i, len(pts) + k) for k, (i, _) in enumerate(ends)]
    bones = pv.PolyData(allpts, lines=np.array(lines).ravel()) if lines else pv.PolyData(allpts)
    return bones, pv.PolyData(pts)


def plot_rig(rig, *, mesh=None, plotter=None, color=BLUE, title=None, view: str | None = "front",
             joint_size: float = 9, labels=None):
    """A rig as bones (lines) and joints (balls) over the translucent mesh.

    Parameters
    ----------
    rig : Rig
        In the mesh's frame.
    mesh : Mesh, optional
    plotter : pyvista.Plotter, optional
        Draw into its current panel.
    color : colour
    title : str, optional
    view : {"front", "side", "top", "iso"} or None
        None leaves the camera as it is.
    joint_size : float
        Joint ball size in pixels.
    labels : sequence of str, optional
        Joint names to write beside their joints.

    Returns
    -------
    pyvista.Plotter
    """
    p = _plotter(plotter, (800, 900))
    if title:
        _title(p, title)
    _add_mesh(p, mesh, 0.2)
    bones, joints = _rig_polydata(rig)
    p.add_mesh(bones, color=color, line_width=3)
    p.add_mesh(joints, color=color, point_size=joint_size, render_points_as_spheres=True)
    if labels:
        names = list(rig.names)
        sel = [names.index(n) for n in labels if n in names]
        _labels(p, rig.positions[sel], [names[i].split(":")[-1] for i in sel], size=10)
    if view is not None:
        _set_view(p, view, mesh.bounds if mesh is not None else _bounds_of(rig.positions))
    return p


def _canonical_rig(rig, mesh):
    """``rig`` (in the mesh file's frame) back in the +Y-up frame the mesh record uses."""
    rot = np.asarray(mesh.to_source)
    if np.allclose(rot, np.eye(3)):
        return rig
    # fit_rig returned positions @ rot.T; rot is a rotation, so @ rot undoes it
    return rig.replace(positions=rig.positions @ rot, end_sites=rig.end_sites @ rot)


def _box_edges(a, b):
    pv = _pv()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    hi = np.maximum(hi, lo + 1e-6)
    return pv.Box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])).extract_feature_edges()


def plot_fit(result, *, truth=None, views=("front", "side"), height: int = 760):
    """§5 over the mesh: the template rig as given, after scaling in parts
    (§5.1), after joint adjustment (§5.2), each seen from each view. For a fit
    with ``method="articulated"`` the last panel is that method's placement
    (:func:`autorig_warp.place.place_joints`) instead of §5.2.

    The §5.1 panel also draws the four limb boxes of the skeleton (root to
    each hand and foot end point), whose per-axis size ratios to the rig's
    boxes scale the joints in them; the §5.2 panel the skeleton points each
    joint was moved onto.

    Parameters
    ----------
    result : FitResult
    truth : Rig, optional
        Ground-truth joints to draw (green) over the adjusted rig.
    views : sequence of {"front", "side"}
    height : int
        Picture height in pixels; the width follows.

    Returns
    -------
    pyvista.Plotter
    """
    views = list(views)
    nv = len(views)
    mesh = result.mesh
    weights = [_panel_width(mesh.bounds, height, v, lo=240) for v in views] * 3
    p = _new((sum(weights), height), shape=(1, 3 * nv), col_weights=weights)
    marks = result.landmarks
    fitted = _canonical_rig(result.rig, mesh)
    truth_c = _canonical_rig(truth, mesh) if truth is not None else None
    panels = [
        (result.template, COLORS["template"], "template rig, as given",
         f"{len(result.template)} joints, for another body"),
        (result.scaled, COLORS["scaled"], "§5.1 after scaling in parts",
         "grey: the boxes from the root (black) to each hand and\nfoot end point; each scales the joints inside it"),
        (fitted, COLORS["fitted"], "§5.2 after joint adjustment",
         "each other joint moved onto the\nnearest skeleton voxel (black)"),
    ]
    if result.settings.get("method", "paper") != "paper":
        panels[2] = (fitted, COLORS["fitted"], f"after joint placement ({result.settings['method']})",
                     "beyond the paper: each chain laid along its\nskeleton path (black), joints by bone length")
    bounds = mesh.bounds
    for k, (rig, color, title, note) in enumerate(panels):
        for v_i, view in enumerate(views):
            p.subplot(0, k * nv + v_i)
            if v_i == 0:
                _title(p, title)
                _note(p, note)
            else:
                _title(p, "side", size=NOTE_SIZE)
            plot_rig(rig, mesh=mesh, plotter=p, color=color, view=None, joint_size=8)
            if k == 1:
                for role in ("hand_l", "hand_r", "foot_l", "foot_r"):
                    p.add_mesh(_box_edges(marks.root, getattr(marks, role)), color="#444444", line_width=1.5)
                _balls(p, marks.root, 0.012 * mesh.height, "#000000")
            if k == 2:
                _points(p, result.graph.positions, COLORS["skeleton"], 3)
                if truth_c is not None:
                    _points(p, truth_c.positions, COLORS["truth"], 7)
            _set_view(p, view, bounds, footroom=0.07)
    if truth_c is not None:
        p.subplot(0, 2 * nv)
        _legend(p, [("fitted joints", COLORS["fitted"]), ("ground truth", COLORS["truth"])], loc="lower right")
    return p


def plot_errors(fitted, truth, *, mesh=None, errors=None, views=("front", "side"), worst: int = 5,
                title: str | None = None, height: int = 820):
    """Where a fitted rig is wrong: each joint linked to its ground truth.

    Fitted joints blue, true joints green, a red line between each matched
    pair; the ``worst`` joints are named with their error in % of the height.

    Parameters
    ----------
    fitted, truth : Rig
        In the same frame (a FitResult's ``rig`` and the body's truth).
    mesh : Mesh, optional
    errors : JointErrors, optional
        ``evaluate(fitted, truth, height=...)``; computed (joint-extent height)
        when not given.
    views : sequence of {"front", "side"}
    worst : int
    title : str, optional
    height : int
        Picture height in pixels.

    Returns
    -------
    pyvista.Plotter
    """
    from .evaluate import canonical_name, evaluate

    pv = _pv()
    if errors is None:
        errors = evaluate(fitted, truth)
    fit_index = {canonical_name(n): i for i, n in enumerate(fitted.names)}
    true_index = {canonical_name(n): i for i, n in enumerate(truth.names)}
    names = [n for n in errors.names if n in fit_index and n in true_index]
    a = fitted.positions[[fit_index[n] for n in names]]
    b = truth.positions[[true_index[n] for n in names]]
    bounds = mesh.bounds if mesh is not None else _bounds_of(np.vstack([a, b]))
    views = list(views)
    widths = [_panel_width(bounds, height, v, lo=280) for v in views]
    p = _new((sum(widths), height), shape=(1, len(views)), col_weights=widths)
    bad = [n for n, _ in errors.worst(worst, core_only=True)]
    for k, view in enumerate(views):
        p.subplot(0, k)
        if k == 0:
            _title(p, title or f"joint error: core-22 mean {errors.core_mean:.2f} % of the height "
                                f"({errors.label or 'fit'})")
            _note(p, "blue: fitted joint, green: ground truth, red: the error; named: the worst core joints")
        else:
            _title(p, "side", size=NOTE_SIZE)
        _add_mesh(p, mesh, 0.15)
        plot_rig(truth, plotter=p, color=COLORS["truth"], view=None, joint_size=6)
        plot_rig(fitted, plotter=p, color=COLORS["fitted"], view=None, joint_size=6)
        if len(names):
            lines = np.hstack([np.full((len(names), 1), 2), np.arange(2 * len(names)).reshape(-1, 2)]).ravel()
            pts = np.empty((2 * len(names), 3))
            pts[0::2], pts[1::2] = a, b
            p.add_mesh(pv.PolyData(pts, lines=lines), color=VERMILLION, line_width=3)
        if bad and k == 0:
            sel = [names.index(n) for n in bad if n in names]
            pct = errors.by_joint()
            _labels(p, a[sel], [f"{names[i]} {pct[names[i]]:.1f} %" for i in sel], size=12)
        _set_view(p, view, bounds, footroom=0.05 if k == 0 else 0.0)
    return p


# ---------------------------------------------------------------------------
# output


def to_png(plotter, *, colors: int | None = None, scale: float | None = None) -> bytes:
    """Render off screen and return PNG bytes; the plotter is closed.

    Parameters
    ----------
    plotter : pyvista.Plotter
    colors : int, optional
        Quantize to this many colours (a palette PNG: several times smaller
        for figures of flat colours).
    scale : float, optional
        Resize the picture by this factor.
    """
    from PIL import Image  # pyvista depends on pillow

    image = Image.fromarray(plotter.screenshot(return_img=True))
    plotter.close()
    if scale is not None and scale != 1.0:
        size = (max(1, round(image.width * scale)), max(1, round(image.height * scale)))
        image = image.resize(size, Image.LANCZOS)
    if colors is not None:
        image = image.convert("RGB").quantize(colors=int(colors), method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def save(plotter, path, *, colors: int | None = None, scale: float | None = None) -> Path:
    """Render off screen and write a PNG (atomically); returns the path.

    ``colors`` and ``scale`` as :func:`to_png`. The plotter is closed."""
    from .io.atomic import atomic_path

    path = Path(path)
    data = to_png(plotter, colors=colors, scale=scale)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)
    return path


def show(plotter, *, interactive: bool | None = None, scale: float | None = None):
    """Show a figure in a notebook.

    By default a static PNG (``IPython.display.Image``), which works in every
    notebook front end and in executed notebooks without a screen. With
    ``interactive=True`` (or the environment variable
    ``AUTORIG_NB_INTERACTIVE=1``) and pyvista's trame backend installed, the
    live 3D view instead; without trame, the static image.

    Returns
    -------
    IPython.display.Image or the widget pyvista returns
    """
    from IPython.display import Image

    if interactive is None:
        interactive = os.environ.get("AUTORIG_NB_INTERACTIVE", "") not in ("", "0")
    if interactive:
        try:
            import trame  # noqa: F401
        except ImportError:
            pass
        else:
            return plotter.show(jupyter_backend="trame", return_viewer=True)
    return Image(data=to_png(plotter, scale=scale))


def stage_figures(*, result=None, mesh=None, grid=None, skeleton=None, folder, thinning=True,
                  colors: int | None = None) -> list:
    """Write the figure of every stage record given (or of a whole FitResult).

    Parameters
    ----------
    result : FitResult, optional
        Every stage; otherwise those of ``mesh``, ``grid``, ``skeleton`` given.
    folder : path
        Where the PNGs go (made if missing); names are those of :data:`FIGURES`.
    thinning : bool
        Include the thinning-progress figure (it re-runs the thinning a few
        times).
    colors : int, optional
        Palette size for smaller files (see :func:`to_png`).

    Returns
    -------
    list of Path
        The PNGs written, in :data:`FIGURES` order.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if result is not None:
        mesh, grid, skeleton = result.mesh, result.grid, result.skeleton
        device = result.settings.get("device", "cpu")
        order = result.settings.get("order", "paper")
    else:
        device, order = "cpu", "paper"
    written = []

    def out(plotter, name):
        written.append(save(plotter, folder / name, colors=colors))

    if mesh is not None and grid is not None:
        out(plot_mesh_voxels(mesh, grid), "1_surface_voxels.png")
    if grid is not None:
        out(plot_filled(grid), "2_filled_voxels.png")
        if thinning:
            out(plot_thinning(grid, order=order, device=device), "3_thinning.png")
    if skeleton is not None:
        out(plot_skeleton(skeleton, mesh=mesh), "3_skeleton.png")
    if result is not None:
        out(plot_graph(result.graph, mesh=mesh, skeleton=skeleton), "4_graph.png")
        out(plot_octants(result.graph, result.landmarks, mesh=mesh), "4_octants.png")
        out(plot_fit(result), "5_fit.png")
    return written
