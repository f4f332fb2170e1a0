"""Tests of §2 voxelization (autorig_warp.voxelize).

Order: edge cases, then the surface against an independent brute-force
reference, the fill, the grid geometry, the errors, and last the checks on a
bundled body at R = 150.

The reference triangle/box test clips the triangle polygon against the six
planes of the box (Sutherland-Hodgman) and calls them overlapping when anything
is left; the kernel uses the separating-axis theorem instead. The kernel marks
a voxel when the triangle meets its box grown by SURFACE_TOL (1e-6 voxel), so
it must mark every voxel whose box shrunk by REF_TOL (1e-4 voxel) the triangle
meets, and may mark only voxels whose box grown by REF_TOL it meets.
"""

from __future__ import annotations

import doctest
import importlib

import numpy as np
import pytest
import trimesh
import warp as wp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from autorig_warp.data import data_path
from autorig_warp.errors import InputError
from autorig_warp.kernels import voxel as voxel_kernels
from autorig_warp.types import Mesh, VoxelGrid
from autorig_warp.voxelize import MAX_BYTES, SURFACE_TOL, estimate_bytes, grid_for, voxelize

# the package re-exports the function voxelize(); these tests need the module itself
voxelize_module = importlib.import_module("autorig_warp.voxelize")

REF_TOL = 1e-4  # voxels; > SURFACE_TOL plus any rounding, << a voxel


# --------------------------------------------------------------------------
# the independent reference


def _clip(poly, axis, bound, keep_above):
    """Sutherland-Hodgman: the part of polygon ``poly`` (list of (3,) arrays)
    on one side of the plane ``x[axis] == bound`` (the plane included)."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        da = a[axis] - bound if keep_above else bound - a[axis]
        db = b[axis] - bound if keep_above else bound - b[axis]
        if da >= 0:
            out.append(a)
        if (da >= 0) != (db >= 0):
            out.append(a + (da / (da - db)) * (b - a))
    return out


def triangle_meets_box(tri, lo, hi) -> bool:
    """True if the triangle ``tri`` (3, 3) meets the box ``[lo, hi]``.

    Works for zero-area triangles too (the polygon is then a segment or a
    point, which clipping handles the same way).
    """
    poly = [np.asarray(p, dtype=np.float64) for p in tri]
    for axis in range(3):
        poly = _clip(poly, axis, lo[axis], keep_above=True)
        if not poly:
            return False
        poly = _clip(poly, axis, hi[axis], keep_above=False)
        if not poly:
            return False
    return True


def reference_surface(grid: VoxelGrid, vertices, faces, tol=REF_TOL):
    """(must, may): (X, Y, Z) bool, voxels whose box shrunk / grown by ``tol``
    voxels some triangle meets. Brute force over each triangle's box."""
    shape = np.array(grid.shape)
    must = np.zeros(grid.shape, bool)
    may = np.zeros(grid.shape, bool)
    g = (np.asarray(vertices, np.float64) - grid.origin) / grid.pitch
    for tri in g[np.asarray(faces)]:
        lo = np.clip(np.floor(tri.min(0)) - 1, 0, shape - 1).astype(int)
        hi = np.clip(np.floor(tri.max(0)) + 1, 0, shape - 1).astype(int)
        idx = np.stack(
            np.meshgrid(*[np.arange(lo[a], hi[a] + 1) for a in range(3)], indexing="ij"), -1
        ).reshape(-1, 3)
        # keep big triangles cheap: a box can only meet the plane if its centre
        # is within half a diagonal of it (skipped for zero-area triangles)
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        if np.linalg.norm(n) > 1e-9:
            dist = np.abs((idx + 0.5 - tri[0]) @ (n / np.linalg.norm(n)))
            idx = idx[dist <= np.sqrt(3) / 2 + 2 * tol]
        for i in idx:
            if triangle_meets_box(tri, i - tol, i + 1 + tol):
                may[tuple(i)] = True
                if triangle_meets_box(tri, i + tol, i + 1 - tol):
                    must[tuple(i)] = True
    return must, may


def assert_surface_matches_reference(grid, vertices, faces):
    must, may = reference_surface(grid, vertices, faces)
    surface = grid.labels == VoxelGrid.SURFACE
    missed = np.argwhere(must & ~surface)
    extra = np.argwhere(surface & ~may)
    assert len(missed) == 0, (
        f"{len(missed)} voxels a triangle crosses (box shrunk by {REF_TOL} voxel) are not surface, "
        f"e.g. {missed[:5].tolist()} with labels {grid.labels[tuple(missed[:5].T)].tolist()}"
    )
    assert len(extra) == 0, (
        f"{len(extra)} surface voxels no triangle touches (box grown by {REF_TOL} voxel), e.g. {extra[:5].tolist()}"
    )
    return must, may


# --------------------------------------------------------------------------
# small meshes


