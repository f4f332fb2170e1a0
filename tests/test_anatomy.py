"""The lower body from the shape: the ankle (anatomy.ankle) and the pelvis
(pelvis.pelvis_shape), on synthetic voxel bodies."""

import numpy as np
import pytest

from autorig_warp.anatomy import ANKLE_GROWTH, ankle, section_area
from autorig_warp.pelvis import pelvis_shape

H = 100  # the synthetic body's height in voxels (floor at y = 0)


def _column(solid, cx, cz, r, y0, y1):
    x, z = np.ogrid[: solid.shape[0], : solid.shape[2]]
    disc = (x + 0.5 - cx) ** 2 + (z + 0.5 - cz) ** 2 <= r * r
    solid[:, y0:y1, :] |= disc[:, None, :]


def _body(*, foot_top=6, foot_len=16, boot=False, gap=True):
    """Two legs (radius 4 shins, radius 6 thighs) on long feet, a pelvis box
    from y = 45 to 60 and a torso column above; facing +Z."""
    solid = np.zeros((60, H, 50), bool)
    legs = (22.0, 38.0)
    for cx in legs:
        _column(solid, cx, 20.0, 4.0 if not boot else 7.0, foot_top, 25)
        _column(solid, cx, 20.0, 6.0 if gap else 9.0, 25, 46)
        solid[int(cx) - 4:int(cx) + 4, 0:foot_top, 15:15 + foot_len] = True  # the foot, forward (+Z)
    solid[14:46, 45:60, 12:28] = True  # the pelvis
    _column(solid, 30.0, 20.0, 9.0, 60, H)
    return solid, legs


def _leg_path(cx, top=52, foot_top=6, foot_len=16):
    """The path a skeleton takes down one leg: from the pelvis straight down
    the leg's axis, then forward along the foot."""
    down = np.array([[cx, y + 0.5, 20.5] for y in range(top, 2, -1)])
    forward = np.array([[cx, 2.5, z + 0.5] for z in range(21, 15 + foot_len)])
    return np.vstack([down, forward])


def test_ankle_at_the_top_of_the_foot():
    solid, legs = _body()
    found = ankle(solid, H, _leg_path(legs[0]))
    assert found is not None
    j, point = found
    # the foot's slices are far more than ANKLE_GROWTH times the shin's: the
    # ankle is at the foot's top slice, on the path
    assert 5.0 <= point[1] <= 7.0
    assert point[0] == pytest.approx(legs[0]) and point[2] == pytest.approx(20.5)
    path = _leg_path(legs[0])
    assert path[j, 1] <= point[1] <= path[j - 1, 1]


def test_ankle_follows_a_taller_foot():
    solid, legs = _body(foot_top=8)
    _, point = ankle(solid, H, _leg_path(legs[0], foot_top=8))
    assert 7.0 <= point[1] <= 9.0


def test_ankle_silent_without_a_foot_or_for_a_boot():
    # a leg as thick all the way down (no foot): no growth, the prior stays
    solid = np.zeros((40, H, 40), bool)
    _column(solid, 20.0, 20.0, 5.0, 0, 60)
    path = np.array([[20.0, y + 0.5, 20.5] for y in range(55, 0, -1)])
    assert ankle(solid, H, path) is None
    # a boot up to 20 % of the height: the growth is above ANKLE_RANGE
    solid = np.zeros((40, H, 40), bool)
    _column(solid, 20.0, 20.0, 3.0, 20, 60)
    _column(solid, 20.0, 20.0, 8.0, 0, 20)
    assert ankle(solid, H, path) is None
    # too short a path
    assert ankle(solid, H, path[:2]) is None


def test_section_area_outside_is_zero():
    solid, legs = _body()
    assert section_area(solid, [0.5, 50.5, 0.5]) == 0
    assert section_area(solid, [legs[0], 10.5, 20.5]) == np.count_nonzero(solid[15:30, 10, :])
    assert ANKLE_GROWTH > 1


