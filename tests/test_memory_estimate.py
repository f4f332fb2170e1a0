"""The memory estimate's volume and area (autorig_warp.memory._volume_and_area)
on shapes whose answer is known."""

import numpy as np
import pytest
import trimesh

from autorig_warp import memory
from autorig_warp.types import Mesh


def _mesh(tm, offset=(0.0, 0.0, 0.0)) -> Mesh:
    return Mesh(vertices=np.asarray(tm.vertices, np.float64) + offset, faces=np.asarray(tm.faces, np.int64))


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (1e6, -2e6, 3e6)])
def test_box_volume_and_area_exact_far_from_the_origin(offset):
    volume, area = memory._volume_and_area(_mesh(trimesh.creation.box(extents=(1.0, 2.0, 3.0)), offset))
    assert volume == pytest.approx(6.0, rel=1e-9) and area == pytest.approx(22.0, rel=1e-9)


def test_winding_does_not_change_the_sign_and_matches_trimesh():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.7)
    flipped = Mesh(vertices=np.asarray(sphere.vertices), faces=np.asarray(sphere.faces)[:, ::-1].copy())
    v1, a1 = memory._volume_and_area(_mesh(sphere))
    v2, a2 = memory._volume_and_area(flipped)
    assert v1 == pytest.approx(sphere.volume, rel=1e-12) and a1 == pytest.approx(sphere.area, rel=1e-12)
    assert (v2, a2) == pytest.approx((v1, a1), rel=1e-12)


def test_no_faces_is_nothing():
    empty = Mesh(vertices=np.zeros((3, 3)), faces=np.zeros((0, 3), np.int64))
    assert memory._volume_and_area(empty) == (0.0, 0.0)
