"""fit_rig(): every stage chained, timed, and kept for figures and notebooks."""

from __future__ import annotations

import dataclasses
import functools
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .errors import InputError
from .types import FitResult, Mesh, Rig

__all__ = ["fit_rig", "default_template", "detach_props", "face_front", "METHODS", "Method"]


@dataclass(frozen=True)
class Method:
    """One way to go from the skeleton graph to the fitted rig, by name.

    Attributes
    ----------
    correspond : callable
        ``(graph, grid) -> Landmarks`` (§4.4 or the tree's correspondence).
    place : callable
        ``(template, scaled, graph, grid, landmarks, chains, mesh) -> Rig``:
        the fitted rig, +Y up, from the template and its §5.1 scaling (the
        mesh, turned +Y up and without props, for what its parts say).
    stage : str
        The name its placement is timed under.
    detach_props : bool
        Whether shells apart from the body are dropped first (:func:`detach_props`).
    chains : bool
        Whether it needs the rig's chains by role (:func:`~autorig_warp.chains.find_chains`).
    fingers : bool
        Whether the finger chains are then laid along the fingers found by a
        finer local pass per hand (:func:`~autorig_warp.fingers.place_fingers`).
    """

    correspond: Callable
    place: Callable
    stage: str
    detach_props: bool
    chains: bool
    fingers: bool = False


def _paper_correspond(graph, grid):
    from .correspond import correspond

    return correspond(graph, grid)


def _paper_place(template, scaled, graph, grid, landmarks, chains, mesh):
    from .fit import adjust_joints

    return adjust_joints(scaled, graph)


def _tree_correspond(graph, grid):
    from .tree import correspond_tree

    return correspond_tree(graph, grid)


def _articulated_place(template, scaled, graph, grid, landmarks, chains, mesh):
    from .place import place_joints
    from .upper import refine_upper

    # the mesh's parts: on a multi-part mesh the seams between them are the articulations
    fitted = place_joints(template, graph, grid, landmarks, chains, mesh=mesh)
    # the shoulders, elbows and head where the shape puts them, timed with the placement
    return refine_upper(fitted, template, graph, grid, landmarks, chains)


#: The methods of :func:`fit_rig`, by name: ``"paper"`` (§4.4 octants, §5.1
#: scaling in parts, §5.2 snapping, as published) and ``"articulated"`` (the
#: tree's correspondence, chains laid along their skeleton paths, then the
#: shoulders, elbows and head moved where the shape puts them, :mod:`autorig_warp.upper`).
METHODS = {
    "articulated": Method(_tree_correspond, _articulated_place, "place", detach_props=True, chains=True,
                          fingers=True),
    "paper": Method(_paper_correspond, _paper_place, "adjust", detach_props=False, chains=False),
}


@functools.lru_cache(maxsize=1)
def default_template() -> Rig:
    """The bundled template: the mixamo rig of the neutral anny body, T-pose, metres.
    Read once per process (a :class:`Rig` is immutable: its arrays are read-only)."""
    from .data import TEMPLATE_RIG, data_path
    from .io.rig import load_rig

    # BVH has no unit field; this one is in metres (template_rig.json says so)
    return load_rig(data_path(TEMPLATE_RIG)).replace(units="m")


