"""§4.1, §4.3 skeleton graph: edge cases, hand-made skeletons with known
answers, the traversal and tree invariants (also on random voxel sets), then
the bundled T-pose bodies against their ground-truth joints."""

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import ndimage

from autorig_warp import InputError
from autorig_warp.graph import DEFAULT_SPUR_FRACTION, skeleton_graph, traverse
from autorig_warp.types import END, FLOW, INTERNAL, SkeletonGraph, SkeletonVoxels

from topology import cavities, euler_number

ORIGIN = np.array([1.0, 2.0, 3.0])


def skeleton(points, shape=None, pitch=0.5):
    """A SkeletonVoxels with the given voxels set. The height the stage uses
    is ``(shape[1] - 2) * pitch``."""
    points = np.asarray(points, int).reshape(-1, 3)
    if shape is None:
        shape = tuple(points.max(axis=0) + 2) if len(points) else (3, 3, 3)
    mask = np.zeros(shape, bool)
    mask[tuple(points.T)] = True
    return SkeletonVoxels(mask, ORIGIN, pitch)


def line(a, b):
    """Voxels from a to b along one axis or a 26-diagonal, both included."""
    a, b = np.asarray(a), np.asarray(b)
    n = int(np.abs(b - a).max())
    step = np.sign(b - a)
    return [tuple(a + i * step) for i in range(n + 1)]


def index_of(graph, point):
    hits = np.flatnonzero((graph.points == np.asarray(point)).all(axis=1))
    assert len(hits) == 1, f"{point} is not a point of the graph"
    return int(hits[0])


def check_tree(graph: SkeletonGraph):
    """Invariants every graph must satisfy: a tree of 26-adjacent points,
    kinds by degree, merged/junctions consistent, branches covering every
    edge exactly once."""
    p = len(graph.points)
    assert len(graph.edges) == p - 1, f"{len(graph.edges)} edges for {p} points: not a tree"
    if len(graph.edges):
        assert np.all(graph.edges[:, 0] < graph.edges[:, 1])
        step = np.abs(graph.points[graph.edges[:, 0]] - graph.points[graph.edges[:, 1]])
        assert step.max() == 1 and step.sum(axis=1).min() >= 1, "edges must join 26-adjacent points"
        adj = np.zeros((p, p), bool)
        adj[graph.edges[:, 0], graph.edges[:, 1]] = adj[graph.edges[:, 1], graph.edges[:, 0]] = True
        from scipy.sparse.csgraph import connected_components

        assert connected_components(adj, directed=False)[0] == 1, "the tree must be connected"
    degree = np.bincount(graph.edges.ravel(), minlength=p)
    want = np.where(degree > 2, INTERNAL, np.where(degree == 2, FLOW, END))
    np.testing.assert_array_equal(graph.kind, want, err_msg="kind must follow the tree degree")
    np.testing.assert_allclose(graph.positions, graph.origin + (graph.points + 0.5) * graph.pitch)
    # merged / junctions
    internal = graph.kind == INTERNAL
    assert np.all(graph.merged[~internal] == -1)
    assert np.all(graph.merged[internal] >= 0)
    assert np.all(graph.kind[graph.merged[internal]] == INTERNAL)
    np.testing.assert_array_equal(graph.junctions, np.unique(graph.merged[internal]))
    assert np.all(graph.merged[graph.junctions] == graph.junctions)
    # branches: every edge exactly once, ends non-flow, inside flow
    covered = {}
    for b in graph.branches:
        if p > 1:
            assert len(b) >= 2
            assert graph.kind[b[0]] != FLOW and graph.kind[b[-1]] != FLOW, "branches end at end or internal points"
            assert np.all(graph.kind[b[1:-1]] == FLOW), "a branch has only flow points inside"
        for u, v in zip(b[:-1], b[1:]):
            key = (min(u, v), max(u, v))
            covered[key] = covered.get(key, 0) + 1
    assert covered == {tuple(e): 1 for e in graph.edges.tolist()}, "branches must cover every edge exactly once"


# --- edge cases --------------------------------------------------------------


