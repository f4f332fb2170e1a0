"""Tests of skin binding (autorig_warp.bind, autorig_warp.skin, kernels/skin.py).

Order: the geodesic kernels against scipy's Dijkstra on the same voxel graph,
then bind on tiny shapes (a two-bone bar, a U whose legs do not see each
other, several parts, a prop), the bad inputs, save/load, and last a bundled
body with its ground-truth rig. Tolerances are in voxels or in fractions of
the shape's height.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

import autorig_warp as ar
from autorig_warp.bind import bind
from autorig_warp.data import data_path
from autorig_warp.errors import InputError
from autorig_warp.io.skin import load_skin, save_skin
from autorig_warp.kernels.skin import SLOTS, SPAN_ANGLE, SPAN_FLOOR
from autorig_warp.pose import axis_angle, deform
from autorig_warp.skin.geodesic import BAND, SEED_RADIUS, solid_distances
from autorig_warp.types import Mesh, Pose, Rig, Skin, VoxelGrid
from autorig_warp.voxelize import voxelize

TOL = 1e-4  # voxels: float32 distances of up to ~40 voxels


# --------------------------------------------------------------------------
# geodesic distance on the voxel graph


def _dijkstra_reference(labels, seg_a, seg_b):
    """Per-segment distances on the 26-connected graph of non-empty voxels,
    from the voxels within SEED_RADIUS of each segment (starting at their
    Euclidean distance), by scipy's Dijkstra. Grid coordinates, pitch 1."""
    coords = np.argwhere(labels > 0)
    n = len(coords)
    index = np.full(labels.shape, -1)
    index[tuple(coords.T)] = np.arange(n)
    rows, cols, w = [], [], []
    for off in np.ndindex(3, 3, 3):
        off = np.array(off) - 1
        if not off.any():
            continue
        j = index[tuple((coords + off).T)]
        ok = j >= 0
        rows.append(np.flatnonzero(ok))
        cols.append(j[ok])
        w.append(np.full(ok.sum(), np.sqrt((off != 0).sum())))
    centre = coords + 0.5
    out = np.full((len(seg_a), n), np.inf)
    for s, (a, b) in enumerate(zip(seg_a, seg_b)):
        ab = b - a
        t = np.clip((centre - a) @ ab / (ab @ ab), 0, 1)
        d0 = np.linalg.norm(centre - (a + t[:, None] * ab), axis=1)
        seed = np.flatnonzero(d0 <= SEED_RADIUS)
        # a super-source at index n, joined to each seed by its distance
        r = np.concatenate(rows + [np.full(len(seed), n)])
        c = np.concatenate(cols + [seed])
        ww = np.concatenate(w + [d0[seed] + 1e-12])
        graph = coo_matrix((ww, (r, c)), shape=(n + 1, n + 1)).tocsr()
        out[s] = dijkstra(graph, indices=n)[:n]
    return coords, out.T


def _ell_grid():
    labels = np.zeros((24, 20, 12), np.uint8)
    labels[2:22, 2:6, 2:10] = VoxelGrid.FILLED
    labels[2:6, 2:18, 2:10] = VoxelGrid.FILLED
    labels[16:22, 6:18, 3:9] = VoxelGrid.SURFACE
    return labels


# segment ends off the lattice's symmetric points, so that no voxel centre
# lies at exactly SEED_RADIUS (float32 and float64 would disagree on it)
SEG_A = np.array([[3.51, 3.13, 6.17], [10.03, 4.17, 6.19], [4.12, 15.07, 6.11], [19.13, 15.19, 6.03]])
SEG_B = np.array([[10.03, 4.17, 6.19], [20.09, 4.21, 6.13], [4.19, 6.13, 6.09], [19.07, 10.11, 6.21]])