def detach_props(mesh: Mesh, grid, resolution: int, *, device: str = "cpu") -> tuple:
    """Keep only the body: the shells whose voxels lie in the largest solid
    piece of the grid. A separate object (a floating prop, a base plate
    apart from the feet) would otherwise widen the grid, shift its lattice
    and lower the body's resolution; without it the body is voxelized as if
    alone. Returns (mesh, grid, number of shells dropped)."""
    from scipy import ndimage

    from .voxelize import mesh_shells, voxelize

    shells, _, face_shell, _ = mesh_shells(mesh)  # voxelize asked already: kept, no cost
    if shells <= 1:
        return mesh, grid, 0  # one shell is kept or dropped whole: nothing to detach (no labelling)
    lab, n = ndimage.label(grid.solid, structure=np.ones((3, 3, 3), bool))
    if n <= 1:
        return mesh, grid, 0
    main = int(np.argmax(np.bincount(lab.ravel())[1:])) + 1
    idx = np.floor((mesh.vertices[mesh.faces[:, 0]] - grid.origin) / grid.pitch).astype(int)
    idx = np.clip(idx, 0, np.array(grid.shape) - 1)
    in_main = lab[tuple(idx.T)] == main
    # a shell belongs to the body when most of its triangles' first corners do
    share = np.bincount(face_shell, weights=in_main, minlength=shells) / np.maximum(np.bincount(face_shell, minlength=shells), 1)
    keep = share[face_shell] > 0.5
    if keep.all() or not keep.any():
        return mesh, grid, 0
    fm = None if mesh.face_material is None else mesh.face_material[keep]
    body = dataclasses.replace(mesh, faces=mesh.faces[keep], face_material=fm)  # normals, UVs, materials kept
    return body, voxelize(body, resolution, device=device), int((share <= 0.5).sum())


