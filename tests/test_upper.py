"""The upper-body pass (autorig_warp.upper): shoulders and head from the shape."""

import json

import numpy as np

import autorig_warp as ar
from autorig_warp.data import data_path
from autorig_warp.evaluate import evaluate_roles
from autorig_warp.upper_shape import head_base, outside_share, section_areas, shoulder_inside

H = 100.0  # the synthetic bodies' height in voxels
REAL = data_path().parent / "real"  # the bundled artist characters


def column(neck_radius: float, head_radius, neck=(60, 70), head_top=90) -> tuple:
    """A torso block, a round neck and a head on it, in a (40, 100, 40)
    grid; ``head_radius(y)`` gives the head's radius at each height. Returns
    the solid and the path up its middle (voxel centres)."""
    solid = np.zeros((40, 100, 40), bool)
    x, z = np.meshgrid(np.arange(40) + 0.5, np.arange(40) + 0.5, indexing="ij")
    r = np.hypot(x - 20, z - 20)
    solid[5:35, 30:neck[0], 10:30] = True
    for y in range(neck[0], neck[1]):
        solid[:, y, :] = r <= neck_radius
    for y in range(neck[1], head_top):
        solid[:, y, :] = r <= head_radius(y)
    path = np.column_stack([np.full(60, 20.0), np.arange(30, 90) + 0.5, np.full(60, 20.0)])
    return solid, path


def test_head_on_a_thin_neck_goes_to_the_head_base():
    solid, path = column(3, lambda y: 12)  # a toon's head on a neck tube
    k = int(np.flatnonzero(path[:, 1] == 61.5)[0])  # the narrowest point, low in the tube
    b = head_base(solid, H, path, k)
    assert b is not None and path[b, 1] == 70.5  # the head's lowest slice


def test_head_on_a_widening_neck_stays():
    # a human neck: the cross-section grows gradually into the jaw
    solid, path = column(4, lambda y: 4 + 0.25 * (y - 70))
    k = int(np.flatnonzero(path[:, 1] == 65.5)[0])
    assert head_base(solid, H, path, k) is None


def test_head_base_outside_the_solid_is_silent():
    solid, path = column(3, lambda y: 12)
    off = path + [15.0, 0, 15.0]  # a path in the empty corner of the grid
    assert head_base(solid, H, off, 5) is None


def test_section_areas():
    solid, path = column(3, lambda y: 12)
    a = section_areas(solid, path[[0, 35, 45]], 30)
    assert a[0] == 30 * 20  # the torso block
    assert a[1] == np.count_nonzero(solid[:, 65, :])  # the neck disc
    assert a[2] > 10 * a[1]  # the head
    assert section_areas(solid, np.array([[1.0, 1.0, 1.0]]), 5)[0] == 0  # outside


def arm() -> tuple:
    """A horizontal arm tube (radius 3) along +X at y = z = 20, from a block."""
    solid = np.zeros((60, 40, 40), bool)
    y, z = np.meshgrid(np.arange(40) + 0.5, np.arange(40) + 0.5, indexing="ij")
    solid[:, (np.hypot(y - 20, z - 20) <= 3)] = True
    solid[:15, 5:35, 10:30] = True  # the torso
    path = np.column_stack([np.arange(5, 55) + 0.5, np.full(50, 20.5), np.full(50, 20.5)])
    return solid, path


def test_shoulder_outside_the_arm_goes_onto_its_skeleton():
    solid, path = arm()
    elbow = np.array([40.5, 20.5, 20.5])
    high = np.array([18.3, 30.5, 20.5])  # above the arm: the bone leaves the solid
    assert outside_share(solid, high, elbow) > 0.2
    new = shoulder_inside(solid, H, path, high, elbow)
    assert new is not None and np.allclose(new, [18.3, 20.5, 20.5])  # the nearest point of the path
    assert outside_share(solid, new, elbow) == 0