@pytest.mark.parametrize("band", [BAND, 4.0])
def test_geodesic_matches_dijkstra(band):
    labels = _ell_grid()
    grid = VoxelGrid(labels, np.zeros(3), 1.0)
    sol = solid_distances(grid, SEG_A, SEG_B, np.arange(4), band=band)
    coords, ref = _dijkstra_reference(labels, SEG_A, SEG_B)
    assert np.array_equal(sol.coords, coords)
    ours = np.full(ref.shape, np.inf)
    for k in range(SLOTS):
        ok = sol.bone[:, k] >= 0
        ours[np.flatnonzero(ok), sol.bone[ok, k]] = sol.dist[ok, k]
    # the nearest bone and its distance are exact
    assert np.array_equal(np.argmin(ours, axis=1), np.argmin(ref, axis=1))
    err = np.abs(ours.min(axis=1) - ref.min(axis=1)).max()
    assert err < TOL, f"nearest-bone distance differs from Dijkstra by {err} voxels (tolerance {TOL})"
    # every entry kept is a real path (>= the shortest); with 4 bones <= SLOTS
    # every bone within the band is kept, and exact well inside it (near the
    # band's edge a path may run through voxels that did not carry the bone)
    kept = np.isfinite(ours)
    assert np.all(ours[kept] >= ref[kept] - TOL)
    assert np.all(kept[ref <= band * ref.min(axis=1, keepdims=True)]), "a bone within the band was dropped"
    in_band = ref <= max(band - 1, 0.75 * band) * ref.min(axis=1, keepdims=True)
    assert in_band.sum() > len(ref), "some second bones expected in the band"
    err = np.abs(ours[in_band] - ref[in_band]).max()
    assert err < TOL, f"in-band distances differ from Dijkstra by {err} voxels (tolerance {TOL})"
    assert sol.passes < 50


def test_jacobi_sweeps_agree_with_gauss_seidel():
    """The two-buffer relaxation (what a GPU runs) reaches the same lists as
    the CPU's in-place sweeps, in more passes."""
    grid = VoxelGrid(_ell_grid(), np.zeros(3), 1.0)
    gs = solid_distances(grid, SEG_A, SEG_B, np.arange(4), sweep="gauss-seidel")
    jac = solid_distances(grid, SEG_A, SEG_B, np.arange(4), sweep="jacobi")
    assert np.array_equal(gs.bone[:, 0], jac.bone[:, 0])
    assert np.abs(gs.dist[:, 0] - jac.dist[:, 0]).max() < TOL
    assert jac.passes >= gs.passes
    with pytest.raises(InputError, match="sweep must be"):
        solid_distances(grid, SEG_A, SEG_B, np.arange(4), sweep="red-black")


def test_geodesic_goes_around_a_gap():
    """A U: a bone in one leg reaches the other leg's foot around the bend,
    not across the gap."""
    labels = np.zeros((16, 22, 6), np.uint8)
    labels[2:6, 2:20, 2:4] = VoxelGrid.FILLED  # left leg
    labels[8:12, 2:20, 2:4] = VoxelGrid.FILLED  # right leg, 2 empty voxels apart
    labels[2:12, 16:20, 2:4] = VoxelGrid.FILLED  # the bend
    grid = VoxelGrid(labels, np.zeros(3), 1.0)
    sol = solid_distances(grid, np.array([[4.03, 3.07, 3.01]]), np.array([[4.01, 10.03, 3.02]]), np.array([0]))
    foot = sol.index_map[9, 2, 3]
    # Euclidean ~5 voxels; around the bend at least 2 x (16 - 10) + 5
    assert sol.dist[foot, 0] > 15


def _forked():
    """The slab and a root with three children (up, left, right): the root
    has three segments, the children a parent."""
    mesh, _ = _slab_three_bones()
    rig = Rig(names=("root", "up", "left", "right"), parents=[-1, 0, 0, 0],
              positions=[[0, 0.5, 0], [0, 0.8, 0], [-0.2, 0.35, 0], [0.2, 0.35, 0]],
              end_sites=[[np.nan] * 3, [0, 0.95, 0], [-0.25, 0.05, 0], [0.25, 0.05, 0]])
    return mesh, rig


