"""One estimate of the peak memory of a whole fit, checked before anything large is allocated.

A fit's memory grows with its voxel grid: a body at R = 1024 has ~2e8 voxels,
and a thin object lying along X gets a grid far wider than tall (a 12 x 0.1 x
0.1 m box at R = 150 has 4e8 voxels, 4e8 of them solid). :func:`check_fit`
estimates the peak of every stage from the grid's shape and the mesh's
volume and area, before the grid exists, and refuses with one line when the
peak is over the limit: by default a share of the memory this machine (or
its container) has available now, or the ``max_memory`` given.

The bytes per voxel below are counted from the arrays each stage holds at its
peak (see the comments) and checked against the measured peak resident
memory of whole fits by ``benchmarks/bench_memory.py``: estimate / measured
0.96-1.37 on the three bundled bodies at R = 100-1024 (2.1 GiB at 1024), and
0.91-1.04 with the figures on dev00 at R = 100-600 (2.6 GiB at 600; the
figures at R = 1024 are estimated at 11.7 GiB, not measured).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InputError, MemoryLimitError

__all__ = [
    "Estimate", "estimate_fit", "check_fit", "voxelize_bytes", "available_bytes", "default_limit",
    "parse_size", "format_bytes", "DEFAULT_SHARE",
]

#: Share of the available memory a fit may use when no limit is given: the
#: rest is left to the system and the other programs running.
DEFAULT_SHARE = 0.75

# -- bytes per voxel of the grid (every voxel, empty ones included) ---------
# voxelize: Warp's labels (1, the numpy view shares them), fill_interior's
# empty mask (1), ndimage.label's int32 components (4), the inside mask (1),
# VoxelGrid's copy (1)
VOXELIZE_PER_VOXEL = 8
# the grid's labels, kept by the FitResult through every later stage
GRID_PER_VOXEL = 1
# detach_props: ndimage.label int32 components (4) of the solid mask (1)
DETACH_PER_VOXEL = 5
# thinning: the filled mask (1), its padded uint8 copy (1), Warp's copy (1),
# the result (1)
THIN_PER_VOXEL = 4
# the skeleton mask, kept by the FitResult after thinning
SKELETON_PER_VOXEL = 1
# place_joints: boolean masks and distance transforms of boxes around the
# neck and limbs; measured 1.8 B/voxel at R = 600
PLACE_PER_VOXEL = 2
# -- bytes per filled voxel (the voxels thinning runs on) --------------------
# coordinates (int64 x 3 = 24), flat indices (4), six orders (6 x 4 = 24) and
# their Warp copies (24), candidate flags (1), and lexsort's int64 keys and
# result for one direction at a time (16)
THIN_PER_FILLED = 93
# -- bytes per triangle -------------------------------------------------------
# the loaded mesh: trimesh's arrays while reading, then Mesh's vertices (24 per
# vertex, ~half a vertex per face) and faces (12); measured 233 B/face
MESH_PER_FACE = 240
# voxelize: the (3, 3) float64 corners in grid coordinates, their gather
# temporary and Warp copy (3 x 72), the counts and their scan (2 x 8)
TRIANGLES_PER_FACE = 3 * 72 + 2 * 8
# -- figures ------------------------------------------------------------------
# pyvista/VTK's import and off-screen render windows: the figures of a small
# grid peak at ~540 MiB whatever its size (measured at R = 150-300). A large
# grid's peak is the thinning figure, which draws the filled volume at
# iterations 0, 1 and 2 side by side: three near-full copies of the filled
# voxels as VTK hexahedra (8 int64 point ids, offset, type, shared points)
# and the surfaces rendered from them, ~300 B per voxel each; fitted to the
# measured peaks at R = 300-600 (within 15 %)
FIGURES_FLOOR = 540 * 2**20
FIGURES_BASE = 230 * 2**20
FIGURES_PER_FILLED = 900
# binding: one float32 distance field per bone over the solid voxels
BIND_PER_BONE_SOLID = 4

# How many voxels a closed surface of area A marks, per A / pitch^2 (1.37-1.43
# on the bundled bodies at R = 100-600, a conservative triangle/box test), and
# how far outside the enclosed volume the solid reaches, per A / pitch^2
SURFACE_PER_AREA = 1.45
SOLID_OUTSIDE_PER_AREA = 0.7

_UNITS = {"": 1, "b": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}


@dataclass(frozen=True)
class Estimate:
    """The estimated peak memory of a fit, per stage.

    Attributes
    ----------
    shape : tuple of 3 int
        The voxel grid's shape.
    resolution : int
    solid, filled, surface : int
        Predicted voxel counts (from the mesh's volume and area).
    stages : dict of str to int
        Peak bytes of each stage, everything still held from earlier stages
        included.
    """

    shape: tuple
    resolution: int
    solid: int
    filled: int
    surface: int
    stages: dict = field(default_factory=dict)

    @property
    def peak(self) -> int:
        """Bytes at the fit's peak: the largest stage."""
        return max(self.stages.values())

    @property
    def peak_stage(self) -> str:
        return max(self.stages, key=self.stages.get)

    def grid_text(self) -> str:
        x, y, z = self.shape
        return f"a {x} x {y} x {z} grid ({x * y * z:.3g} voxels) at resolution {self.resolution}"


def voxelize_bytes(shape, n_faces: int) -> int:
    """Peak bytes :func:`~autorig_warp.voxelize.voxelize` holds for a grid of
    ``shape`` and a mesh of ``n_faces`` triangles.

    Raises
    ------
    InputError
        ``shape`` is not three positive sizes (a mesh whose extent overflows
        float64, such as coordinates of +-1e308, gives a grid of no size).
    """
    shape = tuple(shape)
    if len(shape) != 3 or not all(isinstance(n, (int, np.integer)) and n > 0 for n in shape):
        raise InputError(
            f"the voxel grid would be {' x '.join(str(n) for n in shape)}: the mesh's extent is not a finite "
            "size (coordinates near +-1e308 overflow); scale or clean the mesh"
        )
    voxels = int(np.prod(shape, dtype=object))
    return voxels * VOXELIZE_PER_VOXEL + int(n_faces) * TRIANGLES_PER_FACE


def _volume_and_area(mesh) -> tuple:
    """Enclosed volume (|signed volume|, divergence theorem) and surface area
    of the triangles, in the mesh's units. Corners are taken relative to a
    point of the mesh (the mean of some triangles' first corners) so that a
    mesh far from the origin loses no precision.

    With ``u = b - a`` and ``w = c - a`` per triangle, the area is
    ``|u x w| / 2`` and the signed volume of its tetrahedron with the centre
    ``a . (b x c) / 6 = a . (u x w) / 6``, so one cross product serves both.
    Computed per coordinate on (3, n) rows: it runs before every fit, and
    numpy's generic ``cross`` and a per-corner (n, 3) gather took ~5 ms of a
    body's ~0.4 s."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    if len(faces) == 0:
        return 0.0, 0.0
    centre = v[faces[:: max(1, len(faces) // 4096), 0]].mean(axis=0)
    x, y, z = np.take((v - centre).T, faces.T, axis=1)  # each (3 corners, n faces)
    ux, uy, uz = x[1] - x[0], y[1] - y[0], z[1] - z[0]
    wx, wy, wz = x[2] - x[0], y[2] - y[0], z[2] - z[0]
    cx, cy, cz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
    area = float(np.sqrt(cx * cx + cy * cy + cz * cz).sum()) / 2
    # einsum, not @: a matrix product goes to the BLAS, whose threads, woken
    # in a process that has run the stages, took 10-20 ms here on 2 busy cores
    volume = abs(float(np.einsum("i,i->", x[0], cx) + np.einsum("i,i->", y[0], cy) + np.einsum("i,i->", z[0], cz))) / 6
    return volume, area


def estimate_fit(mesh, resolution: int, *, figures: bool = False, bind_bones: int = 0) -> Estimate:
    """Estimate the peak memory of fitting a rig to ``mesh`` at ``resolution``.

    Solid voxels are predicted from the mesh's enclosed volume V and area A
    at pitch p: ``V / p^3 + 0.7 A / p^2`` (within 2 % of the voxelization on
    the bundled bodies at R = 100-600), never more than the grid holds. A mesh
    with holes or inconsistent winding has a less reliable V; the grid's size
    still bounds every per-voxel term.

    Parameters
    ----------
    mesh : Mesh
        In the +Y-up frame the stages work in.
    resolution : int
        Voxels along the height.
    figures : bool
        Count the stage figures (:func:`autorig_warp.viz.stage_figures`).
    bind_bones : int
        Count skin binding with this many bones (a float32 distance field
        per bone over the solid voxels); 0 when the fit does not bind.

    Returns
    -------
    Estimate
    """
    from .voxelize import grid_for

    spec = grid_for(mesh, resolution)
    n_faces = len(mesh.faces)
    voxelize = voxelize_bytes(spec.shape, n_faces)
    voxels = int(np.prod(spec.shape, dtype=object))
    volume, area = _volume_and_area(mesh)
    p = spec.pitch
    inside, shell = volume / p**3, area / p**2
    solid = int(min(voxels, inside + SOLID_OUTSIDE_PER_AREA * shell))
    surface = int(min(solid, SURFACE_PER_AREA * shell))
    filled = max(0, solid - surface)
    held = n_faces * MESH_PER_FACE
    grid = held + voxels * GRID_PER_VOXEL
    stages = {
        "voxelize": held + voxelize,
        "detach": grid + voxels * DETACH_PER_VOXEL,
        "thin": grid + voxels * THIN_PER_VOXEL + filled * THIN_PER_FILLED,
        "place": grid + voxels * (SKELETON_PER_VOXEL + PLACE_PER_VOXEL),
    }
    if bind_bones:
        stages["bind"] = grid + voxels * SKELETON_PER_VOXEL + int(bind_bones) * solid * BIND_PER_BONE_SOLID
    if figures:
        drawn = max(FIGURES_FLOOR, FIGURES_BASE + filled * FIGURES_PER_FILLED)
        stages["figures"] = grid + voxels * SKELETON_PER_VOXEL + drawn
    return Estimate(shape=tuple(spec.shape), resolution=int(resolution), solid=solid, filled=filled,
                    surface=surface, stages=stages)


def check_fit(mesh, resolution: int, *, max_memory=None, figures: bool = False, bind_bones: int = 0,
              device: str = "cpu", stages=None) -> Estimate:
    """Refuse a fit whose estimated peak memory is over the limit; the guard
    :func:`~autorig_warp.pipeline.fit_rig` runs before voxelizing.

    Parameters
    ----------
    mesh : Mesh
    resolution : int
    max_memory : int or str, optional
        The limit, in bytes or as a size ("8G", "512M"); default
        :func:`default_limit`.
    figures, bind_bones
        As in :func:`estimate_fit`.
    device : str
        The Warp device of the fit; a name Warp does not know is refused here,
        before any work.
    stages : sequence of str, optional
        Count only these stages (``("voxelize",)`` for a voxelization alone);
        default all of :attr:`Estimate.stages`.

    Returns
    -------
    Estimate

    Raises
    ------
    MemoryLimitError
        One line naming the grid, the estimate, its largest stage and the limit.
    InputError
        A bad ``max_memory`` or ``device``.
    """
    _check_device(device)
    limit = default_limit() if max_memory is None else parse_size(max_memory)
    est = estimate_fit(mesh, resolution, figures=figures, bind_bones=bind_bones)
    if stages is not None:
        est = replace(est, stages={k: v for k, v in est.stages.items() if k in stages})
    if est.peak > limit:
        source = ("the limit given" if max_memory is not None
                  else f"{DEFAULT_SHARE:.0%} of the {format_bytes(available_bytes())} available")
        raise MemoryLimitError(
            f"{mesh.name}: {est.grid_text()} needs about {format_bytes(est.peak)} ({est.peak_stage}), "
            f"more than the limit of {format_bytes(limit)} ({source}); lower the resolution, "
            "or raise the limit with --max-memory (max_memory=)"
        )
    return est


def _check_device(device) -> None:
    if device == "cpu":
        return
    if not isinstance(device, str):
        raise InputError(f"device must be a Warp device name such as 'cpu' or 'cuda:0', got {type(device).__name__}")
    import warp as wp

    try:
        wp.get_device(device)
    except (ValueError, RuntimeError) as exc:
        names = ", ".join(repr(str(d)) for d in wp.get_devices())
        raise InputError(f"device {device!r} is not a Warp device of this machine ({names}): {exc}") from None


def available_bytes() -> int:
    """Memory available to this process now: the system's MemAvailable, or
    less when a container (cgroup) limit leaves less."""
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = 4 * 2**30  # no way to ask (Windows without psutil): assume a small machine
    cgroup = _cgroup_room()
    return min(avail, cgroup) if cgroup is not None else avail


def _cgroup_room():
    """Bytes left under a cgroup memory limit (v2, then v1), or None."""
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            with open(limit_file) as f:
                text = f.read().strip()
            if text == "max":
                return None
            with open(usage_file) as f:
                usage = int(f.read().strip())
            limit = int(text)
        except (OSError, ValueError):
            continue
        if limit >= 2**60:  # v1's "no limit"
            return None
        return max(0, limit - usage)
    return None


def default_limit() -> int:
    """:data:`DEFAULT_SHARE` of :func:`available_bytes`."""
    return int(DEFAULT_SHARE * available_bytes())


def parse_size(value) -> int:
    """Bytes from ``"8G"``, ``"512M"``, ``"1.5GiB"``, ``"800MB"`` or a number of bytes.

    Units are binary (K = 1024); a bare number is bytes and must be at least
    1 MiB (``--max-memory 8`` is more likely a forgotten unit than 8 bytes).

    Raises
    ------
    InputError
        Not a size, not positive, or a bare number under 1 MiB.
    """
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        number, unit = float(value), ""
    elif isinstance(value, float):
        number, unit = value, ""
    elif isinstance(value, str):
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:e[0-9]+)?)\s*([kmgt]?)(?:i?b)?\s*", value.lower())
        if not m:
            raise InputError(f"memory size {value!r}: expected a number with a unit, such as 8G, 512M or 1.5GiB")
        number, unit = float(m.group(1)), m.group(2)
    else:
        raise InputError(f"memory size must be a number of bytes or a string such as '8G', got {type(value).__name__}")
    size = number * _UNITS[unit]
    if not np.isfinite(size) or size <= 0:
        raise InputError(f"memory size {value!r}: expected a positive size")
    if unit == "" and size < 2**20:
        raise InputError(f"memory size {value!r} is under 1 MiB; give a unit, such as {value}G")
    return int(size)


def format_bytes(n: int) -> str:
    """``3.87 GiB``, ``512 MiB``."""
    n = float(n)
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} B"
