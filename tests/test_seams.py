"""Seams between a multi-part mesh's shells along a limb (autorig_warp.seams)."""

import numpy as np
import pytest
import trimesh

from autorig_warp.seams import SEAM_WINDOW, mesh_parts, seam_index, seams_along
from autorig_warp.types import Mesh, VoxelGrid

HEIGHT = 100.0  # the body's height in voxels; the grid's pitch is 1, origin 0


def _tube(y0: float, y1: float, radius: float = 4.0) -> trimesh.Trimesh:
    """A closed cylinder along Y from y0 to y1 (a thigh, a shin)."""
    c = trimesh.creation.cylinder(radius=radius, height=y1 - y0, sections=16)
    c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    c.apply_translation([20.0, 0.5 * (y0 + y1), 20.0])
    return c


def _mesh(*parts: trimesh.Trimesh) -> Mesh:
    whole = trimesh.util.concatenate(parts)
    return Mesh(np.asarray(whole.vertices, np.float64), np.asarray(whole.faces, np.int64), name="parts")


def _grid() -> VoxelGrid:
    return VoxelGrid(labels=np.zeros((4, 4, 4), np.uint8), origin=np.zeros(3), pitch=1.0)


TOP = 55.0  # the path from above the parts (a hip) to below them: a seam at height y is TOP - y along it


def _leg(top: float = TOP, bottom: float = -5.0) -> np.ndarray:
    """A leg's path from the hip (top) down, along the tubes' axis."""
    y = np.linspace(top, bottom, 61)
    return np.column_stack([np.full_like(y, 20.0), y, np.full_like(y, 20.0)])


def test_one_shell_has_no_parts():
    assert mesh_parts(_mesh(_tube(0, 50)), _grid()) is None


def test_sleeved_parts_meet_at_the_overlap_centre():
    # thigh 22..50 slid over a shin 0..28: the knee at y 25, half way down the path
    parts = mesh_parts(_mesh(_tube(22, 50), _tube(0, 28, 3.5)), _grid())
    assert parts is not None and parts.count == 2
    path = _leg()
    assert seams_along(parts, path, HEIGHT) == pytest.approx([TOP - 25.0], abs=0.3)
    k = seam_index(parts, path, HEIGHT, 0.6)  # the template's knee is elsewhere: the seam wins
    assert path[k, 1] == pytest.approx(25.0, abs=1.0)


def test_seam_far_from_the_template_joint_is_not_taken():
    parts = mesh_parts(_mesh(_tube(40, 50), _tube(0, 42, 3.5)), _grid())
    path = _leg()
    assert seams_along(parts, path, HEIGHT) == pytest.approx([TOP - 41.0], abs=0.3)
    at = (TOP - 41.0) / 60.0  # its fraction of the path
    assert seam_index(parts, path, HEIGHT, at + SEAM_WINDOW + 0.05) is None
    assert seam_index(parts, path, HEIGHT, at + SEAM_WINDOW - 0.05) is not None


def test_abutting_parts_say_nothing():
    # cut and butted (no overlap): the joint may lie anywhere inside either end
    parts = mesh_parts(_mesh(_tube(25, 50), _tube(0, 24.5, 3.5)), _grid())  # half a voxel apart
    assert len(seams_along(parts, _leg(), HEIGHT)) == 0
    assert seam_index(parts, _leg(), HEIGHT, 0.5) is None


def test_a_short_part_between_two_is_the_joint():
    # a ball or collar 22..30 overlapping the thigh above and the shin below: the joint at its centre
    parts = mesh_parts(_mesh(_tube(29, 50), _tube(22, 30, 4.5), _tube(0, 23, 3.5)), _grid())
    assert seams_along(parts, _leg(), HEIGHT) == pytest.approx([TOP - 26.0], abs=0.3)


def test_a_part_off_the_path_is_ignored():
    # a second leg 30 voxels across, itself in two sleeved parts, must not add seams to this one
    other = [t.apply_translation([30.0, 0, 0]) for t in (_tube(10, 50), _tube(0, 12, 3.5))]
    parts = mesh_parts(_mesh(_tube(22, 50), _tube(0, 28, 3.5), *other), _grid())
    assert seams_along(parts, _leg(), HEIGHT) == pytest.approx([TOP - 25.0], abs=0.3)


def test_seams_move_with_the_grid():
    # the same parts in a grid with another origin and pitch: the same seam, in voxels
    mesh = _mesh(_tube(22, 50), _tube(0, 28, 3.5))
    grid = VoxelGrid(labels=np.zeros((4, 4, 4), np.uint8), origin=np.array([-3.0, 5.0, 1.0]), pitch=0.5)
    parts = mesh_parts(mesh, grid)
    path = (_leg() - grid.origin) / grid.pitch
    assert seams_along(parts, path, HEIGHT / grid.pitch) == pytest.approx([(TOP - 25.0) / grid.pitch], abs=0.6)