def fit_rig(
    mesh,
    rig=None,
    *,
    resolution: int = 150,
    method: str = "articulated",
    order: str = "paper",
    up: str = "y",
    front: str | None = None,
    fingers: bool = True,
    skin: bool = True,
    units: str | None = None,
    device: str = "cpu",
    max_memory=None,
) -> FitResult:
    """Fit a rig to a mesh: §2 voxelize, §3 thin, §4 graph and correspondence,
    §5 scaling in parts and joint adjustment.

    Parameters
    ----------
    mesh : Mesh or path
        A human-like mesh standing upright (a path is read with
        :func:`~autorig_warp.io.mesh.load_mesh` and ``up``).
    rig : Rig or path, optional
        The rig to fit; default the bundled mixamo template.
    resolution : int
        Voxels along the height (the paper: 100-200, best 121-149).
    method : {"articulated", "paper"}
        A name in :data:`METHODS`.
        ``"paper"``: §4.4 octant correspondence, §5.1 scaling in parts and
        §5.2 snapping to the nearest skeleton voxel, as the paper describes.
        ``"articulated"`` (default): correspondence by the skeleton tree's
        shape (any arm pose, two-ended feet) and joints laid along each limb's
        skeleton path by the template's bone lengths
        (:mod:`autorig_warp.place`), then the shoulders, the elbows of an
        arm of rigid parts and the head where the shape puts them
        (:mod:`autorig_warp.upper`, timed in the "place" stage).
    order : {"paper", "distance"}
        Candidate order of the thinning (see :func:`~autorig_warp.thin.thin`).
    up : str
        Up axis of a mesh given as a path (see :func:`~autorig_warp.io.mesh.load_mesh`).
    front : str, optional
        The axis the character faces: of the file for a path (as
        :func:`~autorig_warp.io.mesh.load_mesh`), of the +Y-up mesh for a
        Mesh (x, -x, z, -z). Default: detected from the shape and recorded,
        with its confidence, in ``settings["facing"]`` (:func:`face_front`).
    fingers : bool
        With the articulated method, lay the finger chains along the fingers
        found by a finer local pass per hand
        (:func:`~autorig_warp.fingers.place_fingers`; about 26 ms for both
        hands, a third of the fit without binding, on the dev bodies at R=150,
        ``benchmarks/bench_fit.py``);
        False keeps the fingers following the hand as the body's pass places them.
    skin : bool
        Bind the mesh to the fitted rig (:func:`~autorig_warp.bind.bind`,
        geodesic voxel binding, 4 influences): ``FitResult.skin``, timed as
        the "bind" stage. The whole mesh is bound, props that the fit set
        aside included (``FitResult.bound_mesh``).
    units : str, optional
        Length unit of the mesh, recorded on the fitted rig. A mesh file does
        not say; by default the template's unit is kept when the mesh is
        within a factor 3 of the template's height (the same unit, most
        likely), and left unknown ("") otherwise (a body in centimetres fitted
        with a rig in metres).
    device : str
        Warp device for the kernels.
    max_memory : int or str, optional
        Refuse the fit, before voxelizing, when its estimated peak memory is
        over this (bytes or "8G"; default a share of the available memory,
        see :func:`autorig_warp.memory.check_fit`).

    Returns
    -------
    FitResult
        ``rig`` is the fitted rig in the mesh's units and, like every other
        record, in the +Y-up frame the stages work in
        (:meth:`~autorig_warp.types.FitResult.rig_in_file_frame` gives it in
        the file's own frame, which saving writes); every intermediate record
        and each stage's time (s) are kept. ``settings`` holds the options
        and the fit's report: ``"facing"`` (:func:`face_front`) and, for the
        articulated method, ``"fingers_report"`` (per hand, whether its fingers were
        found and laid or why it kept the body-pass placement,
        :func:`~autorig_warp.fingers.place_fingers`).

    Raises
    ------
    InputError
        Bad input; :class:`~autorig_warp.errors.FitError` (a subclass) when a
        stage cannot find what it needs, with a message saying which.
    """
    from .chains import find_chains
    from .fit import scale_in_parts
    from .graph import skeleton_graph
    from .thin import thin
    from .voxelize import voxelize

    if not isinstance(method, str) or method not in METHODS:
        raise InputError(f"method must be one of {tuple(METHODS)}, got {method!r}")
    how = METHODS[method]
    mesh_in = mesh
    timings = {}
    clock = time.perf_counter

    t = clock()
    mesh, template = _inputs(mesh, rig, up=up, front=front)
    chains = find_chains(template) if how.chains else None
    timings["load"] = clock() - t
    t = clock()
    mesh, facing = face_front(mesh, front, path=isinstance(mesh_in, (str, Path)))
    timings["facing"] = clock() - t
    from .memory import check_fit

    check_fit(mesh, resolution, max_memory=max_memory, device=device, bind_bones=_bind_slots() if skin else 0)

    t = clock()
    grid = voxelize(mesh, resolution, device=device)
    whole = mesh
    dropped = 0
    if how.detach_props:
        mesh, grid, dropped = detach_props(mesh, grid, resolution, device=device)
    timings["voxelize"] = clock() - t
    t = clock()
    skeleton = thin(grid, order=order, device=device)
    timings["thin"] = clock() - t
    t = clock()
    graph = skeleton_graph(skeleton)
    timings["graph"] = clock() - t
    t = clock()
    landmarks = how.correspond(graph, grid)
    timings["correspond"] = clock() - t
    t = clock()
    scaled = scale_in_parts(template, landmarks)
    timings["scale"] = clock() - t
    t = clock()
    fitted = how.place(template, scaled, graph, grid, landmarks, chains, mesh)
    timings[how.stage] = clock() - t
    finger_report = None
    if how.fingers and fingers:
        from .fingers import place_fingers

        t = clock()
        fitted, finger_report = place_fingers(fitted, template, mesh, resolution=resolution, device=device)
        timings["fingers"] = clock() - t

    fitted = fitted.replace(units=_units(units, mesh, template))
    weights = None
    if skin:
        from .bind import bind

        t = clock()
        # the fit's own solid when it is the whole mesh's; with props set aside, bind voxelizes the whole
        weights = bind(whole, fitted, grid=grid if dropped == 0 else None, resolution=resolution, device=device)
        timings["bind"] = clock() - t
    settings = dict(resolution=resolution, order=order, device=device, method=method, mesh=mesh.name,
                    shells_dropped=dropped, facing=facing, fingers=bool(fingers and how.fingers), skin=bool(skin))
    if finger_report is not None:
        settings["fingers_report"] = finger_report
    return FitResult(
        rig=fitted,
        template=template,
        scaled=scaled,
        mesh=mesh,
        grid=grid,
        skeleton=skeleton,
        graph=graph,
        landmarks=landmarks,
        timings=timings,
        settings=settings,
        chains=chains,
        skin=weights,
        bound_mesh=whole,
    )


def _bind_slots() -> int:
    # the geodesic binding keeps each voxel's SLOTS nearest bones, a float32 distance and an int32 index each
    from .kernels.skin import SLOTS

    return 2 * SLOTS