def box_mesh(lo, hi) -> Mesh:
    """Closed axis-aligned box with corners ``lo`` and ``hi``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(extents=hi - lo)
    b.apply_translation((lo + hi) / 2 - b.bounds.mean(axis=0))
    v = np.asarray(b.vertices)
    # snap: trimesh's box is built from +-extents/2, which may round differently
    v = np.where(np.isclose(v, lo), lo, np.where(np.isclose(v, hi), hi, v))
    return Mesh(v, b.faces)


def merge(*meshes: Mesh) -> Mesh:
    verts, faces, base = [], [], 0
    for m in meshes:
        verts.append(m.vertices)
        faces.append(m.faces + base)
        base += len(m.vertices)
    return Mesh(np.concatenate(verts), np.concatenate(faces))


def sphere_mesh(radius=1.0, subdivisions=3) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return Mesh(s.vertices, s.faces)


def box_with_top_hole(size, hole_lo, hole_hi) -> Mesh:
    """The box [0, size]^3 without its top face, closed by a ring around the
    square hole [hole_lo, hole_hi]^2 (in x and z)."""
    s, a, b = float(size), float(hole_lo), float(hole_hi)
    open_box = trimesh.creation.box(extents=(s, s, s))
    open_box.apply_translation((s / 2, s / 2, s / 2))
    keep = ~np.all(np.isclose(open_box.triangles[:, :, 1], s), axis=1)
    walls = Mesh(open_box.vertices, open_box.faces[keep])
    # ring = four rectangles in the plane y = s: x<a, x>b, and a<=x<=b with z<a or z>b
    rects = [(0, a, 0, s), (b, s, 0, s), (a, b, 0, a), (a, b, b, s)]
    verts, faces = [], []
    for x0, x1, z0, z1 in rects:
        k = len(verts)
        verts += [[x0, s, z0], [x1, s, z0], [x1, s, z1], [x0, s, z1]]
        faces += [[k, k + 2, k + 1], [k, k + 3, k + 2]]
    return merge(walls, Mesh(verts, faces))


def frame_points(lo, hi):
    """Two zero-area 'triangles' (points) that fix the grid to the box [lo, hi]."""
    return Mesh([lo, hi], [[0, 0, 0], [1, 1, 1]])


# --------------------------------------------------------------------------
# edge cases


def test_one_triangle_marks_exactly_the_voxels_it_crosses():
    mesh = Mesh([[0.0, 0.0, 0.0], [1.0, 2.0, 0.3], [0.4, 1.1, 1.3]], [[0, 1, 2]])
    grid = voxelize(mesh, 16)
    assert set(np.unique(grid.labels)) <= {0, 1}, "an open triangle encloses nothing; no voxel may be filled"
    must, _ = assert_surface_matches_reference(grid, mesh.vertices, mesh.faces)
    assert must.sum() > 16  # crosses the whole height, so the test did test something


def test_tiny_mesh_is_voxelized_at_its_own_scale():
    tet = Mesh(1e-6 * np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 1.0]]), [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    grid = voxelize(tet, 16)
    assert grid.shape == (10, 18, 10)
    assert grid.pitch == pytest.approx(2e-6 / 16, rel=1e-12)
    assert grid.filled.any(), "a closed tetrahedron 8 voxels wide must have an interior"
    assert_surface_matches_reference(grid, tet.vertices, tet.faces)


def test_box_on_voxel_boundaries_gives_exact_layers():
    # pitch 0.25: every face of the box and the inner plane y = 2 lie exactly
    # on voxel faces; the inner plane must mark the layers on both sides
    box = box_mesh([0, 0, 0], [4, 4, 4])
    plane = Mesh([[0, 2, 0], [4, 2, 0], [4, 2, 4], [0, 2, 4]], [[0, 1, 2], [0, 2, 3]])
    # fill="flood": the paper's fill; "auto" would count the plane inside the box as filled
    grid = voxelize(merge(box, plane), 16, fill="flood")
    assert grid.shape == (18, 18, 18)
    assert np.allclose(grid.origin, -0.25) and grid.pitch == 0.25
    expect = np.zeros((18, 18, 18), np.uint8)
    expect[1:17, 1:17, 1:17] = 1
    expect[2:16, 2:16, 2:16] = 2
    expect[2:16, 8:10, 2:16] = 1  # y = 2 is the face between layers 8 and 9
    diff = np.argwhere(grid.labels != expect)
    assert len(diff) == 0, f"{len(diff)} voxels differ from the exact layers, e.g. {diff[:5].tolist()}"


def test_face_on_a_voxel_boundary_after_rounding_marks_both_sides():
    # pitch 0.3 / 16 is not a binary fraction: y = 5 * pitch lands on a voxel
    # face only up to rounding, which SURFACE_TOL absorbs
    h = 0.3
    y = h * 5 / 16
    mesh = merge(
        frame_points([0, 0, 0], [h, h, h]),
        Mesh([[0.01, y, 0.01], [0.29, y, 0.01], [0.29, y, 0.29], [0.01, y, 0.29]], [[0, 1, 2], [0, 2, 3]]),
    )
    grid = voxelize(mesh, 16)
    layers = np.flatnonzero(grid.surface[2:-2, :, 2:-2].any(axis=(0, 2)))
    assert layers.tolist() == [5, 6], f"a plane on the face between layers 5 and 6 marked layers {layers.tolist()}"
    assert grid.surface[2:-2, 5, 2:-2].all() and grid.surface[2:-2, 6, 2:-2].all()


def test_thin_sheet_and_thin_box():
    # a flat vertical sheet: zero depth still gets one interior voxel along Z
    sheet = Mesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    grid = voxelize(sheet, 16)
    assert grid.shape[2] == 3
    assert grid.surface[1:17, 1:17, 1].all() and grid.labels.sum() == 16 * 16
    # a closed box a tenth of a voxel thick: all surface, nothing inside
    slab = box_mesh([0, 0, 0.5], [1, 1, 0.5 + 0.1 / 16])
    grid = voxelize(slab, 16)
    assert not grid.filled.any(), "a box thinner than a voxel has no interior voxel"
    assert_surface_matches_reference(grid, slab.vertices, slab.faces)


def test_degenerate_triangles_do_not_crash_and_mark_their_segment():
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 1.0]])
    verts = np.vstack([tet, [[0.1, 0.3, 0.2], [0.9, 1.7, 0.6], [0.5, 1.0, 0.4]]])  # 6 is the midpoint of 4-5
    faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3], [4, 5, 6], [4, 4, 5], [5, 5, 5]]
    mesh = Mesh(verts, faces)
    grid = voxelize(mesh, 16, fill="flood")  # the surface itself, no shell merging
    assert_surface_matches_reference(grid, mesh.vertices, mesh.faces)
    assert voxelize(mesh, 16).filled.any()  # auto: the stray segment and points do not break the fill
    only_points = Mesh([[0, 0, 0], [0, 1, 0], [0.5, 0.5, 0.5]], [[0, 0, 1], [2, 2, 2]])
    grid = voxelize(only_points, 16, fill="flood")
    assert_surface_matches_reference(grid, only_points.vertices, only_points.faces)


# --------------------------------------------------------------------------
# the surface against the reference


@wp.kernel
def _overlap(tris: wp.array2d(dtype=wp.vec3d), half: wp.float64, out_hit: wp.array(dtype=wp.int32)):
    i = wp.tid()
    if voxel_kernels.tri_box_overlap(tris[i, 0], tris[i, 1], tris[i, 2], half):
        out_hit[i] = 1


def test_triangle_box_test_against_clipping():
    # the kernels' separating-axis test alone, on triangles around the box
    # [-0.5, 0.5]^3: random ones, ones on a lattice of quarters that touch
    # faces, edges and corners exactly, and degenerate ones
    rng = np.random.default_rng(1)
    n = 1500
    tris = np.concatenate(
        [
            rng.uniform(-1.5, 1.5, (n, 3, 3)),
            rng.uniform(-0.8, 0.8, (n, 1, 3)) + rng.normal(0, 0.3, (n, 3, 3)),
            rng.integers(-6, 7, (n, 3, 3)) / 4.0,
        ]
    )
    tris[::7, 2] = tris[::7, 0]  # segments
    tris[::11, 1:] = tris[::11, :1]  # points
    hit = wp.zeros(len(tris), dtype=wp.int32, device="cpu")
    wp.launch(_overlap, dim=len(tris), inputs=[wp.array(tris, dtype=wp.vec3d, device="cpu"), 0.5], outputs=[hit], device="cpu")
    hit = hit.numpy().astype(bool)
    eps = 1e-9
    must = np.array([triangle_meets_box(t, np.full(3, -0.5 + eps), np.full(3, 0.5 - eps)) for t in tris])
    may = np.array([triangle_meets_box(t, np.full(3, -0.5 - eps), np.full(3, 0.5 + eps)) for t in tris])
    assert must.sum() > 1000 and (~may).sum() > 1000, "the sample must hold both overlapping and separate triangles"
    missed, extra = np.flatnonzero(must & ~hit), np.flatnonzero(hit & ~may)
    assert len(missed) == 0, f"{len(missed)} overlapping triangles reported separate (tol {eps}), e.g. {tris[missed[:2]].tolist()}"
    assert len(extra) == 0, f"{len(extra)} separate triangles reported overlapping (tol {eps}), e.g. {tris[extra[:2]].tolist()}"
    touching = may & ~must
    assert hit[touching].all(), "a triangle exactly touching the box must count as overlapping"


def test_surface_matches_reference_on_small_meshes():
    rng = np.random.default_rng(0)
    soup = rng.uniform(0, 1, size=(40, 3, 3))
    soup[:10] = soup[:10, :1] + 0.05 * (soup[:10] - soup[:10, :1])  # small triangles
    soup[10:15, 2] = soup[10:15, 0] + 1e-7 * rng.normal(size=(5, 3))  # slivers
    meshes = {
        "sphere": sphere_mesh(1.0, 2),
        "soup": Mesh(soup.reshape(-1, 3), np.arange(120).reshape(-1, 3)),
        "big triangles": Mesh([[0, 0, 0], [1, 1, 0.2], [0.1, 0.9, 1], [1, 0, 1]], [[0, 1, 2], [0, 3, 1]]),
    }
    for name, mesh in meshes.items():
        for res in (16, 23):
            grid = voxelize(mesh, res, fill="flood")  # the surface as marked, no shell merging
            try:
                assert_surface_matches_reference(grid, mesh.vertices, mesh.faces)
            except AssertionError as exc:
                raise AssertionError(f"{name} at R={res}: {exc}") from None


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.integers(0, 64), min_size=9, max_size=9), st.integers(0, 2**31 - 1))
def test_surface_matches_reference_on_lattice_triangles(quarters, seed):
    # vertices on a lattice of quarter voxels hit voxel faces, edges and
    # corners exactly; the frame makes grid coordinates = world + 1
    tri = np.array(quarters, float).reshape(3, 3) / 4
    rng = np.random.default_rng(seed)
    if rng.random() < 0.3:
        tri[2] = tri[0] + rng.integers(0, 3) * (tri[1] - tri[0]) / 2  # collinear
    mesh = merge(frame_points([0, 0, 0], [16, 16, 16]), Mesh(tri, [[0, 1, 2]]))
    grid = voxelize(mesh, 16, fill="flood")
    assert grid.pitch == 1.0 and np.all(grid.origin == -1.0)
    assert_surface_matches_reference(grid, mesh.vertices, mesh.faces)


# --------------------------------------------------------------------------
# the fill


def test_fill_sphere():
    r = 1.0
    sphere = sphere_mesh(r, 4)
    grid = voxelize(sphere, 32)
    centres = grid.centers(np.argwhere(np.ones(grid.shape, bool))).reshape(grid.shape + (3,))
    dist = np.linalg.norm(centres, axis=-1)
    half_diag = np.sqrt(3) / 2 * grid.pitch
    inner_r = r * np.cos(np.pi / 60)  # icosphere(4) faces (circumradius ~2.3 degrees) lie farther out
    assert grid.solid[dist < inner_r].all(), "a voxel centred inside the sphere is empty"
    assert not grid.filled[dist > r].any(), "a filled voxel lies outside the sphere"
    assert grid.filled[dist < inner_r - half_diag].all(), "a voxel entirely inside is not filled"


def test_fill_box_and_closed_pocket():
    outer = box_mesh([0, 0, 0], [4, 4, 4])
    grid = voxelize(outer, 16)
    assert (grid.labels[2:16, 2:16, 2:16] == 2).all()
    # a cavity inside the wall: unreachable from outside, so it is filled too
    inner = box_mesh([1, 1, 1], [3, 3, 3])
    grid = voxelize(merge(outer, inner), 16)
    assert (grid.labels[6:12, 6:12, 6:12] == 2).all(), "a closed pocket must be filled"
    assert (grid.labels[2:4, 2:16, 2:16] == 2).all()


def test_fill_hole_narrower_than_a_voxel_is_sealed_wider_lets_outside_in():
    # box of 16 voxels (pitch 1/16 of 1.0); holes in the top face
    narrow = box_with_top_hole(1.0, 0.5 - 0.4 / 32, 0.5 + 0.4 / 32)  # 0.4 voxel wide
    grid = voxelize(narrow, 16, fill="flood")
    assert (grid.labels[2:16, 2:16, 2:16] == 2).all(), "a hole narrower than a voxel must be sealed"
    wide = box_with_top_hole(1.0, 0.5 - 1.5 / 16, 0.5 + 1.5 / 16)  # 3 voxels wide
    grid = voxelize(wide, 16, fill="flood")
    assert not grid.filled.any(), "a hole 3 voxels wide lets the outside in: nothing may be filled"
    assert grid.surface.any()


def test_fill_auto_uses_the_winding_number_on_a_mesh_with_a_hole():
    wide = box_with_top_hole(1.0, 0.5 - 1.5 / 16, 0.5 + 1.5 / 16)  # 3 voxels wide: a flood fill leaks
    grid = voxelize(wide, 16)  # fill="auto" sees the open edges
    assert (grid.labels[2:16, 2:15, 2:16] == 2).all(), "the winding number must fill a holed box"
    assert np.array_equal(grid.surface, voxelize(wide, 16, fill="flood").surface)
    assert np.array_equal(voxelize(wide, 16, fill="winding").labels, grid.labels)


def test_fill_auto_counts_inner_shells_as_filled():
    outer = box_mesh([0, 0, 0], [4, 4, 4])
    inner = box_mesh([1, 1, 1], [3, 3, 3])
    grid = voxelize(merge(outer, inner), 16)
    assert (grid.labels[2:16, 2:16, 2:16] >= 2).all(), "an inner shell is part of the solid"
    assert (grid.labels == 3).any() and np.array_equal(grid.labels == 1, voxelize(outer, 16).labels == 1)


def test_bad_fill_option():
    with pytest.raises(InputError, match="fill must be one of"):
        voxelize(box_mesh([0, 0, 0], [1, 1, 1]), 16, fill="magic")


# --------------------------------------------------------------------------
# the grid geometry


@pytest.mark.parametrize("res", [16, 57, 150])
def test_grid_geometry(res):
    rng = np.random.default_rng(res)
    mesh = Mesh(rng.normal(size=(30, 3)) * [0.7, 1.3, 0.2] + [3, -2, 1], rng.integers(0, 30, size=(40, 3)))
    lo, hi = mesh.bounds
    spec = grid_for(mesh, res)
    grid = voxelize(mesh, res)
    assert grid.shape == spec.shape and np.array_equal(grid.origin, spec.origin) and grid.pitch == spec.pitch
    assert grid.shape[1] == res + 2
    assert grid.pitch == pytest.approx((hi[1] - lo[1]) / res, rel=1e-14)
    inner = np.array(grid.shape) - 2
    assert np.array_equal(inner, np.maximum(1, np.ceil((hi - lo) / grid.pitch - 1e-9)))
    # the mesh lies inside the interior and is centred in X and Z
    top = grid.origin + np.array(grid.shape) * grid.pitch
    assert np.all(grid.origin + grid.pitch <= lo + 1e-12) and np.all(hi <= top - grid.pitch + 1e-12)
    assert grid.origin[1] == pytest.approx(lo[1] - grid.pitch, abs=1e-14)
    centre = (grid.origin + top) / 2
    assert np.allclose(centre[[0, 2]], ((lo + hi) / 2)[[0, 2]], atol=1e-12)
    # one empty voxel of margin on every side
    labels = grid.labels
    for face in (labels[0], labels[-1], labels[:, 0], labels[:, -1], labels[:, :, 0], labels[:, :, -1]):
        assert not face.any(), "the margin must stay empty"
    assert labels.dtype == np.uint8 and not labels.flags.writeable


def test_device_argument_and_numpy_int():
    import warp as wp

    tet = Mesh([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 1.0]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    a = voxelize(tet, np.int64(20), device=wp.get_device("cpu"))
    b = voxelize(tet, 20, device="cpu")
    assert np.array_equal(a.labels, b.labels)
    assert isinstance(a.labels, np.ndarray)


# --------------------------------------------------------------------------
# errors and the input


TET = Mesh([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 1.0]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


@pytest.mark.parametrize("bad", [15, 1025, 0, -150, 150.0, True, "150", None, np.float64(150)])
def test_bad_resolution(bad):
    with pytest.raises(InputError, match="resolution") as info:
        voxelize(TET, bad)
    assert repr(bad) in str(info.value) or str(bad) in str(info.value)


def test_bad_mesh():
    with pytest.raises(InputError, match="no faces"):
        voxelize(Mesh(np.zeros((0, 3)), np.zeros((0, 3), int)), 32)
    with pytest.raises(InputError, match="no faces"):
        voxelize(Mesh([[0, 0, 0], [0, 1, 0]], np.zeros((0, 3), int)), 32)
    with pytest.raises(InputError, match="zero height"):
        voxelize(Mesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 1, 2]]), 32)
    with pytest.raises(InputError, match="Mesh"):
        voxelize(trimesh.creation.box(), 32)


def test_memory_limit_is_checked_before_allocating():
    # 1 high, 1000 wide and deep: 16002 x 18 x 16002 voxels at R=16
    flat = Mesh([[0, 0, 0], [1000, 0, 0], [0, 1, 1000]], [[0, 1, 2]])
    shape = grid_for(flat, 16).shape
    need = estimate_bytes(shape, 1)
    assert need > MAX_BYTES
    with pytest.raises(InputError, match=r"needs about [\d.]+ GiB") as info:
        voxelize(flat, 16)
    assert f"{need / 2**30:.2f} GiB" in str(info.value)


def test_memory_limit_is_a_module_constant(monkeypatch):
    monkeypatch.setattr(voxelize_module, "MAX_BYTES", 1000)
    with pytest.raises(InputError, match="limit"):
        voxelize(TET, 16)


def test_input_not_modified():
    rng = np.random.default_rng(3)
    verts = rng.normal(size=(50, 3))
    faces = rng.integers(0, 50, size=(60, 3))
    verts_before, faces_before = verts.copy(), faces.copy()
    mesh = Mesh(verts, faces)
    v, f = mesh.vertices.copy(), mesh.faces.copy()
    voxelize(mesh, 24)
    assert np.array_equal(mesh.vertices, v) and np.array_equal(mesh.faces, f)
    assert np.array_equal(verts, verts_before) and np.array_equal(faces, faces_before)


def test_docstring_examples():
    voxelize(TET, 16)  # Warp prints when it initialises and loads kernels: not in the examples
    result = doctest.testmod(voxelize_module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 2 and result.failed == 0


# --------------------------------------------------------------------------
# a bundled body at R = 150


def inside_by_parity(vertices, faces, grid: VoxelGrid):
    """(X, Y, Z) bool voxel centres inside the closed mesh, by the parity of
    the crossings of a ray cast down (-Y) from each centre, and (X, Z) bool
    columns where the count of crossings was odd (a ray grazing an edge), which
    are unreliable."""
    X, Y, Z = grid.shape
    p, o = grid.pitch, grid.origin
    tri = np.asarray(vertices)[np.asarray(faces)]  # (m, 3, 3)
    # columns (ix, iz) whose centre lies in each triangle's XZ bounding box
    lo = np.ceil((tri.min(axis=1) - o) / p - 0.5).astype(int)
    hi = np.floor((tri.max(axis=1) - o) / p - 0.5).astype(int)
    wx = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    wz = np.maximum(hi[:, 2] - lo[:, 2] + 1, 0)
    n = wx * wz
    t = np.repeat(np.arange(len(tri)), n)
    local = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    ix = lo[t, 0] + local % wx[t]
    iz = lo[t, 2] + local // wx[t]
    px = o[0] + (ix + 0.5) * p
    pz = o[2] + (iz + 0.5) * p
    a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]

    def side(u, v):  # 2D cross (v - u) x (point - u) in the XZ plane
        return (v[:, 0] - u[:, 0]) * (pz - u[:, 2]) - (v[:, 2] - u[:, 2]) * (px - u[:, 0])

    s0, s1, s2 = side(a, b), side(b, c), side(c, a)
    hit = ((s0 > 0) & (s1 > 0) & (s2 > 0)) | ((s0 < 0) & (s1 < 0) & (s2 < 0))
    area = s0 + s1 + s2
    with np.errstate(invalid="ignore", divide="ignore"):
        y = (s1 * a[:, 1] + s2 * b[:, 1] + s0 * c[:, 1]) / area
    ix, iz, y = ix[hit], iz[hit], y[hit]
    # each crossing at height y counts for the centres above it
    first_above = np.clip(np.floor((y - o[1]) / p - 0.5).astype(int) + 1, 0, Y)
    below = np.zeros((X, Y + 1, Z), np.int32)
    np.add.at(below, (ix, first_above, iz), 1)
    crossings_below = np.cumsum(below, axis=1)[:, :Y]
    odd_columns = crossings_below[:, -1] % 2 == 1  # the top centre is above every crossing
    return crossings_below % 2 == 1, odd_columns


@pytest.fixture(scope="module")
def body():
    tm = trimesh.load(data_path("dev00_male_avg_T.ply"), process=False)
    mesh = Mesh(np.asarray(tm.vertices), np.asarray(tm.faces))
    grid = voxelize(mesh, 150)
    inside, odd = inside_by_parity(mesh.vertices, mesh.faces, grid)
    return tm, mesh, grid, inside, odd


def test_body_grid(body):
    _, mesh, grid, _, odd = body
    assert grid.shape[1] == 152 and grid.pitch == pytest.approx(mesh.height / 150)
    assert odd.sum() <= 0.001 * odd.size, f"{odd.sum()} of {odd.size} parity columns are unreliable"


def test_body_inside_centres_are_not_empty(body):
    _, _, grid, inside, odd = body
    ok = ~odd[:, None, :]
    bad = np.argwhere(inside & ok & ~grid.solid)
    assert len(bad) == 0, f"{len(bad)} voxels centred inside the mesh are empty, e.g. {bad[:5].tolist()}"
    assert (inside & ok).sum() > 30000


def test_body_filled_centres_are_inside(body):
    _, _, grid, inside, odd = body
    filled = grid.filled & ~odd[:, None, :]
    frac = (filled & inside).sum() / filled.sum()
    assert frac >= 0.99, f"only {frac:.4f} of {filled.sum()} filled voxels have their centre inside the mesh"


def test_body_surface_samples_lie_in_surface_voxels(body):
    tm, _, grid, _, _ = body
    points, _ = trimesh.sample.sample_surface(tm, 20000, seed=7)
    idx = np.floor((points - grid.origin) / grid.pitch).astype(int)
    labels = grid.labels[tuple(idx.T)]
    bad = np.flatnonzero(labels != VoxelGrid.SURFACE)
    assert len(bad) == 0, f"{len(bad)} surface samples fall in non-surface voxels, e.g. {points[bad[:3]].tolist()}"


def closest_points_on_triangles(p, a, b, c):
    """(n, 3): the point of triangle (a[i], b[i], c[i]) closest to p[i]
    (Ericson, Real-Time Collision Detection, 5.1.5), for non-degenerate
    triangles."""

    def dot(u, v):
        return np.einsum("ij,ij->i", u, v)

    ab, ac, ap, bp, cp = b - a, c - a, p - a, p - b, p - c
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(invalid="ignore", divide="ignore"):
        on_ab = a + (d1 / (d1 - d3))[:, None] * ab
        on_ac = a + (d2 / (d2 - d6))[:, None] * ac
        on_bc = b + ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[:, None] * (c - b)
        denom = va + vb + vc
        face = a + (vb / denom)[:, None] * ab + (vc / denom)[:, None] * ac
    # regions in Ericson's order: the first that applies wins
    conditions = [
        (d1 <= 0) & (d2 <= 0),
        (d3 >= 0) & (d4 <= d3),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0),
        (d6 >= 0) & (d5 <= d6),
        (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
    ]
    out = face
    for cond, point in reversed(list(zip(conditions, [a, b, on_ab, c, on_ac, on_bc]))):
        out = np.where(cond[:, None], point, out)
    return out


def test_body_surface_voxels_are_near_the_surface(body):
    _, mesh, grid, _, _ = body
    tri = mesh.vertices[mesh.faces]
    centroids = tri.mean(axis=1)
    half_diag = np.sqrt(3) / 2 * grid.pitch
    centres = grid.centers(np.argwhere(grid.surface))
    # a triangle within half a diagonal of a centre has its centroid within
    # half a diagonal plus its own reach (centroid to farthest corner)
    reach = np.linalg.norm(tri - centroids[:, None], axis=2).max(axis=1)
    near = cKDTree(centres).query_ball_point(centroids, half_diag + reach)
    counts = np.array([len(n) for n in near])
    t = np.repeat(np.arange(len(tri)), counts)
    owner = np.concatenate(near).astype(int)
    assert np.array_equal(np.unique(owner), np.arange(len(centres))), "a surface voxel has no triangle near it"
    closest = closest_points_on_triangles(centres[owner], tri[t, 0], tri[t, 1], tri[t, 2])
    dist = np.full(len(centres), np.inf)
    np.minimum.at(dist, owner, np.linalg.norm(closest - centres[owner], axis=1))
    limit = half_diag * (1 + 2 * SURFACE_TOL) + 1e-12
    worst = int(np.argmax(dist))
    assert dist[worst] <= limit, (
        f"surface voxel centred at {centres[worst].tolist()} is {dist[worst] / grid.pitch:.6f} voxels from "
        f"the surface, more than half a diagonal ({limit / grid.pitch:.6f})"
    )


# --- magnitudes float64 can and cannot voxelize (issue 10) --------------------------------


def exact_box(lo, hi) -> Mesh:
    """A closed box whose corners are exactly ``lo`` and ``hi`` at any magnitude
    (box_mesh snaps with absolute tolerances, which fail far from unit size)."""
    unit = trimesh.creation.box(extents=[1, 1, 1])
    corner = np.asarray(unit.vertices) > 0
    return Mesh(np.where(corner, np.asarray(hi, float), np.asarray(lo, float)), unit.faces)


@pytest.mark.parametrize("size", [1e-99, 1e-3, 1.0, 1e4, 1e99])
def test_any_unit_within_the_range_gives_the_same_grid(size):
    ref = voxelize(exact_box([0, 0, 0], [0.3, 1.0, 0.2]), 40)
    grid = voxelize(exact_box([0, 0, 0], [0.3 * size, size, 0.2 * size]), 40)
    assert np.array_equal(grid.labels, ref.labels)
    assert np.isclose(grid.pitch, ref.pitch * size, rtol=1e-12)


@pytest.mark.parametrize("size, offset, message", [
    (1e-101, 0.0, "outside 1e-100..1e"), (1e101, 0.0, "outside 1e-100..1e"), (1.0, 2e9, "from the origin"),
])
def test_numbers_float64_cannot_voxelize_are_refused(size, offset, message):
    mesh = exact_box([offset, offset, offset], [offset + 0.3 * size, offset + size, offset + 0.2 * size])
    with pytest.raises(InputError, match=message):
        grid_for(mesh, 40)


def test_shells_are_counted_far_from_the_origin():
    from autorig_warp.voxelize import mesh_shells

    near = exact_box([0, 0, 0], [1, 1, 1])
    far = exact_box([1e8, 1e8, 1e8], [1e8 + 1, 1e8 + 1, 1e8 + 1])
    assert mesh_shells(near)[:2] == mesh_shells(far)[:2] == (1, 0)


def _shells_welding(mesh):
    """mesh_shells by its general path (vertices welded first), for comparison."""
    mod = importlib.import_module("autorig_warp.shells")
    real = mod._closed_and_connected
    mod._closed_and_connected = lambda faces, n: False
    try:
        return mod._count_shells(mesh)  # not the kept answer of the last mesh
    finally:
        mod._closed_and_connected = real


def test_shells_answer_kept_for_the_same_mesh_only():
    from autorig_warp.voxelize import mesh_shells

    box = exact_box([0, 0, 0], [1, 2, 1])
    first = mesh_shells(box)
    assert mesh_shells(box) is first and not first[2].flags.writeable
    other = Mesh(np.vstack([box.vertices, box.vertices + 5]), np.vstack([box.faces, box.faces + len(box.vertices)]))
    assert mesh_shells(other)[0] == 2 and mesh_shells(box)[0] == 1
    shells = importlib.import_module("autorig_warp.shells")
    del box, first
    import gc

    gc.collect()
    assert shells._LAST == (None, None), "the answer outlived its mesh"


def _same_shells(a, b):
    return a[:2] == b[:2] and np.array_equal(a[2], b[2]) and a[2].dtype == b[2].dtype and np.array_equal(a[3], b[3])


def test_shells_without_welding_where_that_cannot_change_them():
    from autorig_warp.shells import _closed_and_connected
    from autorig_warp.voxelize import mesh_shells

    box = exact_box([0, 0, 0], [1, 2, 1])
    two = Mesh(np.vstack([box.vertices, box.vertices + 5]), np.vstack([box.faces, box.faces + len(box.vertices)]))
    # every triangle its own corners: closed only once welded
    soup = Mesh(box.vertices[box.faces].reshape(-1, 3), np.arange(3 * len(box.faces)).reshape(-1, 3))
    open_box = Mesh(box.vertices, box.faces[:-1])
    # a fin: one edge of the box used by three triangles
    fin = Mesh(np.vstack([box.vertices, [[3.0, 3.0, 3.0]]]), np.vstack([box.faces, [box.faces[0][:2].tolist() + [8]]]))
    expect = {"box": True, "two": False, "soup": False, "open": False, "fin": False}
    for name, mesh in (("box", box), ("two", two), ("soup", soup), ("open", open_box), ("fin", fin)):
        assert _closed_and_connected(mesh.faces, len(mesh.vertices)) == expect[name], name
        assert _same_shells(mesh_shells(mesh), _shells_welding(mesh)), name
    assert mesh_shells(box)[:2] == (1, 0) and mesh_shells(two)[:2] == (2, 0) and mesh_shells(soup)[:2] == (1, 0)
    assert mesh_shells(open_box)[1] > 0


def test_shells_of_bundled_meshes_as_when_welded():
    from autorig_warp.io.mesh import load_mesh
    from autorig_warp.voxelize import mesh_shells

    real = data_path().parent / "real"  # the shipped artist models
    for path in (data_path("dev00_male_avg_T.ply"), *sorted(real.glob("*.ply"))):
        mesh = load_mesh(path)
        assert _same_shells(mesh_shells(mesh), _shells_welding(mesh)), path.name


def _fill_by_labelling(labels):
    """fill_interior's definition, by scipy's labelling of every empty voxel."""
    from scipy import ndimage

    components, _ = ndimage.label(labels == 0, structure=ndimage.generate_binary_structure(3, 1))
    inside = (components != components[0, 0, 0]) & (components != 0)
    out = labels.copy()
    out[inside] = VoxelGrid.FILLED
    return out


def test_fill_searches_hidden_voxels_only_and_fills_the_same():
    from autorig_warp.voxelize import fill_interior

    rng = np.random.default_rng(11)
    for trial in range(400):
        shape = tuple(int(n) for n in rng.integers(1, 12, 3))
        labels = (rng.random(shape) < rng.random() * 0.8).astype(np.uint8)
        if trial % 4:  # an empty boundary layer (the margin): the kernels' case; else scipy's
            labels[[0, -1]] = 0
            labels[:, [0, -1]] = 0
            labels[:, :, [0, -1]] = 0
        assert np.array_equal(fill_interior(labels.copy()), _fill_by_labelling(labels)), (trial, shape)


def test_fill_of_a_body_surface_as_by_labelling(body):
    from autorig_warp.voxelize import fill_interior

    surface = (body[2].labels == VoxelGrid.SURFACE).astype(np.uint8)
    assert np.array_equal(fill_interior(surface.copy()), _fill_by_labelling(surface))


@pytest.mark.parametrize("res", [40, 150])
def test_one_thread_per_triangle_marks_what_the_work_items_mark(res, monkeypatch):
    # the CPU marks each triangle's columns in one thread (mark_surface_serial);
    # the work-item launches (a GPU's path) must give the same grid
    from autorig_warp.io.mesh import load_mesh

    mod = importlib.import_module("autorig_warp.voxelize")
    real = data_path().parent / "real"
    meshes = [load_mesh(data_path("dev08_male_avg_A.ply"))] + [load_mesh(p) for p in sorted(real.glob("*.ply"))]
    serial = [mod.voxelize(m, res).labels for m in meshes]
    monkeypatch.setattr(mod, "_per_triangle", lambda device: False)
    for m, grid in zip(meshes, serial):
        assert np.array_equal(mod.voxelize(m, res).labels, grid), m.name


def test_corners_column_by_column_as_across_rows():
    from autorig_warp.voxelize import corners_of

    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 1000):
        pts = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-5, 5, size=3)
        mask = rng.random(n) < 0.6
        mask[0] = True
        for m in (None, mask, np.ones(n, bool)):
            rows = pts if m is None else pts[m]
            lo, hi = corners_of(pts, m)
            assert np.array_equal(lo, rows.min(axis=0)) and np.array_equal(hi, rows.max(axis=0))


def test_closed_and_connected_as_scipy_says():
    # the union-find kernel against scipy's connected components, on random
    # face sets (doubled ones use every edge an even number of times)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from autorig_warp.shells import _closed_and_connected

    rng = np.random.default_rng(5)
    for trial in range(200):
        n = int(rng.integers(3, 30))
        faces = rng.integers(0, n, (int(rng.integers(1, 40)), 3))
        if trial % 2:
            faces = np.vstack([faces, faces[:, ::-1]])
        turned = faces[:, [1, 2, 0]]
        a, b = np.minimum(faces, turned).ravel(), np.maximum(faces, turned).ravel()
        keys = np.sort(a[a != b] * n + b[a != b])
        starts = np.flatnonzero(np.concatenate([[True], keys[1:] != keys[:-1], [True]]))
        even = len(keys) > 0 and not (np.diff(starts) % 2).any()
        _, comp = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
        expect = even and bool((comp[faces[:, 0]] == comp[faces[0, 0]]).all())
        assert _closed_and_connected(faces, n) == expect, trial
