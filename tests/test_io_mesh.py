"""Tests of autorig_warp.io.mesh: checks and messages first, then formats,
multi-part scenes, glTF skinning, and the bundled bodies."""

import base64
import json
import struct

import numpy as np
import pytest
import trimesh

from autorig_warp.data import data_path
from autorig_warp.errors import InputError
from autorig_warp.io.mesh import SUFFIXES, UP_AXES, load_mesh, mesh_from_arrays

TRI = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
# a triangle with extent on every axis, for tests that turn the up axis
SLANT = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, 0.0], [0.0, 2.0, 3.0]])


def _box(extents=(1.0, 2.0, 0.5), at=(0.0, 0.0, 0.0)):
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(at)
    return box


# ---------------------------------------------------------------------------
# mesh_from_arrays: every check, with its message


def test_arrays_one_triangle():
    m = mesh_from_arrays(TRI, [[0, 1, 2]], name="tri")
    assert m.name == "tri"
    assert m.vertices.shape == (3, 3) and m.faces.dtype == np.int64
    np.testing.assert_array_equal(m.to_source, np.eye(3))
    assert m.height == 2.0


def test_arrays_caller_arrays_untouched():
    verts, faces = SLANT.copy(), np.array([[0, 1, 2]])
    m = mesh_from_arrays(verts, faces, up="z")
    np.testing.assert_array_equal(verts, SLANT)
    np.testing.assert_array_equal(faces, [[0, 1, 2]])
    assert not np.shares_memory(m.vertices, verts)


@pytest.mark.parametrize(
    "verts, faces, message",
    [
        (TRI, np.zeros((0, 3), int), "tri: no triangles (the mesh has 3 vertices and no faces)"),
        (TRI, [], "tri: no triangles"),
        (TRI[:, :2], [[0, 1, 2]], "tri: vertices must have shape (n, 3), got (3, 2)"),
        (TRI, [[0, 1, 2, 0]], "tri: faces must have shape (m, 3) (triangles), got (1, 4)"),
        (TRI, [[0.0, 1.0, 2.0]], "tri: faces must hold integer vertex indices, got dtype float64"),
        (TRI, [[0, 1, 3]], "tri: face indices must lie in [0, 3), got [0, 3]"),
        (TRI, [[-1, 1, 2]], "tri: face indices must lie in [0, 3), got [-1, 2]"),
        ([[0, 0, 0], [0, 0, 0], [0, 0, 0]], [[0, 1, 2]], "tri: zero extent: all 3 used vertices coincide at [0.0, 0.0, 0.0]"),
        ([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 1, 2]], "tri: zero height along the up axis ('y'): the mesh is flat"),
        ([["a", 0, 0]], [[0, 0, 0]], "tri: vertices must be an (n, 3) array of numbers, got list"),
    ],
)
def test_arrays_bad_input(verts, faces, message):
    with pytest.raises(InputError) as err:
        mesh_from_arrays(verts, faces, name="tri")
    assert message in str(err.value)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_arrays_non_finite(bad):
    verts = TRI.copy()
    verts[1, 2] = bad
    with pytest.raises(InputError, match=r"tri: 1 vertices have NaN or infinite coordinates \(first: vertex 1 ="):
        mesh_from_arrays(verts, [[0, 1, 2]], name="tri")


def test_arrays_flat_far_from_origin_is_flat():
    # float noise of a flat mesh at 1e6 must not count as height
    verts = np.array([[1e6, 5.0, 0.0], [1e6 + 1, 5.0 + 1e-10, 0.0], [1e6, 5.0, 1.0]])
    with pytest.raises(InputError, match="zero height"):
        mesh_from_arrays(verts, [[0, 1, 2]])


def test_arrays_unused_vertices_do_not_count_for_extent():
    verts = np.vstack([np.zeros((3, 3)), [[0.0, 9.0, 0.0]]])
    with pytest.raises(InputError, match="zero extent"):
        mesh_from_arrays(verts, [[0, 1, 2]], name="tri")


@pytest.mark.parametrize("up", ["w", "", "xy", None, 1, "+w"])
def test_bad_up(up):
    with pytest.raises(InputError) as err:
        mesh_from_arrays(TRI, [[0, 1, 2]], up=up)
    assert str(err.value) == f"up must be one of y, -y, z, -z, x, -x (optionally with '+'), got {up!r}"


AXIS = {"x": [1, 0, 0], "y": [0, 1, 0], "z": [0, 0, 1]}


