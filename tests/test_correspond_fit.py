"""§4.4 correspondence and §5 scaling/adjustment on synthetic stick figures."""

import numpy as np
import pytest
from scipy import ndimage

from autorig_warp import FitError, InputError
from autorig_warp.correspond import correspond, octant_of
from autorig_warp.fit import adjust_joints, rig_ends, scale_in_parts
from autorig_warp.pipeline import default_template
from autorig_warp.types import END, FLOW, INTERNAL, SkeletonGraph, VoxelGrid


def draw(mask, a, b):
    a, b = np.array(a, float), np.array(b, float)
    n = int(np.abs(b - a).max()) + 1
    for t in np.linspace(0, 1, n):
        x, y, z = np.round(a + t * (b - a)).astype(int)
        mask[x, y, z] = True


def graph_of(mask, pitch=0.01, origin=(0.0, 0.0, 0.0)):
    """A SkeletonGraph of a clean one-voxel line drawing (no spurs, no loops):
    kinds by 26-neighbour count."""
    pts = np.argwhere(mask)
    lookup = {tuple(p): i for i, p in enumerate(pts)}
    edges = []
    for i, p in enumerate(pts):
        for d in np.argwhere(np.ones((3, 3, 3))) - 1:
            j = lookup.get(tuple(p + d))
            if j is not None and j > i:
                edges.append((i, j))
    edges = np.array(edges)
    deg = np.bincount(edges.ravel(), minlength=len(pts))
    kind = np.where(deg == 1, END, np.where(deg == 2, FLOW, INTERNAL))
    origin = np.asarray(origin, float)
    return SkeletonGraph(
        points=pts, positions=origin + (pts + 0.5) * pitch, kind=kind, edges=edges,
        merged=np.where(kind == INTERNAL, np.arange(len(pts)), -1), junctions=np.flatnonzero(kind == INTERNAL),
        branches=(), origin=origin, pitch=pitch,
    )


def stick_figure(arm_drop=0, extra_foot=False, feet=True, left_leg=True):
    """A T-pose stick figure 170 voxels tall on a (120, 175, 20) lattice:
    +X is its left. Returns (mask, filled grid around it)."""
    m = np.zeros((120, 175, 20), bool)
    pelvis, neck = (60, 90, 10), (60, 140, 10)
    draw(m, pelvis, neck)
    draw(m, neck, (60, 170, 10))  # head
    draw(m, neck, (100, 140 - arm_drop, 10))  # left arm (+X)
    draw(m, neck, (20, 140 - arm_drop, 10))  # right arm
    if feet and left_leg:
        draw(m, pelvis, (75, 2, 10))  # left leg
    if feet:
        draw(m, pelvis, (45, 2, 10))  # right leg
    if extra_foot:
        # a second end point at the left foot, branching off the leg above it
        x = np.flatnonzero(m[60:, 14, 10])[0] + 60
        draw(m, (x, 14, 10), (x + 12, 3, 10))
    labels = np.where(ndimage.binary_dilation(m, iterations=2), 2, 0).astype(np.uint8)
    return m, VoxelGrid(labels, np.zeros(3), 0.01)


def test_octants_follow_the_papers_numbering():
    box = np.array([[0, 0, 0], [2, 2, 2]], float)
    pts = [[1.5, 1.5, 1.5], [0.5, 1.5, 1.5], [0.5, 1.5, 0.5], [1.5, 1.5, 0.5], [1.5, 0.5, 0.5]]
    assert octant_of(np.array(pts), box) == ["Q1-1", "Q1-2", "Q1-3", "Q1-4", "Q2-4"]


def test_stick_figure_landmarks():
    m, grid = stick_figure()
    marks = correspond(graph_of(m), grid)
    vox = lambda p: np.round(np.asarray(p) / 0.01 - 0.5).astype(int).tolist()
    assert vox(marks.head) == [60, 170, 10]
    assert vox(marks.hand_l) == [100, 140, 10] and vox(marks.hand_r) == [20, 140, 10]
    assert vox(marks.foot_l) == [75, 2, 10] and vox(marks.foot_r) == [45, 2, 10]
    assert marks.octant["hand_l"].startswith("Q1-") and marks.octant["foot_r"].startswith("Q2-")
    # the root is the gravity centre of the filled voxels
    np.testing.assert_allclose(marks.root, grid.centers(np.argwhere(grid.filled)).mean(axis=0))


def test_too_few_end_points_is_refused():
    m, grid = stick_figure(feet=False)
    with pytest.raises(FitError, match="4 end points; head, two hands and two feet need at least 5"):
        correspond(graph_of(m), grid)


def test_figure_missing_a_foot_is_refused():
    m, grid = stick_figure(left_leg=False)
    with pytest.raises(FitError, match="no end point for the left foot"):
        correspond(graph_of(m), grid)


def test_two_end_points_at_one_foot_is_refused():
    m, grid = stick_figure(extra_foot=True)
    with pytest.raises(FitError, match="2 end points at the left foot"):
        correspond(graph_of(m), grid)


def test_upside_down_is_refused():
    m, grid = stick_figure()
    flipped = m[:, ::-1, :]
    grid_f = VoxelGrid(grid.labels[:, ::-1, :], grid.origin, grid.pitch)
    with pytest.raises(FitError, match="does not stand upright"):
        correspond(graph_of(flipped), grid_f)


def test_not_a_graph():
    with pytest.raises(InputError, match="needs a SkeletonGraph"):
        correspond(np.zeros((3, 3)), None)


def test_scaling_puts_rig_ends_on_the_landmarks():
    template = default_template()
    m, grid = stick_figure()
    marks = correspond(graph_of(m), grid)
    scaled = scale_in_parts(template, marks)
    pts = np.vstack([scaled.positions, scaled.end_sites])
    for role, i in rig_ends(template).items():
        # eps in the factors keeps them a hair off the exact landmark
        err = np.linalg.norm(pts[i] - getattr(marks, role))
        assert err < 0.005, f"{role} end lands {err:.4f} from its landmark (tolerance 0.005)"
    assert scaled.names == template.names and np.array_equal(scaled.parents, template.parents)


def test_adjust_snaps_joints_onto_the_skeleton_but_keeps_the_root():
    template = default_template()
    m, grid = stick_figure()
    graph = graph_of(m)
    marks = correspond(graph, grid)
    fitted = adjust_joints(scale_in_parts(template, marks), graph)
    d = np.linalg.norm(fitted.positions[:, None, :] - graph.positions[None], axis=2).min(axis=1)
    root = fitted.roles.root
    assert np.all(np.delete(d, root) < 1e-9)
    np.testing.assert_allclose(fitted.positions[root], marks.root)
    # the template itself is untouched
    assert not np.allclose(template.positions, fitted.positions)