def test_empty_skeleton_is_an_input_error():
    with pytest.raises(InputError, match="skeleton is empty"):
        skeleton_graph(SkeletonVoxels(np.zeros((4, 5, 6), bool), ORIGIN, 1.0))


def test_bad_arguments_are_input_errors():
    skel = skeleton(line((1, 1, 1), (1, 6, 1)))
    with pytest.raises(InputError, match="SkeletonVoxels"):
        skeleton_graph(np.ones((3, 3, 3), bool))
    for bad in (-0.1, float("nan"), float("inf"), "a lot", None, True):
        with pytest.raises(InputError, match="merge_fraction"):
            skeleton_graph(skel, merge_fraction=bad)
        with pytest.raises(InputError, match="spur_fraction"):
            skeleton_graph(skel, spur_fraction=bad)


def test_single_voxel():
    g = skeleton_graph(skeleton([(2, 2, 2)]))
    assert g.kind.tolist() == [END] and len(g.edges) == 0
    assert [b.tolist() for b in g.branches] == [[0]]
    assert g.junctions.size == 0 and g.merged.tolist() == [-1]
    check_tree(g)


def test_input_is_not_modified():
    skel = skeleton(line((1, 1, 1), (1, 9, 1)) + line((1, 5, 1), (4, 5, 1)))
    before = skel.mask.copy()
    skeleton_graph(skel)
    np.testing.assert_array_equal(skel.mask, before)


# --- hand-made skeletons -----------------------------------------------------


def test_line_has_two_ends_and_flows():
    pts = line((2, 1, 1), (2, 12, 1))
    g = skeleton_graph(skeleton(pts))
    assert len(g.points) == 12 and (g.kind == END).sum() == 2 and (g.kind == FLOW).sum() == 10
    assert g.junctions.size == 0 and (g.dropped_components, g.pruned_spurs, g.loops_broken) == (0, 0, 0)
    # one branch, from the start point (lowest index) to the other end, in order
    assert len(g.branches) == 1 and g.branches[0].tolist() == list(range(12))
    check_tree(g)