@pytest.mark.parametrize("shape", ["bar", "forked"])
def test_joint_excess_kernel_matches_numpy(shape):
    """The penalty the vertex kernel adds is joint_excess (the numpy reference)
    times the factor, on single-segment bones and on a root with three."""
    from autorig_warp.skin.bones import bone_segments, joint_excess, segment_flags
    from autorig_warp.skin.geodesic import vertex_distances

    mesh, rig = _bar() if shape == "bar" else _forked()
    grid = voxelize(mesh, 40)
    weighted = np.ones(len(rig), bool)
    a, b, o = bone_segments(rig, weighted, grid)
    sol = solid_distances(grid, a, b, o)
    plain, bone0, _ = vertex_distances(mesh.vertices, grid, sol)
    flags = segment_flags(rig, weighted, b, o)
    penal, bone1, _ = vertex_distances(mesh.vertices, grid, sol, penalty=2.0, segments=(a, b, o, *flags))
    excess = joint_excess(mesh.vertices, bone0, a, b, o, rig, weighted) / grid.pitch  # in voxels, as the kernel
    want = plain + 2.0 * excess * grid.pitch
    for v in range(len(mesh.vertices)):
        got = dict(zip(bone1[v], penal[v]))
        for k in range(SLOTS):
            if bone0[v, k] >= 0:
                assert abs(got[bone0[v, k]] - want[v, k]) < TOL * grid.pitch * 10, f"vertex {v}, bone {bone0[v, k]}"
    assert np.all(np.diff(np.where(np.isfinite(penal), penal, 1e30), axis=1) >= 0), "lists must stay sorted"
    assert excess.max() > 1, "the ends lie past the joints: some excess expected"
    if shape == "forked":  # below the root, past a leg segment's end: the root is penalised, though
        # the point is between the ends of the root's segment up (the least over the segments would be 0)
        below = (mesh.vertices[:, 1] < 0.25) & (bone0 == 0).any(axis=1)
        assert below.any() and excess[below][bone0[below] == 0].max() > 1


def _view_reference(points, normals, bones, seg_a, seg_b, seg_bone, child_end, facing=1.0, span=0.0):
    """Per (vertex, bone) entry, on the bone's segment nearest the vertex:
    (1 + facing (1 - c) / 2) (SPAN_ANGLE / clip(phi, SPAN_FLOOR, SPAN_ANGLE)) ** span, c the cosine
    between the inward normal and the direction to the segment's nearest
    point, phi the angle the segment spans (pi for a leaf's segment)."""
    ab = seg_b - seg_a
    out = np.ones(bones.shape)
    for v, p in enumerate(points):
        for k, j in enumerate(bones[v]):
            if j < 0:
                continue
            best, cos, phi = np.inf, 1.0, np.pi
            for s in np.flatnonzero(seg_bone == j):
                t = np.clip((p - seg_a[s]) @ ab[s] / (ab[s] @ ab[s]), 0, 1) if ab[s] @ ab[s] > 0 else 0.0
                to = seg_a[s] + t * ab[s] - p
                d = np.linalg.norm(to)
                if d < best:
                    best = d
                    n = np.linalg.norm(normals[v])
                    cos = -(to @ normals[v]) / (d * n) if d > 0 and n > 0 else 1.0
                    ea, eb = seg_a[s] - p, seg_b[s] - p
                    phi = np.arctan2(np.linalg.norm(np.cross(ea, eb)), ea @ eb) if child_end[s] and d > 0 else np.pi
            out[v, k] = (1 + facing * (1 - cos) / 2) * (SPAN_ANGLE / np.clip(phi, SPAN_FLOOR, SPAN_ANGLE)) ** span
    return out