_HORIZONTAL = {"x": "+x", "+x": "+x", "-x": "-x", "z": "+z", "+z": "+z", "-z": "-z"}


def face_front(mesh: Mesh, front: str | None = None, *, path: bool = False) -> tuple:
    """The mesh turned about +Y to face +Z (the pipeline's frame), and what
    was done, for the fit's report.

    Parameters
    ----------
    mesh : Mesh
        +Y up, as loaded (``Mesh.to_source`` goes back to the file's frame).
    front : str or None
        ``None``: detect the facing from the shape
        (:func:`~autorig_warp.facing.detect_front`: toes, stance, head). A
        confident answer (:attr:`~autorig_warp.facing.Facing.low` false) is
        used; a guess keeps +Z, the glTF convention a file is loaded in, and
        the report says both. Otherwise the axis the mesh faces in its +Y-up
        frame (x, -x, z, -z), as given by the user; for a mesh read from a
        file (``path=True``) the loader has already turned it, so nothing is
        done here.
    path : bool
        Whether ``mesh`` was read from a file with this ``front``.

    Returns
    -------
    mesh : Mesh
        Facing +Z; ``to_source`` composed with the turn back, so that
        :meth:`~autorig_warp.types.FitResult.rig_in_file_frame` gives the rig
        turned with the file.
    facing : dict
        "front" (the axis the mesh faced, "+x" ...), "detected" (bool),
        "confidence" (float in [0, 1], detected only), "used" (whether the
        detected front was applied) and "report" (one line).

    Raises
    ------
    InputError
        If ``front`` is not a horizontal axis of the +Y-up frame.
    """
    from .facing import Facing, detect_front, face_forward

    if front is not None:
        if path:
            return mesh, dict(front=str(front), detected=False, report=f"facing {front} as given")
        key = _HORIZONTAL.get(str(front).strip().lower())
        if key is None:
            raise InputError(f"front must be one of x, -x, z, -z (the horizontal axes of the +Y-up mesh), got {front!r}")
        return face_forward(mesh, Facing(front=key, confidence=1.0)), dict(front=key, detected=False,
                                                                            report=f"facing {key} as given")
    found = detect_front(mesh)
    info = dict(front=found.front, detected=True, confidence=round(float(found.confidence), 3), used=not found.low,
                report=found.summary)
    if found.low:
        info["report"] += "; +z kept (the file's convention)"
        return mesh, info
    return face_forward(mesh, found), info


def _inputs(mesh, rig, *, up: str, front) -> tuple:
    """The mesh and the template as records, roles found."""
    from .io.mesh import load_mesh
    from .io.rig import load_rig
    from .io.roles import find_roles

    if isinstance(mesh, (str, Path)):
        mesh = load_mesh(mesh, up=up, front=front)
    elif not isinstance(mesh, Mesh):
        raise InputError(f"fit_rig() needs a Mesh or a mesh file path, got {type(mesh).__name__}")
    if rig is None:
        template = default_template()
    elif isinstance(rig, (str, Path)):
        template = load_rig(rig)
    elif isinstance(rig, Rig):
        template = rig
    else:
        raise InputError(f"fit_rig() needs a Rig or a rig file path, got {type(rig).__name__}")
    if template.roles is None:
        template = template.replace(roles=find_roles(template))
    return mesh, template


def _units(units, mesh: Mesh, template: Rig) -> str:
    """The unit recorded on the fitted rig: the template's when the mesh is
    within a factor 2 of the template's height (the same unit, most likely:
    0.85-3.4 m for the bundled 1.7 m template), unknown ("") otherwise, unless
    given. A factor 3 let a 4.53-unit robot of unknown unit be written as
    4.53 m; a character outside the range gets "" rather than a guess."""
    if units is not None:
        return str(units)
    pts = np.vstack([template.positions, template.end_sites])
    extent = float(np.ptp(pts[np.isfinite(pts).all(axis=1), 1]))
    if not extent > 0:
        return ""
    ratio = mesh.height / extent
    return template.units if 0.5 <= ratio <= 2 else ""