@pytest.fixture(scope="module")
def body_fit():
    import autorig_warp as ar

    return ar.fit_rig(ar.data_path("dev00_male_avg_T.ply"), resolution=100, skin=False, fingers=False)


def _place(fit, mesh=None):
    from autorig_warp.place import place_joints

    return place_joints(fit.template, fit.graph, fit.grid, fit.landmarks, fit.chains, mesh=mesh)


def test_one_shell_body_is_placed_bit_for_bit(body_fit):
    a, b = _place(body_fit), _place(body_fit, body_fit.mesh)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.end_sites, b.end_sites, equal_nan=True)


def test_knee_goes_to_the_seam_of_a_two_part_leg(body_fit):
    # the left leg modelled as a thigh sleeved over a shin, meeting 35 % of the
    # way down from the hip (a human's knee is about half way): the knee goes
    # to the seam, the right leg (no parts) stays where it was
    c = body_fit.chains
    plain = _place(body_fit)
    hip, ankle = plain.positions[c.leg_l.upper], plain.positions[c.leg_l.end]
    knee_at = hip + 0.35 * (ankle - hip)
    axis = (ankle - hip) / np.linalg.norm(ankle - hip)
    height = float(np.ptp(body_fit.mesh.vertices[:, 1]))
    r, half = 0.035 * height, 0.015 * height  # tubes as thick as a thigh, overlapping by 0.03 of the height

    def tube(a, b, radius):
        return trimesh.creation.cylinder(radius=radius, segment=[a, b], sections=16)

    parts = _mesh(tube(hip, knee_at + half * axis, r), tube(knee_at - half * axis, ankle, 0.9 * r))
    seamed = _place(body_fit, parts)
    pitch = body_fit.grid.pitch
    assert np.linalg.norm(seamed.positions[c.leg_l.middle] - knee_at) < 2.5 * pitch
    assert np.linalg.norm(plain.positions[c.leg_l.middle] - knee_at) > 4 * pitch  # the test moves it
    assert np.array_equal(seamed.positions[c.leg_r.middle], plain.positions[c.leg_r.middle])


def test_hip_at_the_top_of_the_thigh_part():
    # thigh 22..50 centred at x = z = 20, a path that runs in from a pelvis
    # off to the side: the hip is the thigh's top, centred across it
    from autorig_warp.seams import part_top

    parts = mesh_parts(_mesh(_tube(22, 50), _tube(0, 28, 3.5)), _grid())
    y = np.linspace(60, -5, 66)
    path = np.column_stack([20.0 - 8.0 * np.clip((y - 45) / 15, 0, 1), y, np.full_like(y, 20.0)])
    knee = path[np.argmin(np.abs(y - 25))]
    assert part_top(parts, path, HEIGHT, knee) == pytest.approx([20.0, 50.0, 20.0], abs=0.5)
    # a leg of one part (nothing meets it below) has no thigh part to go by
    whole = mesh_parts(_mesh(_tube(0, 50), _tube(60, 70).apply_translation([30.0, 0, 0])), _grid())
    assert part_top(whole, path, HEIGHT, knee) is None


def test_a_knee_laid_below_an_abutting_seam_does_not_move_the_hip_to_the_shin_top():
    # thigh 30..50 on a shin 8..29.9 on a foot 0..7.9 (abutting: no seam moves the knee); a knee
    # laid at y 27, on the shin, must not make the shin's top the hip ball
    from autorig_warp.seams import part_top

    parts = mesh_parts(_mesh(_tube(30, 50), _tube(8, 29.9, 3.5), _tube(0, 7.9, 3.0)), _grid())
    path = _leg()
    assert part_top(parts, path, HEIGHT, path[np.argmin(np.abs(path[:, 1] - 29.5))]) == pytest.approx([20.0, 50.0, 20.0], abs=0.5)
    assert part_top(parts, path, HEIGHT, path[np.argmin(np.abs(path[:, 1] - 27.0))]) is None


def test_trousers_over_both_legs_are_not_a_thigh():
    # one shell over both thighs (shoes below): its top is not this hip
    from autorig_warp.seams import part_top

    left, right = _tube(22, 50), _tube(22, 50).apply_translation([30.0, 0, 0])
    both = trimesh.util.concatenate([left, right])
    # a triangle across the crotch joins the two legs into one shell
    top_l = int(np.argmax(left.vertices[:, 1]))
    tops_r = len(left.vertices) + np.argsort(-right.vertices[:, 1])[:2]
    faces = np.vstack([both.faces, [[top_l, *tops_r]]])
    trousers = trimesh.Trimesh(both.vertices, faces, process=False)
    parts = mesh_parts(_mesh(trousers, _tube(0, 28, 3.5), _tube(0, 28, 3.5).apply_translation([30.0, 0, 0])), _grid())
    assert parts is not None and parts.count == 3
    assert part_top(parts, _leg(), HEIGHT, np.array([20.0, 25.0, 20.0])) is None
