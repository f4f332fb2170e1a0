"""§3 thinning: point tests against a reference, edge cases, topology
invariants on random shapes, and the skeleton of bundled bodies."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import ndimage

from autorig_warp import InputError
from autorig_warp.thin import point_tests, thin, thin_mask
from autorig_warp.types import SkeletonVoxels, VoxelGrid

from topology import (
    cavities,
    components,
    euler_number,
    has_2x2x2_block,
    is_simple_reference,
    neighbourhoods,
    simple_reference_batch,
)


def grid_of(mask, label=2):
    labels = np.where(np.asarray(mask, bool), label, 0).astype(np.uint8)
    return VoxelGrid(labels, origin=np.array([1.0, 2.0, 3.0]), pitch=0.5)


# --- the reference measures themselves --------------------------------------


def test_reference_euler_numbers():
    one = np.zeros((3, 3, 3), bool)
    one[1, 1, 1] = True
    ring = np.zeros((5, 5, 3), bool)
    ring[1:4, 1:4, 1] = True
    ring[2, 2, 1] = False
    shell = np.zeros((5, 5, 5), bool)
    shell[1:4, 1:4, 1:4] = True
    shell[2, 2, 2] = False
    assert (euler_number(one), euler_number(ring), euler_number(shell)) == (1, 0, 2)
    assert cavities(shell) == 1 and cavities(ring) == 0


# --- the point tests ---------------------------------------------------------


def test_simple_point_known_cases():
    cubes = np.zeros((4, 3, 3, 3), bool)
    cubes[:, 1, 1, 1] = True
    cubes[1, 1, 1, 0] = True  # one neighbour: simple, and an end point
    cubes[2, 1, 1, 0] = cubes[2, 1, 1, 2] = True  # a line through p: not simple
    cubes[3] = True  # fully interior: not simple
    simple, end = point_tests(cubes)
    assert simple.tolist() == [False, True, False, False]
    assert end.tolist() == [False, True, False, False]


def test_simple_point_matches_reference_on_a_million_configurations():
    # densities drawn per cube so that both simple and non-simple cases are common
    rng = np.random.default_rng(12345)
    n = 1_000_000
    density = rng.random((n, 1))
    cubes = rng.random((n, 27)) < density
    cubes[:, 13] = True
    simple, _ = point_tests(cubes.reshape(n, 3, 3, 3))
    ref = np.empty(n, bool)
    chunk = 250_000
    for s in range(0, n, chunk):
        ref[s : s + chunk] = simple_reference_batch(cubes[s : s + chunk])
    bad = np.flatnonzero(simple != ref)
    assert 0.1 < ref.mean() < 0.9, f"sample not balanced: {ref.mean():.3f} simple"
    assert len(bad) == 0, f"{len(bad)} of {n} configurations disagree, first {bad[:5]}"


def test_batch_reference_agrees_with_scalar_reference():
    rng = np.random.default_rng(7)
    cubes = rng.random((300, 27)) < rng.random((300, 1))
    cubes[:, 13] = True
    scalar = [is_simple_reference(c.reshape(3, 3, 3)) for c in cubes]
    assert simple_reference_batch(cubes).tolist() == scalar


# --- edge cases --------------------------------------------------------------


def test_empty_input_gives_empty_skeleton():
    skel = thin(grid_of(np.zeros((6, 7, 8), bool)))
    assert isinstance(skel, SkeletonVoxels)
    assert skel.mask.shape == (6, 7, 8) and not skel.mask.any()


def test_single_voxel_is_kept():
    m = np.zeros((5, 5, 5), bool)
    m[2, 2, 2] = True
    assert np.array_equal(thin(grid_of(m)).mask, m)


def test_all_foreground_thins_to_a_small_piece():
    # the volume border is treated as background, as if the grid were padded;
    # two last voxels are both end points, so neither may go
    m = np.ones((6, 6, 6), bool)
    out, _ = thin_mask(m)
    assert components(out) == 1 and 1 <= out.sum() <= 2


def test_already_thin_input_is_unchanged():
    line = np.zeros((9, 9, 9), bool)
    line[1:8, 4, 4] = True  # every voxel is an end point or joins two pieces
    out, iterations = thin_mask(line)
    assert np.array_equal(out, line) and iterations == 1
    # a thinned shape has no simple non-end voxel left: thinning it again is a no-op
    x, y, z = np.mgrid[:14, :14, :14]
    shape = ((x - 6) ** 2 + (y - 6) ** 2 < 16) | ((z > 3) & (z < 9) & (x > 2))
    once, _ = thin_mask(shape)
    twice, iterations = thin_mask(once)
    assert np.array_equal(once, twice) and iterations == 1


def test_input_grid_not_modified_and_metadata_kept():
    m = np.zeros((8, 12, 8), bool)
    m[2:6, 2:10, 2:6] = True
    grid = grid_of(m)
    before = grid.labels.copy()
    skel = thin(grid)
    assert np.array_equal(grid.labels, before)
    assert np.array_equal(skel.origin, grid.origin) and skel.pitch == grid.pitch


def test_source_filled_keeps_limbs_apart_that_touch_through_surface_voxels():
    # two filled bars whose surfaces merge (limbs closer than a voxel): the
    # paper thins only the filled voxels so that they stay two pieces
    labels = np.zeros((14, 20, 7), np.uint8)
    labels[1:13, 1:19, 1:6] = 1
    labels[2:6, 2:18, 2:5] = 2
    labels[8:12, 2:18, 2:5] = 2
    grid = VoxelGrid(labels, np.zeros(3), 1.0)
    filled = thin(grid).mask
    solid = thin(grid, source="solid").mask
    assert not (filled & (labels == 1)).any()
    assert components(filled) == 2 and components(solid) == 1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(order="random"), "order must be one of"),
        (dict(source="surface"), "source must be one of"),
        (dict(max_iterations=-1), "max_iterations must be"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(InputError, match=match):
        thin(grid_of(np.ones((3, 3, 3), bool)), **kwargs)


def test_not_a_grid():
    with pytest.raises(InputError, match="needs a VoxelGrid, got ndarray"):
        thin(np.ones((3, 3, 3), bool))


def test_max_iterations_shows_progress():
    m = np.zeros((16, 16, 16), bool)
    m[2:14, 2:14, 2:14] = True
    counts = [thin_mask(m, max_iterations=k)[0].sum() for k in (0, 1, 2)]
    assert counts[0] == m.sum() and counts[0] > counts[1] > counts[2]


# --- shapes with a known skeleton ---------------------------------------------


@pytest.mark.parametrize("order", ["paper", "distance"])
def test_bar_thins_to_its_axis(order):
    length, width = 40, 7
    m = np.zeros((width + 4, length + 4, width + 4), bool)
    m[2 : 2 + width, 2 : 2 + length, 2 : 2 + width] = True
    out, _ = thin_mask(m, order=order)
    pts = np.argwhere(out)
    axis = 2 + (width - 1) / 2
    assert components(out) == 1
    off = np.abs(pts[:, [0, 2]] - axis).max()
    assert off <= 1.0, f"skeleton strays {off} voxels from the bar's axis (tolerance 1)"
    span = pts[:, 1].max() - pts[:, 1].min() + 1
    assert span >= length - width, f"skeleton spans {span}, expected >= {length - width}"
    # one line: every voxel has at most two neighbours
    nbrs = ndimage.convolve(out.astype(int), np.ones((3, 3, 3), int), mode="constant") - 1
    assert nbrs[out].max() <= 2


@pytest.mark.parametrize("order", ["paper", "distance"])
def test_torus_thins_to_one_loop(order):
    n = 40
    x, y, z = np.mgrid[:n, :n, :16] - np.array([n / 2 - 0.5, n / 2 - 0.5, 7.5])[:, None, None, None]
    ring = (np.hypot(x, y) - 12) ** 2 + z**2 < 4.5**2
    out, _ = thin_mask(ring, order=order)
    nbrs = ndimage.convolve(out.astype(int), np.ones((3, 3, 3), int), mode="constant") - 1
    assert components(out) == 1 and euler_number(out) == 0
    assert (nbrs[out] == 2).all(), "a closed loop has exactly two neighbours everywhere"


def test_ball_thins_to_a_small_piece():
    x, y, z = np.mgrid[:21, :21, :21] - 10
    ball = x**2 + y**2 + z**2 <= 81
    for order in ("paper", "distance"):
        out, _ = thin_mask(ball, order=order)
        assert components(out) == 1 and out.sum() <= 3


def test_shell_keeps_its_cavity():
    x, y, z = np.mgrid[:17, :17, :17] - 8
    r = np.sqrt(x**2 + y**2 + z**2)
    shell = (r <= 7) & (r >= 4)
    out, _ = thin_mask(shell)
    assert cavities(out) == cavities(shell) == 1
    assert euler_number(out) == 2


# --- invariants on random shapes ----------------------------------------------


@st.composite
def blobs(draw):
    """A union of a few random boxes in a small volume: several components,
    tunnels and cavities appear often enough."""
    n = draw(st.integers(6, 14))
    m = np.zeros((n, n, n), bool)
    for _ in range(draw(st.integers(1, 6))):
        lo = [draw(st.integers(0, n - 2)) for _ in range(3)]
        hi = [draw(st.integers(l + 1, n)) for l in lo]
        m[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = True
    holes = draw(st.booleans())
    if holes:
        # punch random holes to make tunnels and cavities
        rng = np.random.default_rng(draw(st.integers(0, 2**31)))
        m &= rng.random(m.shape) > 0.15
    return m, holes


def check_thin_result(m, out):
    assert components(out) == components(m)
    assert cavities(out) == cavities(m)
    assert euler_number(out) == euler_number(m)
    assert not (out & ~m).any(), "thinning only deletes"
    pts = np.argwhere(out)
    if len(pts):
        simple, end = point_tests(neighbourhoods(out, pts))
        left = np.flatnonzero(simple & ~end)
        assert len(left) == 0, f"{len(left)} simple non-end voxels left, e.g. {pts[left[:3]].tolist()}"


@settings(max_examples=60, deadline=None)
@given(blobs(), st.sampled_from(["paper", "distance"]))
def test_topology_preserved_and_result_thin(blob, order):
    m, holes = blob
    before = m.copy()
    out, _ = thin_mask(m, order=order)
    assert np.array_equal(m, before), "input modified"
    check_thin_result(m, out)
    # A union of boxes thins to curves: no 2x2x2 block. Punched with random
    # holes, a shape can force one: about 1 in 1500 such shapes keeps a block
    # whose 8 voxels are all non-simple (deleting any would change the
    # topology), which check_thin_result has already accepted as thin.
    if not holes:
        assert not has_2x2x2_block(out), "a 2x2x2 block of voxels is left"


# --- bundled bodies ---------------------------------------------------------------


@pytest.fixture(scope="module")
def body_grids():
    voxelize = pytest.importorskip("autorig_warp.voxelize").voxelize
    from autorig_warp.data import data_path
    import trimesh
    from autorig_warp.types import Mesh

    grids = {}
    for name in ("dev00_male_avg_T", "dev01_female_avg_T"):
        tm = trimesh.load(data_path(name + ".ply"), process=False)
        grids[name] = voxelize(Mesh(tm.vertices, tm.faces, name=name), 150)
    return grids


@pytest.mark.parametrize("name", ["dev00_male_avg_T", "dev01_female_avg_T"])
def test_body_skeleton(body_grids, name):
    grid = body_grids[name]
    skel = thin(grid)
    out = skel.mask
    check_thin_result(grid.filled, out)
    assert not has_2x2x2_block(out)
    lab, n = ndimage.label(out, np.ones((3, 3, 3)))
    sizes = np.bincount(lab.ravel())[1:]
    main = np.argmax(sizes) + 1
    share = sizes.max() / sizes.sum()
    assert share >= 0.95, f"largest component holds {share:.1%} of the skeleton (need >= 95%)"
    in_main = lab == main
    nbrs = ndimage.convolve(in_main.astype(int), np.ones((3, 3, 3), int), mode="constant") - 1
    ends = int((in_main & (nbrs == 1)).sum())
    assert 5 <= ends <= 14, f"{ends} end points on the main component (expected 5-14)"