def test_pelvis_crotch_thighs_and_widest():
    solid, legs = _body()
    shape = pelvis_shape(solid, H, _leg_path(legs[0]), _leg_path(legs[1]))
    assert shape is not None
    assert shape.crotch == 45  # the pelvis box's lowest slice
    assert shape.thigh_l[0] == pytest.approx(legs[0], abs=0.01)
    assert shape.thigh_r[0] == pytest.approx(legs[1], abs=0.01)
    assert shape.thigh_l[1] == pytest.approx(20.0, abs=0.01)
    assert 45 <= shape.widest <= 60  # in the box (every slice of it is as wide)


def test_pelvis_moves_with_the_body():
    solid, legs = _body()
    a = pelvis_shape(solid, H, _leg_path(legs[0]), _leg_path(legs[1]))
    big = np.zeros((70, H + 5, 60), bool)
    big[4:64, 5:, 3:53] = solid
    shift = np.array([4.0, 5.0, 3.0])
    b = pelvis_shape(big, H, _leg_path(legs[0]) + shift, _leg_path(legs[1]) + shift)
    assert b.crotch == a.crotch + 5 and b.widest == a.widest + 5
    assert np.allclose(b.thigh_l, a.thigh_l + shift[[0, 2]])


def test_pelvis_silent_when_the_legs_do_not_part():
    # one column for both legs (legs fused to the floor): no crotch
    solid = np.zeros((60, H, 50), bool)
    solid[14:46, 0:60, 12:28] = True
    _column(solid, 30.0, 20.0, 9.0, 60, H)
    paths = [np.array([[cx, y + 0.5, 20.5] for y in range(52, 2, -1)]) for cx in (22.0, 38.0)]
    assert pelvis_shape(solid, H, *paths) is None
    # a path that leaves the solid
    solid, legs = _body()
    off = _leg_path(legs[0]) + [0.0, 0.0, 25.0]
    assert pelvis_shape(solid, H, off, _leg_path(legs[1])) is None


def test_pelvis_ignores_knees_that_touch():
    # thighs apart below the pelvis, knees touching lower down: the crotch
    # is still the pelvis's lowest slice
    solid, legs = _body()
    solid[22:39, 22:26, 17:24] = True  # a bridge between the knees
    shape = pelvis_shape(solid, H, _leg_path(legs[0]), _leg_path(legs[1]))
    assert shape is not None and shape.crotch == 45


def test_pelvis_silent_when_the_thighs_touch_just_below_the_crotch():
    # apart at the pelvis's lowest slice, touching again where the thighs are read (3 % lower):
    # one piece for both is no thigh centre (both hips would get one X)
    solid, legs = _body()
    solid[22:39, 41:44, 17:24] = True
    assert pelvis_shape(solid, H, _leg_path(legs[0]), _leg_path(legs[1])) is None


# --- on the bundled artist characters (autorig_warp/data/real) --------------------------

@pytest.mark.parametrize("name, height", [("RiggedFigure", 1.44992), ("MaleBaseMesh", 1.944589)])
def test_artists_feet_and_hips_follow_the_shape(name, height):
    import autorig_warp as ar
    from autorig_warp.data import data_path
    from autorig_warp.evaluate import evaluate_roles

    real = data_path().parent / "real"
    result = ar.fit_rig(real / f"{name}.ply", fingers=False, skin=False)
    err = evaluate_roles(result.rig_in_file_frame(), ar.load_rig(real / f"{name}.json"), height=height)
    # measured: feet 1.2 / 0.6 % (by the template's bone lengths 2.8-3.0 / 1.4-2.1), hips 3.2 / 3.3 %
    # (RiggedFigure's 6.4-6.6 at the skeleton junction's offset)
    for side in "lr":
        assert err[f"foot_{side}"] < 1.6, err
        assert err[f"hip_{side}"] < 3.8, err