def test_shoulder_above_a_torso_goes_out_to_the_arm_root():
    # a robot's thin arm (radius 2) out of a wide torso block (x < 30): the
    # template's shoulder lands above the torso's corner, the bone to the
    # elbow leaves the body; the joint goes where the arm leaves the torso
    solid = np.zeros((90, 60, 40), bool)
    y, z = np.meshgrid(np.arange(60) + 0.5, np.arange(40) + 0.5, indexing="ij")
    solid[30:, np.hypot(y - 30, z - 20) <= 2] = True
    solid[:30, 10:40, 5:35] = True
    path = np.column_stack([np.arange(15, 88) + 0.5, np.full(73, 30.5), np.full(73, 20.5)])
    shoulder, elbow = np.array([26.5, 41.5, 20.5]), np.array([60.5, 30.5, 20.5])
    assert outside_share(solid, shoulder, elbow) > 0.2
    new = shoulder_inside(solid, H, path, shoulder, elbow)
    assert new is not None and 29.5 <= new[0] <= 32.5 and np.allclose(new[1:], [30.5, 20.5])


def test_shoulder_inside_already_stays():
    solid, path = arm()
    assert shoulder_inside(solid, H, path, np.array([18.5, 21.0, 20.5]), np.array([40.5, 20.5, 20.5])) is None


def test_outside_share():
    solid, _ = arm()
    assert outside_share(solid, np.array([20.5, 20.5, 20.5]), np.array([50.5, 20.5, 20.5])) == 0
    assert outside_share(solid, np.array([20.5, 39.0, 20.5]), np.array([50.5, 39.0, 20.5])) == 1


def test_anny_body_shoulders_and_head_depth_only():
    """On a human body the head-base and elbow readings are silent and the
    upper-arm bones are inside: the pass only moves the clavicles across,
    as one, to be symmetric about the spine, turns the shoulders down about
    them with the A pose's arms, and moves the head joint in depth (what
    hangs off the head goes with it)."""
    from autorig_warp.chains import find_chains
    from autorig_warp.place import place_joints
    from autorig_warp.upper import refine_upper

    result = ar.fit_rig(data_path("dev08_male_avg_A.ply"), skin=False, fingers=False)
    template = result.template
    c = find_chains(template)
    placed = place_joints(template, result.graph, result.grid, result.landmarks, c)
    again = refine_upper(placed, template, result.graph, result.grid, result.landmarks, c)
    assert np.allclose(again.positions, result.rig.positions)  # the pipeline runs this pass
    moved = [j for limb in (c.arm_l, c.arm_r) for j in (*limb.base, limb.upper, *limb.between)]
    moved += [int(j) for j in template.subtree(c.head)]
    assert np.allclose(again.positions[c.head, :2], placed.positions[c.head, :2])
    rest = ~np.isin(np.arange(len(template)), moved)
    assert np.allclose(again.positions[rest], placed.positions[rest])
    d = again.positions - placed.positions
    for limb in (c.arm_l, c.arm_r):
        # the clavicle across with the other side's; the shoulder turned down about it (an A pose), depth kept
        pivot = limb.base[0]
        assert np.allclose(d[limb.upper, 2], 0) and d[limb.upper, 1] < 0
        r = [np.linalg.norm((p.positions[limb.upper] - p.positions[pivot])[:2]) for p in (placed, again)]
        assert abs(r[0] - r[1]) < 1e-9
    clav = [c.arm_l.base[0], c.arm_r.base[0]]
    assert np.allclose(d[clav, 1:], 0) and abs(d[clav[0], 0] - d[clav[1], 0]) < 1e-12  # across, one shift


def test_artist_figure_shoulders_and_head():
    """RiggedFigure (bundled, CC-BY-4.0): its box head's corners held the
    template-offset shoulders (8.3 / 8.2 % of the height off the artist's
    joints) and its neck tube the head joint (4.6 % low)."""
    path = REAL / "RiggedFigure.json"
    meta = json.loads(path.read_text())
    result = ar.fit_rig(REAL / "RiggedFigure.ply", skin=False)
    err = evaluate_roles(result.rig_in_file_frame(), ar.load_rig(path), height=float(meta["height"]))
    assert err["head"] < 1.5
    assert err["shoulder_l"] < 4.0 and err["shoulder_r"] < 4.0
    # the clavicles came along with the shoulders: inside the torso, below the head joint
    from autorig_warp.chains import find_chains
    from autorig_warp.paths import to_grid

    c = find_chains(result.template)
    clav = to_grid(result.rig.positions[[*c.arm_l.base, *c.arm_r.base]], result.grid)
    assert result.grid.solid[tuple(np.floor(clav).astype(int).T)].all()
    assert (clav[:, 1] < to_grid(result.rig.positions[[c.head]], result.grid)[0, 1] - 5).all()