@pytest.mark.parametrize("up", UP_AXES + ("+z", "Y", " -X "))
def test_up_rotates_source_up_to_plus_y(up):
    key = up.strip().lower().lstrip("+")
    src_up = np.array(AXIS[key[-1]], float) * (-1 if key.startswith("-") else 1)
    # a thin spike along the source up axis, on a triangle base
    verts = np.array([[0.0, 0, 0], [0.1, 0.1, 0.1], [0.0, 0.1, 0.0]]) + np.outer([0, 0, 1], src_up) * 3
    m = mesh_from_arrays(verts, [[0, 1, 2]], up=up)
    rot = m.to_source.T
    assert np.isclose(np.linalg.det(rot), 1.0), "must be a proper rotation, not a mirror"
    np.testing.assert_allclose(rot @ src_up, [0, 1, 0], atol=1e-12)
    # to_source takes canonical coordinates back to the file's
    np.testing.assert_allclose(m.vertices @ m.to_source.T, verts, atol=1e-12)


def test_up_z_keeps_x_and_turns_minus_y_front_to_plus_z():
    # Blender-style Z-up: front is -Y; the canonical frame faces +Z, left is +X
    rot = mesh_from_arrays(SLANT, [[0, 1, 2]], up="z").to_source.T
    np.testing.assert_allclose(rot @ [1, 0, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(rot @ [0, -1, 0], [0, 0, 1], atol=1e-12)


# ---------------------------------------------------------------------------
# load_mesh: file errors


def test_missing_file(tmp_path):
    path = tmp_path / "nope.ply"
    with pytest.raises(InputError) as err:
        load_mesh(path)
    assert str(err.value) == f"{path}: no such file"


def test_directory_is_not_a_file(tmp_path):
    folder = tmp_path / "d.obj"
    folder.mkdir()
    with pytest.raises(InputError, match=r"d\.obj: not a file"):
        load_mesh(folder)


def test_unknown_format(tmp_path):
    path = tmp_path / "body.xyz"
    path.write_text("0 0 0\n")
    with pytest.raises(InputError) as err:
        load_mesh(path)
    assert str(err.value) == f"{path}: unknown mesh format '.xyz'; expected one of {', '.join(SUFFIXES)}"


def test_bad_up_before_reading(tmp_path):
    # the argument is checked first, even when the file is missing
    with pytest.raises(InputError, match="up must be one of"):
        load_mesh(tmp_path / "nope.ply", up="q")


def test_corrupt_file(tmp_path):
    path = tmp_path / "broken.ply"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\nend_header\n\x00\x01")
    with pytest.raises(InputError, match=r"broken\.ply: could not read as PLY: "):
        load_mesh(path)


def test_corrupt_glb(tmp_path):
    path = tmp_path / "broken.glb"
    path.write_bytes(b"glTF\x02\x00\x00\x00garbage")
    with pytest.raises(InputError, match=r"broken\.glb: could not read as GLB"):
        load_mesh(path)


def test_points_only_has_no_triangles(tmp_path):
    path = tmp_path / "points.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((20, 3))).export(path)
    with pytest.raises(InputError) as err:
        load_mesh(path)
    assert str(err.value) == f"{path}: no triangles in the file (expected a triangle or polygon mesh)"


def test_obj_with_nan(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n")
    with pytest.raises(InputError, match=r"nan\.obj: 1 vertices have NaN or infinite coordinates"):
        load_mesh(path)


def test_flat_file_says_pass_up(tmp_path):
    path = tmp_path / "floor.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 0 1\nf 1 2 3\n")
    with pytest.raises(InputError) as err:
        load_mesh(path)
    assert str(err.value).startswith(f"{path}: zero height along the up axis ('y')")
    assert "or pass the right up=" in str(err.value)
    # the same file stood up by its real up axis loads
    assert load_mesh(path, up="z").height == 1.0


# ---------------------------------------------------------------------------
# formats written by trimesh


@pytest.mark.parametrize(
    "suffix, kwargs",
    [(".obj", {}), (".ply", {"encoding": "ascii"}), (".ply", {"encoding": "binary"}), (".stl", {}), (".off", {}), (".glb", {})],
)
def test_formats_round_trip(tmp_path, suffix, kwargs):
    box = _box(at=(0.5, 1.0, -0.25))
    path = tmp_path / f"box{suffix}"
    box.export(path, **kwargs)
    m = load_mesh(path)
    assert m.name == path.name
    assert len(m.faces) == 12
    np.testing.assert_allclose(m.bounds, box.bounds, atol=1e-6)
    assert m.height == pytest.approx(2.0)


def test_ply_ascii_and_binary_agree(tmp_path):
    box = _box()
    box.export(tmp_path / "a.ply", encoding="ascii")
    box.export(tmp_path / "b.ply", encoding="binary")
    a, b = load_mesh(tmp_path / "a.ply"), load_mesh(tmp_path / "b.ply")
    np.testing.assert_allclose(a.vertices, b.vertices, atol=1e-6)
    np.testing.assert_array_equal(a.faces, b.faces)


def test_up_z_on_a_file(tmp_path):
    box = _box(extents=(1.0, 0.5, 3.0))
    box.export(tmp_path / "zup.stl")
    m = load_mesh(tmp_path / "zup.stl", up="z")
    assert m.height == pytest.approx(3.0)
    back = m.vertices @ m.to_source.T
    np.testing.assert_allclose([back.min(0), back.max(0)], box.bounds, atol=1e-6)


def test_multi_part_scene_applies_node_transforms(tmp_path):
    scene = trimesh.Scene()
    turn = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1])
    turn[:3, 3] = [3.0, 0.0, 0.0]
    scene.add_geometry(_box(), node_name="a")
    scene.add_geometry(_box(extents=(1.0, 4.0, 1.0)), node_name="b", transform=turn)
    child = trimesh.transformations.translation_matrix([0.0, 5.0, 0.0])
    scene.add_geometry(_box(extents=(0.2, 0.2, 0.2)), node_name="c", parent_node_name="b", transform=child)
    path = tmp_path / "parts.glb"
    scene.export(path)
    m = load_mesh(path)
    assert len(m.faces) == 36
    np.testing.assert_allclose(m.bounds, scene.bounds, atol=1e-6)
    # the rotated part lies along X: the scene is 4 wide there, not 1
    assert m.bounds[1, 0] - m.bounds[0, 0] > 4.0