def test_facing_kernel_matches_numpy():
    """The facing factor of the vertex kernel (bone glow's normal term) against
    a numpy reference, with random normals (some zero: no preference)."""
    from autorig_warp.skin.bones import bone_segments, segment_flags
    from autorig_warp.skin.geodesic import vertex_distances

    mesh, rig = _bar()
    grid = voxelize(mesh, 40)
    weighted = np.ones(len(rig), bool)
    a, b, o = bone_segments(rig, weighted, grid)
    sol = solid_distances(grid, a, b, o)
    plain, bone0, _ = vertex_distances(mesh.vertices, grid, sol)
    normals = np.random.default_rng(0).normal(size=mesh.vertices.shape)
    normals[::7] = 0.0
    segs = (a, b, o, *segment_flags(rig, weighted, b, o))
    faced, bone1, _ = vertex_distances(mesh.vertices, grid, sol, segments=segs, normals=normals, facing=1.0)
    want = plain * _view_reference(mesh.vertices, normals, bone0, a, b, o, segs[3])
    for v in range(len(mesh.vertices)):
        got = dict(zip(bone1[v], faced[v]))
        for k in range(SLOTS):
            if bone0[v, k] >= 0:
                assert abs(got[bone0[v, k]] - want[v, k]) < 1e-4 * grid.pitch * 10, f"vertex {v}, bone {bone0[v, k]}"
    assert np.all(np.diff(np.where(np.isfinite(faced), faced, 1e30), axis=1) >= 0), "lists must stay sorted"
    assert np.any(want > plain * 1.2), "random normals: some bone off the inward normal expected"
    same, _, _ = vertex_distances(mesh.vertices, grid, sol, segments=segs, normals=normals, facing=0.0)
    assert np.array_equal(same, plain), "facing 0 must change nothing"
    with pytest.raises(InputError, match="normals"):
        vertex_distances(mesh.vertices, grid, sol, segments=segs, facing=1.0)


def _slab_three_bones():
    """A slab 1 tall, 0.6 wide: a short bone (0.04) between two long ones."""
    v, f = _box([-0.3, 0, -0.1], [0.3, 1, 0.1], 0.05)
    rig = Rig(names=("lower", "mid", "upper"), parents=[-1, 0, 1],
              positions=[[0, 0.05, 0], [0, 0.48, 0], [0, 0.52, 0]], end_sites=[[np.nan] * 3, [np.nan] * 3, [0, 0.95, 0]])
    return Mesh(v, f, name="slab"), rig


def test_span_kernel_matches_numpy():
    """The span factor of the vertex kernel (with facing) against the numpy reference."""
    from autorig_warp.skin.bones import bone_segments, segment_flags
    from autorig_warp.skin.geodesic import vertex_distances
    from autorig_warp.skin.method import vertex_normals

    mesh, rig = _slab_three_bones()
    grid = voxelize(mesh, 40)
    weighted = np.ones(len(rig), bool)
    a, b, o = bone_segments(rig, weighted, grid)
    sol = solid_distances(grid, a, b, o)
    plain, bone0, _ = vertex_distances(mesh.vertices, grid, sol)
    segs = (a, b, o, *segment_flags(rig, weighted, b, o))
    normals = vertex_normals(mesh)
    got_d, got_b, _ = vertex_distances(mesh.vertices, grid, sol, segments=segs, normals=normals, facing=1.0, span=1.0)
    factor = _view_reference(mesh.vertices, normals, bone0, a, b, o, segs[3], facing=1.0, span=1.0)
    want = plain * factor
    for v in range(len(mesh.vertices)):
        got = dict(zip(got_b[v], got_d[v]))
        for k in range(SLOTS):
            if bone0[v, k] >= 0:
                assert abs(got[bone0[v, k]] - want[v, k]) < 1e-4 * grid.pitch * 10, f"vertex {v}, bone {bone0[v, k]}"
    assert factor[bone0 == 1].max() > 2, "the short bone seen from the slab's sides: a large factor expected"
    assert np.allclose(factor[bone0 == 2], _view_reference(mesh.vertices, normals, bone0, a, b, o, segs[3])[bone0 == 2]), \
        "the leaf bone's span is ours, not the rig's: no span factor"