def rigid_arm(upper_r: float, fore_r: float, joint: int = 40) -> tuple:
    """An arm along +X at y = z = 20 of radius ``upper_r`` up to x =
    ``joint`` and ``fore_r`` beyond (a robot's sleeve), and its path."""
    solid = np.zeros((100, 40, 40), bool)
    y, z = np.meshgrid(np.arange(40) + 0.5, np.arange(40) + 0.5, indexing="ij")
    d = np.hypot(y - 20, z - 20)
    solid[10:joint] = d <= upper_r
    solid[joint:95] = d <= fore_r
    path = np.column_stack([np.arange(10, 95) + 0.5, np.full(85, 20.5), np.full(85, 20.5)])
    return solid, path


def test_elbow_at_the_step_into_a_thicker_forearm():
    from autorig_warp.upper_shape import elbow_step

    # a short upper arm: the template's elbow (0.38 of the chain) would be at x = 42.3
    solid, path = rigid_arm(2.0, 5.0, joint=32)
    k = elbow_step(solid, H, path, 0.38)
    assert k is not None and 32 <= path[k, 0] <= 36  # just inside the sleeve
    solid, path = rigid_arm(5.0, 2.0, joint=50)  # a thick upper arm into a thin forearm: the upper part's end
    k = elbow_step(solid, H, path, 0.38)
    assert k is not None and 46 <= path[k, 0] <= 50


def test_elbow_of_an_even_arm_is_silent():
    from autorig_warp.upper_shape import elbow_step

    solid, path = rigid_arm(4.0, 4.0)
    assert elbow_step(solid, H, path, 0.38) is None
    solid, path = rigid_arm(4.0, 5.0)  # a human's forearm a little thicker: no step
    assert elbow_step(solid, H, path, 0.38) is None
    assert elbow_step(solid, H, path[:4], 0.38) is None  # too short to read


def test_radius_is_euclidean():
    from autorig_warp.upper_shape import thickness_along

    solid, path = rigid_arm(3.0, 3.0)
    r = thickness_along(solid, H, path[20:30])
    empty = np.argwhere(~solid[30:40])  # brute force: the nearest empty voxel of the slab about the points
    brute = np.linalg.norm(empty + [30, 0, 0] - np.floor(path[20:30])[:, None], axis=2).min(axis=1)
    assert np.allclose(r, brute) and np.allclose(r, np.sqrt(8))  # a radius-3 disc: the corner (2, 2) away
    assert thickness_along(np.ones((5, 5, 5), bool), H, np.array([[2.5, 2.5, 2.5]]))[0] == 3  # the grid's edge


def test_girdle_turns_a_third_of_the_arm():
    from autorig_warp.upper import GIRDLE_SHARE, girdle_turn

    t_s, t_e = np.array([10.0, 50, 0]), np.array([30.0, 50, 0])  # the template's arm, horizontal
    down = np.array([10.0, 50, 0]) + 20 * np.array([np.cos(np.pi / 4), -np.sin(np.pi / 4), 0])
    assert np.isclose(girdle_turn(t_s, down, t_s, t_e), GIRDLE_SHARE * np.pi / 4)
    assert np.isclose(GIRDLE_SHARE, 1 / 3)
    assert girdle_turn(t_s, t_e, t_s, t_e) == 0
    left = np.array([-10.0, 50, 0]), np.array([-30.0, 50, 0])  # the other side: the same, mirrored
    assert girdle_turn(*left, t_s, t_e) == 0
    up = np.array([10.0, 50, 0]) + 20 * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6), 0])
    assert girdle_turn(t_s, up, t_s, t_e) < 0


def test_rig_with_neck_chain_and_eyes():
    """The bundled anny rig (three neck joints, eyes below a head that keeps
    no crown end site): every joint finite, the neck joints in order between
    the first neck joint and the head."""
    from autorig_warp.chains import find_chains
    from autorig_warp.io.rig import load_rig

    template = load_rig(data_path("template_rig.json"), rig="anny")
    result = ar.fit_rig(data_path("dev08_male_avg_A.ply"), template, skin=False, fingers=False)
    rig = result.rig  # its head moves in depth
    assert np.isfinite(rig.positions).all()
    c = find_chains(template)
    assert len(c.neck) >= 2
    ys = rig.positions[[*c.neck, c.head], 1]
    assert np.all(np.diff(ys) > 0)  # up the neck to the head