# ---------------------------------------------------------------------------
# glTF skinning (spec §3.7.3: a skinned mesh node's own transform is ignored)

TETRA = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float32)
TETRA_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.uint16)


def _trs(t=(0, 0, 0), angle=0.0, axis=(0, 1, 0)):
    m = trimesh.transformations.rotation_matrix(angle, axis)
    m[:3, 3] = t
    return m


def _quat_xyzw(angle, axis):
    w, x, y, z = trimesh.transformations.quaternion_about_axis(angle, axis)
    return [x, y, z, w]


def _write_skinned(path, ibm, *, j1_angle=0.3, kind="glb"):
    """A glTF with: Armature -> J0 -> J1 -> Rigid (mesh 1); Armature -> Body
    (mesh 0, skinned by joints J0, J1, its own node turned and moved)."""
    pos = TETRA.tobytes()
    idx = TETRA_FACES.tobytes() + b"\x00" * (-len(TETRA_FACES.tobytes()) % 4)
    joints = np.zeros((4, 4), np.uint8).tobytes()
    weights = np.tile(np.array([1.0, 0, 0, 0], np.float32), (4, 1)).tobytes()
    mats = np.ascontiguousarray(np.stack(ibm).transpose(0, 2, 1), dtype=np.float32).tobytes()  # column-major
    blob, views = b"", []
    for chunk in (pos, idx, joints, weights, mats):
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(chunk)})
        blob += chunk
    views[1]["byteLength"] = TETRA_FACES.nbytes
    header = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"name": "Armature", "translation": [0.0, 0.5, 0.0], "children": [1, 3]},
            {"name": "J0", "translation": [0.0, 1.0, 0.0], "children": [2]},
            {"name": "J1", "translation": [0.0, 1.0, 0.0], "rotation": _quat_xyzw(j1_angle, [0, 0, 1]), "children": [4]},
            {"name": "Body", "mesh": 0, "skin": 0, "translation": [5.0, 0.0, 0.0], "rotation": _quat_xyzw(1.0, [0, 1, 0])},
            {"name": "Rigid", "mesh": 1, "translation": [0.0, 2.0, 0.0]},
        ],
        "skins": [{"joints": [1, 2], "inverseBindMatrices": 4}],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 2, "WEIGHTS_0": 3}, "indices": 1}]},
            {"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 1]},
            {"bufferView": 1, "componentType": 5123, "count": 12, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5121, "count": 4, "type": "VEC4"},
            {"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC4"},
            {"bufferView": 4, "componentType": 5126, "count": 2, "type": "MAT4"},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    if kind == "glb":
        text = json.dumps(header).encode()
        text += b" " * (-len(text) % 4)
        blob += b"\x00" * (-len(blob) % 4)
        body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\x00") + blob
        path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    elif kind == "datauri":
        header["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
        path.write_text(json.dumps(header))
    else:
        (path.parent / "skin.bin").write_bytes(blob)
        header["buffers"][0]["uri"] = "skin.bin"
        path.write_text(json.dumps(header))
    return _globals(j1_angle)


def _apply(m, v):
    return np.asarray(v, float) @ m[:3, :3].T + m[:3, 3]


def _same_points(a, b):
    # same multiset of points, whatever order the parts come in
    a, b = np.round(a, 6) + 0.0, np.round(b, 6) + 0.0
    a = a[np.lexsort(a.T[::-1])]
    b = b[np.lexsort(b.T[::-1])]
    np.testing.assert_allclose(a, b, atol=1e-5)


def _globals(j1_angle=0.3):
    """Global transforms of the nodes :func:`_write_skinned` writes."""
    arm = _trs((0, 0.5, 0))
    g_j0 = arm @ _trs((0, 1, 0))
    g_j1 = g_j0 @ _trs((0, 1, 0), j1_angle, (0, 0, 1))
    g_body = arm @ _trs((5, 0, 0), 1.0, (0, 1, 0))
    return {"J0": g_j0, "J1": g_j1, "Body": g_body, "Rigid": g_j1 @ _trs((0, 2, 0))}


@pytest.mark.parametrize("kind, suffix", [("glb", ".glb"), ("datauri", ".gltf"), ("file", ".gltf")])
def test_skinned_node_transform_ignored(tmp_path, kind, suffix):
    # bind pose with G_j @ IBM_j = I (a Blender export): vertices as stored
    g = _globals()
    path = tmp_path / f"skinned{suffix}"
    _write_skinned(path, [np.linalg.inv(g["J0"]), np.linalg.inv(g["J1"])], kind=kind)
    m = load_mesh(path)
    assert len(m.faces) == 8
    _same_points(m.vertices, np.vstack([TETRA, _apply(g["Rigid"], TETRA)]))
    # what a loader applying the node transform would give is different
    assert not np.allclose(_apply(g["Body"], TETRA), TETRA, atol=0.1)


def test_skinned_with_common_skin_matrix(tmp_path):
    # bind pose with G_j @ IBM_j = G_body (the Khronos samples): the node's transform
    g = _globals()
    _write_skinned(tmp_path / "s.glb", [np.linalg.inv(g["J0"]) @ g["Body"], np.linalg.inv(g["J1"]) @ g["Body"]])
    m = load_mesh(tmp_path / "s.glb")
    _same_points(m.vertices, np.vstack([_apply(g["Body"], TETRA), _apply(g["Rigid"], TETRA)]))


def test_stored_pose_not_bind_pose_reposes_rigid_parts(tmp_path):
    # J1 was bound at angle 0 but is stored turned by 0.3: the model is posed in
    # its bind pose, anchored at the top joint J0, and the rigid part under J1
    # keeps its offset to J1 in that pose
    bind = _globals(j1_angle=0.0)
    g_j0, bind_j1 = bind["J0"], bind["J1"]
    path = tmp_path / "posed.glb"
    g = _write_skinned(path, [np.linalg.inv(g_j0), np.linalg.inv(bind_j1)], j1_angle=0.3)
    m = load_mesh(path)
    rigid_bind = bind_j1 @ np.linalg.inv(g["J1"]) @ g["Rigid"]
    _same_points(m.vertices, np.vstack([TETRA, _apply(rigid_bind, TETRA)]))


def test_skin_without_inverse_bind_matrices_is_identity(tmp_path):
    path = tmp_path / "noibm.gltf"
    g = _write_skinned(path, [np.eye(4), np.eye(4)], kind="datauri")
    g_j0 = g["J0"]
    header = json.loads(path.read_text())
    del header["skins"][0]["inverseBindMatrices"]
    path.write_text(json.dumps(header))
    m = load_mesh(path)
    # IBM = I: C = G_J0, and J1's bind is G_J0 as well
    rigid = g_j0 @ np.linalg.inv(g["J1"]) @ g["Rigid"]
    _same_points(m.vertices, np.vstack([_apply(g_j0, TETRA), _apply(rigid, TETRA)]))


# ---------------------------------------------------------------------------
# the bundled bodies


def test_bundled_body():
    m = load_mesh(data_path("dev00_male_avg_T.ply"))
    meta = json.loads(data_path("dev00_male_avg_T.json").read_text())
    assert m.vertices.shape == (13348, 3) and m.faces.shape == (26692, 3)
    assert m.name == "dev00_male_avg_T.ply"
    np.testing.assert_allclose(m.bounds, [meta["bbox_min"], meta["bbox_max"]], atol=1e-5)
    assert m.height == pytest.approx(meta["height"], abs=1e-5)
    assert not m.vertices.flags.writeable