def test_short_bone_owns_less_of_a_thick_side():
    """At the level of a short bone between two long ones, the slab's sides
    (three times as far from the bones as the short bone is long) go less to
    the short bone with the span factor than without."""
    mesh, rig = _slab_three_bones()
    side = (np.abs(np.abs(mesh.vertices[:, 0]) - 0.3) < 1e-9) & (np.abs(mesh.vertices[:, 1] - 0.5) < 0.05)
    assert side.sum() >= 4
    mid = [bind(mesh, rig, resolution=40, span=s).dense()[side, 1].mean() for s in (0.0, 1.0)]
    assert mid[1] < 0.7 * mid[0], f"short bone's weight on the sides: {mid[0]:.3f} without, {mid[1]:.3f} with the span factor"


def test_vertex_normals_point_outward():
    from autorig_warp.skin.method import vertex_normals

    mesh, _ = _bar()
    n = vertex_normals(mesh)
    centre = mesh.vertices.mean(axis=0)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.all(np.einsum("vi,vi->v", n, mesh.vertices - centre) > 0), "a box's vertex normals point away from it"
    lone = Mesh(np.vstack([mesh.vertices, [[5.0, 5.0, 5.0]]]), mesh.faces)
    assert np.all(vertex_normals(lone)[-1] == 0), "a vertex of no face has no normal"
    inside_out = Mesh(mesh.vertices, mesh.faces[:, ::-1])
    assert np.allclose(vertex_normals(inside_out), n), "an inside-out mesh's normals are turned outward"


# --------------------------------------------------------------------------
# bind on tiny shapes


def _box(lo, hi, size):
    box = trimesh.creation.box(bounds=[lo, hi])
    v, f = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=size)
    return v, f


def _bar():
    """A vertical bar 1 tall, 0.2 wide, and a rig of two bones along it."""
    v, f = _box([-0.1, 0, -0.1], [0.1, 1, 0.1], 0.05)
    rig = Rig(names=("lower", "upper"), parents=[-1, 0], positions=[[0, 0.05, 0], [0, 0.5, 0]],
              end_sites=[[np.nan] * 3, [0, 0.95, 0]])
    return Mesh(v, f, name="bar"), rig


def _check_skin(skin: Skin, mesh: Mesh, k: int):
    assert skin.index.shape == skin.weight.shape == (len(mesh.vertices), k)
    assert np.all(np.isfinite(skin.weight))
    assert np.allclose(skin.weight.sum(axis=1), 1, atol=1e-5), "rows must sum to 1"
    assert np.all(skin.weight[:, 0] > 0), "a vertex is unweighted"
    assert np.all(np.diff(skin.weight, axis=1) <= 1e-7), "weights must be sorted, largest first"
    assert np.all(skin.index[skin.weight == 0] == 0), "unused slots must hold index 0"


@pytest.mark.parametrize("method", ["geodesic", "nearest"])
def test_two_bone_bar(method):
    mesh, rig = _bar()
    skin = bind(mesh, rig, method=method, resolution=40)
    _check_skin(skin, mesh, 4)
    y = mesh.vertices[:, 1]
    top = skin.index[:, 0]
    assert np.all(top[y < 0.3] == 0) and np.all(top[y > 0.7] == 1)
    if method == "geodesic":
        # blended about the joint (y = 0.5), single-bone far from it
        near = np.abs(y - 0.5) < 0.01
        assert near.sum() > 10 and np.all(skin.weight[near, 0] < 0.6)
        assert np.all(skin.weight[(y < 0.2) | (y > 0.8), 0] > 0.99)
    else:
        assert np.all(skin.weight[:, 0] == 1)


def test_bend_moves_only_the_upper_part():
    mesh, rig = _bar()
    skin = bind(mesh, rig, resolution=40)
    rot = np.stack([np.eye(3), axis_angle([0, 0, 1], np.pi / 2)])
    posed = deform(mesh.vertices, rig, skin, Pose(rot))
    moved = np.linalg.norm(posed - mesh.vertices, axis=1)
    assert moved[mesh.vertices[:, 1] < 0.3].max() < 1e-9
    # the top end turned about the joint at y = 0.5: (0, 1) -> (-0.5, 0.5)
    top = mesh.vertices[:, 1] > 0.99
    assert np.allclose(posed[top, 0], -0.5, atol=0.1 + 1e-9) and np.all(np.isfinite(posed))