@pytest.mark.parametrize(
    "pts",
    [
        line((1, 1, 1), (9, 9, 9)),  # corner (3-axis) diagonal
        line((1, 1, 1), (9, 9, 1)),  # edge (2-axis) diagonal
        [(1 + (i + 1) // 2, 1 + i // 2, 1) for i in range(15)],  # staircase: face steps, diagonal shortcuts
        [(1 + (i + 2) // 3, 1 + (i + 1) // 3, 1 + i // 3) for i in range(16)],  # 3-D staircase
    ],
    ids=["corner-diagonal", "edge-diagonal", "staircase", "staircase-3d"],
)
def test_diagonal_lines_have_no_fake_internal_points(pts):
    g = skeleton_graph(skeleton(pts), spur_fraction=0.0)
    assert len(g.points) == len(pts)
    assert (g.kind == INTERNAL).sum() == 0, "26-adjacency triangles must not make internal points"
    assert (g.kind == END).sum() == 2 and g.loops_broken == 0
    check_tree(g)


def test_staircase_keeps_the_face_adjacencies():
    pts = [(1 + (i + 1) // 2, 1 + i // 2, 1) for i in range(15)]
    g = skeleton_graph(skeleton(pts), spur_fraction=0.0)
    step = np.abs(g.points[g.edges[:, 0]] - g.points[g.edges[:, 1]]).sum(axis=1)
    assert np.all(step == 1), "the diagonal shortcut of every corner must be the edge dropped"


def test_y_has_one_internal_point():
    stem = line((6, 1, 1), (6, 10, 1))
    arms = line((5, 11, 1), (1, 15, 1)) + line((7, 11, 1), (11, 15, 1))
    g = skeleton_graph(skeleton(stem + arms), spur_fraction=0.0)
    assert (g.kind == END).sum() == 3 and (g.kind == INTERNAL).sum() == 1
    j = index_of(g, (6, 10, 1))
    assert g.kind[j] == INTERNAL and g.junctions.tolist() == [j]
    assert len(g.branches) == 3
    check_tree(g)


def test_plus_with_offset_arms_merges_into_one_junction():
    # a vertical line crossed by a left arm at y = 8 and a right arm at y = 9:
    # two internal points one voxel apart, each with three neighbours
    pts = line((6, 1, 1), (6, 16, 1)) + line((1, 8, 1), (5, 8, 1)) + line((7, 9, 1), (11, 9, 1))
    skel = skeleton(pts, shape=(13, 20, 3))
    g = skeleton_graph(skel, spur_fraction=0.0)
    a, b = index_of(g, (6, 8, 1)), index_of(g, (6, 9, 1))
    assert (g.kind == INTERNAL).sum() == 2 and g.kind[a] == g.kind[b] == INTERNAL
    # equal degrees: the lower index represents both
    assert g.junctions.tolist() == [a] and g.merged[a] == g.merged[b] == a
    assert (g.kind == END).sum() == 4
    check_tree(g)
    # no merge distance: two junctions, each its own
    g0 = skeleton_graph(skel, spur_fraction=0.0, merge_fraction=0.0)
    assert g0.junctions.tolist() == [a, b]


def test_merge_picks_the_point_with_most_neighbours():
    # a plus (4 neighbours at (6, 8)) and a T two voxels above it (3 at (6, 10))
    pts = line((6, 1, 1), (6, 16, 1)) + line((1, 8, 1), (11, 8, 1)) + line((7, 10, 1), (11, 10, 1))
    g = skeleton_graph(skeleton(pts, shape=(13, 20, 3)), spur_fraction=0.0)
    plus, tee = index_of(g, (6, 8, 1)), index_of(g, (6, 10, 1))
    assert g.kind[plus] == g.kind[tee] == INTERNAL
    assert g.junctions.tolist() == [plus] and g.merged[tee] == plus
    check_tree(g)


def ring(x0, y0, size, z=1):
    """The perimeter of a size x size square in the xy-plane."""
    return sorted({(x0 + i, y0 + j, z) for i in range(size) for j in range(size) if i in (0, size - 1) or j in (0, size - 1)})


def test_ring_is_broken_into_a_line():
    g = skeleton_graph(skeleton(ring(1, 1, 7)))
    assert g.loops_broken == 1 and len(g.points) == 24
    assert (g.kind == END).sum() == 2 and (g.kind == INTERNAL).sum() == 0
    check_tree(g)


def test_ring_with_a_tail_is_cut_at_its_far_side_and_one_half_pruned():
    tail = line((4, 1, 1), (4, 19, 1))
    pts = tail + ring(1, 20, 7)  # the ring's bottom middle (4, 20) sits on the tail
    skel = skeleton(pts, shape=(9, 30, 3))  # height 28 voxels
    g = skeleton_graph(skel, spur_fraction=0.0)
    assert g.loops_broken == 1 and len(g.points) == len(pts)
    ends = g.points[g.ends]
    # the cut is at the ring's top, the side farthest from the body (the tail)
    assert sorted(ends[:, 1].tolist()) == [1, 26, 26]
    assert g.points[g.kind == INTERNAL].tolist() == [[4, 20, 1]]
    check_tree(g)
    # both halves reach ~6.7 voxels: with a 10-voxel limit one goes, the other
    # continues the tail, and the end point stays at the top of the ring
    g = skeleton_graph(skel, spur_fraction=10 / 28)
    assert g.pruned_spurs == 1 and g.loops_broken == 1
    assert (g.kind == END).sum() == 2 and (g.kind == INTERNAL).sum() == 0
    assert g.points[g.ends][:, 1].max() == 26
    check_tree(g)


def test_two_components_keep_the_larger():
    main = line((1, 1, 1), (1, 10, 1))
    other = line((5, 2, 1), (5, 4, 1))
    third = [(8, 8, 1)]
    g = skeleton_graph(skeleton(main + other + third))
    assert g.dropped_components == 2
    assert sorted(map(tuple, g.points.tolist())) == sorted(main)
    check_tree(g)


def test_equal_components_keep_the_one_with_the_lowest_index():
    a = line((1, 1, 1), (1, 5, 1))
    b = line((4, 1, 1), (4, 5, 1))
    g = skeleton_graph(skeleton(b + a))
    assert g.dropped_components == 1 and g.points[:, 0].tolist() == [1] * 5


def spur_skeleton(length):
    """A 40-voxel vertical line with a side branch of ``length`` voxels
    along +x at half height; the height is 40 voxels."""
    trunk = line((2, 1, 1), (2, 40, 1))
    spur = line((3, 20, 1), (2 + length, 20, 1))
    return skeleton(trunk + spur, shape=(15, 42, 3)), trunk


def test_short_spur_is_pruned():
    skel, trunk = spur_skeleton(3)  # reaches 3 voxels; the limit is 0.15 * 40 = 6
    g = skeleton_graph(skel, spur_fraction=0.15)
    assert g.pruned_spurs == 1
    assert sorted(map(tuple, g.points.tolist())) == sorted(trunk)
    assert (g.kind == END).sum() == 2 and (g.kind == INTERNAL).sum() == 0
    check_tree(g)


def test_long_spur_is_kept():
    skel, trunk = spur_skeleton(8)
    g = skeleton_graph(skel, spur_fraction=0.15)
    assert g.pruned_spurs == 0 and len(g.points) == len(trunk) + 8
    assert (g.kind == END).sum() == 3 and g.points[g.kind == INTERNAL].tolist() == [[2, 20, 1]]
    check_tree(g)


def test_pruning_goes_least_reach_first_and_keeps_a_limb_tip():
    # a trunk forking at its top into two short prongs: pruning both at once
    # would shorten the limb; least-reach-first removes one and the other
    # becomes the limb's tip
    trunk = line((2, 1, 1), (2, 30, 1))
    side = line((3, 30, 1), (5, 30, 1))  # reaches 3
    up = line((2, 31, 1), (2, 34, 1))  # reaches 4
    g = skeleton_graph(skeleton(trunk + side + up, shape=(8, 42, 3)), spur_fraction=0.15)  # limit 6
    assert g.pruned_spurs == 1
    assert sorted(g.points[g.ends].tolist()) == [[2, 1, 1], [2, 34, 1]]
    check_tree(g)


def test_pruning_iterates_until_stable():
    # a spur whose tip forks: once the fork's shorter prong is pruned, the
    # fork point is a flow point and the whole spur (reach 4) goes too
    trunk = line((2, 1, 1), (2, 40, 1))
    spur = line((3, 20, 1), (4, 20, 1))
    fork = [(5, 21, 1), (6, 22, 1), (5, 19, 1)]
    g = skeleton_graph(skeleton(trunk + spur + fork, shape=(9, 42, 3)), spur_fraction=0.15)
    assert g.pruned_spurs == 2
    assert sorted(map(tuple, g.points.tolist())) == sorted(trunk)
    check_tree(g)


def test_curled_tip_is_cut_back_to_the_farthest_point():
    bar = line((1, 5, 1), (20, 5, 1))
    stem = line((10, 6, 1), (10, 20, 1))
    curl = [(11, 20, 1), (12, 20, 1), (12, 19, 1), (12, 18, 1), (12, 17, 1)]
    skel = skeleton(bar + stem + curl, shape=(23, 24, 3))
    g = skeleton_graph(skel, spur_fraction=0.01)  # prunes nothing, but cuts tips back
    assert g.pruned_spurs == 0
    assert len(g.points) == len(bar + stem + curl) - 3
    assert [12, 20, 1] in g.points[g.ends].tolist()
    check_tree(g)
    # spur_fraction=0 keeps every voxel
    assert len(skeleton_graph(skel, spur_fraction=0.0).points) == len(bar + stem + curl)


def test_result_is_deterministic():
    pts = line((6, 1, 1), (6, 16, 1)) + line((1, 8, 1), (5, 8, 1)) + line((7, 9, 1), (11, 9, 1)) + ring(2, 17, 5)
    skel = skeleton(pts, shape=(13, 24, 3))
    a, b = skeleton_graph(skel), skeleton_graph(skel)
    for name in ("points", "kind", "edges", "merged", "junctions"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert [x.tolist() for x in a.branches] == [x.tolist() for x in b.branches]


# --- the §4.3 traversal -------------------------------------------------------


def neighbour_lists(n, edges):
    nbrs = [[] for _ in range(n)]
    for a, b in edges:
        nbrs[a].append(b)
        nbrs[b].append(a)
    return [sorted(nb) for nb in nbrs]


def check_walk(nbrs, order, kind):
    """Each point after the first is reached from the point before it, unless
    that one was an end point: then the walk pops back to an internal point
    (or the start) registered earlier."""
    assert sorted(order.tolist()) == list(range(len(nbrs))), "every point registered exactly once"
    seen = {int(order[0])}
    for p, q in zip(order[:-1].tolist(), order[1:].tolist()):
        if kind[p] != END:
            assert q in nbrs[p], f"{q} does not follow {p}"
        else:
            assert any(q in nbrs[s] and (kind[s] == INTERNAL or s == order[0]) for s in seen), f"{q} is no pop back"
        seen.add(q)


def test_traversal_of_a_y_pops_back_to_the_junction():
    #      3 - 4          0: end, 1-2: stem, 2: internal,
    # 0-1-2               3-4 and 5-6: the two arms
    #      5 - 6
    edges = [(0, 1), (1, 2), (2, 3), (3, 4), (2, 5), (5, 6)]
    nbrs = neighbour_lists(7, edges)
    order, kind, branches = traverse(nbrs, 0)
    assert order.tolist() == [0, 1, 2, 3, 4, 5, 6]
    assert kind.tolist() == [END, FLOW, INTERNAL, FLOW, END, FLOW, END]
    assert [b.tolist() for b in branches] == [[0, 1, 2], [2, 3, 4], [2, 5, 6]]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, 10**6), min_size=0, max_size=60), st.integers(0, 10**6))
def test_traversal_registers_every_point_of_a_random_tree_once(parents, pick):
    n = len(parents) + 1
    edges = [(int(r % (i + 1)), i + 1) for i, r in enumerate(parents)]  # node i+1 hangs off an earlier node
    nbrs = neighbour_lists(n, edges)
    degree = np.array([len(nb) for nb in nbrs])
    leaves = np.flatnonzero(degree <= 1)
    start = int(leaves[pick % len(leaves)])
    order, kind, branches = traverse(nbrs, start)
    check_walk(nbrs, order, kind)
    np.testing.assert_array_equal(kind, np.where(degree > 2, INTERNAL, np.where(degree == 2, FLOW, END)))
    covered = sorted((min(u, v), max(u, v)) for b in branches for u, v in zip(b[:-1].tolist(), b[1:].tolist()))
    assert covered == sorted(edges), "branches cover every tree edge exactly once"
    for b in branches:
        assert kind[b[0]] != FLOW and kind[b[-1]] != FLOW and np.all(kind[b[1:-1]] == FLOW)


def test_traversal_registers_a_ring_once():
    n = 9
    nbrs = neighbour_lists(n, [(i, (i + 1) % n) for i in range(n)])
    order, kind, _ = traverse(nbrs, 0)
    assert sorted(order.tolist()) == list(range(n)) and np.all(kind == FLOW)


def test_traversal_from_a_flow_point_walks_both_ways():
    nbrs = neighbour_lists(5, [(0, 1), (1, 2), (2, 3), (3, 4)])
    order, _, branches = traverse(nbrs, 2)
    assert sorted(order.tolist()) == list(range(5))
    assert [b.tolist() for b in branches] == [[2, 1, 0], [2, 3, 4]]


# --- random voxel sets: the tree invariants -------------------------------------


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.08, 0.45), st.sampled_from([0.0, DEFAULT_SPUR_FRACTION, 0.4]))
def test_random_voxel_sets_give_trees(seed, density, spur):
    rng = np.random.default_rng(seed)
    mask = rng.random((7, 8, 6)) < density
    if not mask.any():
        mask[3, 3, 3] = True
    skel = SkeletonVoxels(mask, ORIGIN, 0.25)
    g = skeleton_graph(skel, spur_fraction=spur)
    check_tree(g)
    lab, count = ndimage.label(mask, np.ones((3, 3, 3), bool))
    assert g.dropped_components == count - 1
    # the points lie in one component of the input, the largest
    labels = set(lab[tuple(g.points.T)].tolist())
    assert len(labels) == 1
    sizes = np.bincount(lab.ravel())[1:]
    assert sizes[labels.pop() - 1] == sizes.max()
    if spur == 0:
        assert len(g.points) == sizes.max() and g.pruned_spurs == 0
    # every tunnel of the main component (first Betti number, 1 - Euler
    # number + cavities) needs a cut; dense random sets can hold a few more
    # cycles than tunnels (a flat 2x2 square), thinned skeletons do not
    main = lab == np.argmax(sizes) + 1
    assert g.loops_broken >= 1 - euler_number(main) + cavities(main)


# --- the bundled bodies ------------------------------------------------------

T_BODIES = ("dev00_male_avg_T", "dev01_female_avg_T")


@pytest.fixture(scope="module", params=T_BODIES)
def body(request):
    from autorig_warp.data import data_path
    from autorig_warp.io.mesh import load_mesh
    from autorig_warp.thin import thin
    from autorig_warp.voxelize import voxelize

    mesh = load_mesh(data_path(f"{request.param}.ply"))
    skel = thin(voxelize(mesh, 150))
    with open(data_path(f"{request.param}.json")) as f:
        joints = {j["name"].split(":")[-1]: np.array(j["position"]) for j in json.load(f)["joints"]}
    return request.param, mesh, skel, skeleton_graph(skel), joints


def test_body_graph_is_a_tree_with_five_end_points(body):
    name, mesh, skel, g, _ = body
    check_tree(g)
    assert len(g.ends) == 5, f"{name}: {len(g.ends)} end points after pruning, want head, two hands, two feet"
    assert len(g.points) <= skel.mask.sum()
    # the loops cut are exactly the tunnels of the skeleton's main component
    lab, _ = ndimage.label(skel.mask, np.ones((3, 3, 3), bool))
    main = lab == np.argmax(np.bincount(lab.ravel())[1:]) + 1
    assert g.loops_broken == 1 - euler_number(main) + cavities(main)


def test_body_end_points_are_head_hands_and_feet(body):
    name, mesh, _, g, joints = body
    h = mesh.height
    ends = g.positions[g.ends]
    top = mesh.bounds[1, 1]
    head = ends[np.argmax(ends[:, 1])]
    # thinning stops about a head radius inside the skull: the end point lies
    # above the Head joint (base of the skull) and a few cm under the top
    assert joints["Head"][1] < head[1] < top and top - head[1] < 0.08 * h, f"{name}: head end {head}, top {top:.3f}"
    assert abs(head[0]) < 0.03 * h
    for side, pick in (("Left", np.argmax), ("Right", np.argmin)):
        hand = ends[pick(ends[:, 0])]
        wrist = joints[f"{side}Hand"]
        # between the wrist and the finger tips
        assert abs(hand[0]) > abs(wrist[0]) and np.linalg.norm(hand - wrist) < 0.1 * h, f"{name}: {side} hand end {hand}"
    feet = ends[np.argsort(ends[:, 1])[:2]]
    for side, foot in (("Left", feet[np.argmax(feet[:, 0])]), ("Right", feet[np.argmin(feet[:, 0])])):
        toe = joints[f"{side}ToeBase"]
        assert np.linalg.norm(foot - toe) < 0.05 * h, f"{name}: {side} foot end {foot}, toe joint {toe}"


def test_body_junctions_are_on_the_trunk(body):
    name, mesh, _, g, joints = body
    h = mesh.height
    assert len(g.junctions) >= 1
    jp = g.positions[g.junctions]
    assert np.all(np.abs(jp[:, 0]) < 0.05 * h), f"{name}: junctions off the trunk: {jp}"
    # from the crotch to the neck
    assert np.all(jp[:, 1] > joints["Hips"][1] - 0.1 * h) and np.all(jp[:, 1] < joints["Neck"][1]), f"{name}: {jp}"


def test_docstring_examples_run():
    import doctest

    import autorig_warp.graph as graph_module

    result = doctest.testmod(graph_module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0