def test_u_legs_stay_apart():
    """Two legs joined at the top, a bone in each: a leg's inner side follows
    its own bone (a Euclidean method would mix them across the gap)."""
    left, lf = _box([-0.3, 0, -0.05], [-0.05, 1, 0.05], 0.04)
    right, rf = _box([0.05, 0, -0.05], [0.3, 1, 0.05], 0.04)
    top, tf = _box([-0.3, 0.9, -0.05], [0.3, 1.2, 0.05], 0.04)
    mesh = Mesh(np.vstack([left, right, top]), np.vstack([lf, rf + len(left), tf + len(left) + len(right)]))
    rig = Rig(names=("top", "l", "r"), parents=[-1, 0, 0], positions=[[0, 1.05, 0], [-0.16, 0.9, 0], [0.16, 0.9, 0]],
              end_sites=[[np.nan] * 3, [-0.16, 0.02, 0], [0.16, 0.02, 0]])
    skin = bind(mesh, rig, resolution=60)
    _check_skin(skin, mesh, 4)
    dense = skin.dense()
    low = mesh.vertices[:, 1] < 0.6
    inner_left = low & (np.abs(mesh.vertices[:, 0] + 0.05) < 1e-6)
    assert inner_left.sum() > 10
    assert dense[inner_left, 2].max() < 0.01, "the right leg's bone reached the left leg across the gap"


def test_multi_part_and_prop():
    """Overlapping parts all get weights; a separate prop follows its nearest bone rigidly."""
    mesh, rig = _bar()
    sleeve, sf = _box([-0.12, 0.6, -0.12], [0.12, 0.8, 0.12], 0.05)  # intersects the bar
    prop, pf = _box([0.5, 0.85, -0.05], [0.6, 0.95, 0.05], 0.05)  # apart, nearer the upper bone
    n0, n1 = len(mesh.vertices), len(mesh.vertices) + len(sleeve)
    multi = Mesh(np.vstack([mesh.vertices, sleeve, prop]), np.vstack([mesh.faces, sf + n0, pf + n1]))
    skin = bind(multi, rig, resolution=40)
    _check_skin(skin, multi, 4)
    assert np.all(skin.index[n0:n1, 0] == 1)
    assert np.all(skin.index[n1:, 0] == 1) and np.all(skin.weight[n1:, 0] == 1), "the prop must be rigid"


def test_unused_vertex_and_zero_area_faces():
    mesh, rig = _bar()
    far = np.array([[3.0, 0.2, 0.0]])  # in no face
    v = np.vstack([mesh.vertices, far])
    degenerate = np.array([[0, 0, 0], [1, 1, 2]])  # zero-area faces
    skin = bind(Mesh(v, np.vstack([mesh.faces, degenerate])), rig, resolution=40)
    _check_skin(skin, Mesh(v, mesh.faces), 4)


def test_given_grid_that_misses_part_of_the_mesh():
    """Vertices outside a given grid take the weights of their part's nearest
    weighted vertex (documented fallback), never NaN."""
    mesh, rig = _bar()
    grid = voxelize(Mesh(*_box([-0.1, 0, -0.1], [0.1, 0.6, 0.1], 0.05)), 40)
    skin = bind(mesh, rig, grid=grid)
    _check_skin(skin, mesh, 4)
    assert np.all(skin.index[mesh.vertices[:, 1] > 0.9, 0] == 1)


def test_degenerate_bone():
    mesh, rig = _bar()
    same = Rig(names=("a", "b", "c"), parents=[-1, 0, 1], positions=[[0, 0.05, 0], [0, 0.5, 0], [0, 0.5, 0]])
    skin = bind(mesh, same, resolution=40)
    _check_skin(skin, mesh, 4)


def test_bad_input():
    mesh, rig = _bar()
    away = rig.replace(positions=rig.positions + [5.0, 0, 0], end_sites=rig.end_sites + [5.0, 0, 0])
    with pytest.raises(InputError, match="no bone of the rig"):
        bind(mesh, away, resolution=40)
    with pytest.raises(InputError, match="method must be one of"):
        bind(mesh, rig, method="heat")
    with pytest.raises(InputError, match="max_influences"):
        bind(mesh, rig, max_influences=0)
    with pytest.raises(InputError, match="unknown options"):
        bind(mesh, rig, falloff=2)
    with pytest.raises(InputError, match="branches must be"):
        bind(mesh, rig, branches="some")
    with pytest.raises(InputError, match="facing must be"):
        bind(mesh, rig, facing=-1.0)
    with pytest.raises(InputError, match="facing must be"):
        bind(mesh, rig, facing=float("nan"))
    with pytest.raises(InputError, match="span must be"):
        bind(mesh, rig, span=-0.5)
    with pytest.raises(InputError, match="joints must name"):
        bind(mesh, rig, joints=["nope"])
    with pytest.raises(InputError, match="no faces"):
        bind(Mesh(mesh.vertices, np.zeros((0, 3), int)), rig)


def test_only_chosen_joints_get_weight():
    mesh, rig = _bar()
    skin = bind(mesh, rig, joints=["upper"], resolution=40)
    assert np.all(skin.index[:, 0] == 1) and np.all(skin.weight[:, 0] == 1)


def test_save_load_round_trip(tmp_path):
    mesh, rig = _bar()
    skin = bind(mesh, rig, method="nearest")
    path = save_skin(skin, tmp_path / "skin.npz")
    back = load_skin(path)
    assert back.joints == skin.joints and back.method == "nearest"
    assert np.array_equal(back.index, skin.index) and np.array_equal(back.weight, skin.weight)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="cannot read"):
        load_skin(tmp_path / "bad.npz")
    with pytest.raises(InputError, match="no such file"):
        load_skin(tmp_path / "missing.npz")


# --------------------------------------------------------------------------
# a bundled body with its ground-truth rig


def test_bundled_body():
    mesh = ar.load_mesh(data_path("dev00_male_avg_T.ply"))
    rig = ar.load_rig(data_path("dev00_male_avg_T.json"))
    skin = bind(mesh, rig)
    _check_skin(skin, mesh, 4)
    top = np.array(rig.names)[skin.index[:, 0]]
    x, y = mesh.vertices[:, 0], mesh.vertices[:, 1]
    h = mesh.height
    # the left hand's tips (+X) on the left fingers, the top of the head on the head
    tips = x > x.max() - 0.01 * h
    assert all("LeftHand" in n for n in top[tips])
    assert all(n.endswith("Head") for n in top[y > y.max() - 0.05 * h])
    # a left elbow bend leaves the right side of the body in place
    rot = np.broadcast_to(np.eye(3), (len(rig), 3, 3)).copy()
    rot[rig.index("mixamorig:LeftForeArm")] = axis_angle([0, 1, 0], np.pi / 2)
    moved = np.linalg.norm(deform(mesh.vertices, rig, skin, Pose(rot)) - mesh.vertices, axis=1)
    assert moved[x < 0].max() < 1e-6 * h  # float32 weights sum to 1 within ~1e-7
    assert moved[tips].min() > 0.05 * h


# --------------------------------------------------------------------------
# figures


def test_figures_render():
    pytest.importorskip("pyvista")
    from autorig_warp.viz import to_png
    from autorig_warp.viz.skin import plot_dominant, plot_poses, plot_weights

    mesh, rig = _bar()
    skin = bind(mesh, rig, resolution=40)
    for p in (plot_weights(mesh, skin, ["lower", "upper"]), plot_dominant(mesh, skin), plot_poses(mesh, rig, skin)):
        png = to_png(p)
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
    with pytest.raises(InputError, match="joints must name"):
        plot_weights(mesh, skin, ["nope"])
    with pytest.raises(InputError, match="vertices"):
        plot_dominant(Mesh(mesh.vertices[:-1], mesh.faces[:1]), skin)
