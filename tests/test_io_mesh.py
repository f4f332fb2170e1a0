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
    with pytest.raises(InputError, match=r"broken\.glb: truncated GLB \(15 bytes"):
        load_mesh(path)


# issue 10 part 5: messages that said something unrelated to what was wrong


@pytest.mark.parametrize("bad, shown", [("inf", "inf"), ("-inf", "-inf"), ("nan", "nan")])
def test_non_finite_quotes_the_file_and_warns_nothing(tmp_path, bad, shown, recwarn):
    path = tmp_path / "bad.obj"
    path.write_text(f"v 0 0 0\nv 1 0 0\nv 0 {bad} 2\nf 1 2 3\n")
    with pytest.raises(InputError) as err:
        load_mesh(path, up="z")  # a turned file: the message must still quote the file's numbers
    assert str(err.value) == (
        f"{path}: 1 vertices have NaN or infinite coordinates (first: vertex 2 = [0.0, {float(bad)!r}, 2.0]); "
        "expected finite numbers"
    )
    assert shown in str(err.value)
    assert not [w for w in recwarn if "numpy" in str(w.filename) or issubclass(w.category, RuntimeWarning)]


def test_gltf_missing_bin_names_it(tmp_path):
    g = _globals()
    path = tmp_path / "skinned.gltf"
    _write_skinned(path, [np.linalg.inv(g["J0"]), np.linalg.inv(g["J1"])], kind="file")
    (tmp_path / "skin.bin").unlink()
    with pytest.raises(InputError) as err:
        load_mesh(path)
    assert str(err.value) == (
        f"{path}: buffer 0 is stored in 'skin.bin', which is not next to it (a .gltf needs its .bin files; or use the .glb)"
    )


def test_gltf_short_bin(tmp_path):
    g = _globals()
    path = tmp_path / "skinned.gltf"
    _write_skinned(path, [np.linalg.inv(g["J0"]), np.linalg.inv(g["J1"])], kind="file")
    (tmp_path / "skin.bin").write_bytes(b"\x00" * 10)
    with pytest.raises(InputError, match=r"skinned\.gltf: buffer 0 holds 10 bytes, the file says \d+"):
        load_mesh(path)


@pytest.mark.parametrize("text", ["", "  \n"])
def test_empty_gltf(tmp_path, text):
    path = tmp_path / "empty.gltf"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        load_mesh(path)
    assert str(err.value) == f"{path}: the file is empty; expected a GLTF mesh"


def test_gltf_not_version_2(tmp_path):
    path = tmp_path / "old.gltf"
    path.write_text(json.dumps({"asset": {"version": "1.0"}}))
    with pytest.raises(InputError, match=r"old\.gltf: not a glTF 2\.0 file"):
        load_mesh(path)


def test_binary_ply_named_obj(tmp_path):
    path = tmp_path / "body.obj"
    _box().export(tmp_path / "body.ply", encoding="binary")
    (tmp_path / "body.ply").rename(path)
    with pytest.raises(InputError) as err:
        load_mesh(path)
    assert str(err.value) == f"{path}: the file is PLY (it starts with 'ply') but is named .obj; rename it to .ply"


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply"])
def test_glb_under_another_name(tmp_path, suffix):
    path = tmp_path / f"body{suffix}"
    _box().export(tmp_path / "body.glb")
    (tmp_path / "body.glb").rename(path)
    with pytest.raises(InputError, match=rf"the file is GLB \(it starts with 'glTF'\) but is named \{suffix}"):
        load_mesh(path)


def test_empty_obj(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_bytes(b"")
    with pytest.raises(InputError) as err:
        load_mesh(path)
    assert str(err.value) == f"{path}: the file is empty; expected a OBJ mesh"


def test_symlink_loop_is_not_no_such_file(tmp_path):
    a, b = tmp_path / "a.obj", tmp_path / "b.obj"
    a.symlink_to(b)
    b.symlink_to(a)
    with pytest.raises(InputError) as err:
        load_mesh(a)
    assert "no such file" not in str(err.value)
    assert "symbolic link" in str(err.value)


def test_non_utf8_file_name_prints(tmp_path):
    import os

    name = os.fsdecode(b"k\xf6rper.ply")  # Latin-1 bytes: not UTF-8
    _box().export(tmp_path / "x.ply")
    (tmp_path / "x.ply").rename(tmp_path / name)
    m = load_mesh(tmp_path / name)
    assert m.name == "k\\xf6rper.ply"
    m.name.encode("utf-8")  # printable: no lone surrogates
    (tmp_path / name).write_bytes(b"ply\n")
    with pytest.raises(InputError) as err:
        load_mesh(tmp_path / name)
    assert "k\\xf6rper.ply" in str(err.value)
    str(err.value).encode("utf-8")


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


# ---------------------------------------------------------------------------
# surface attributes kept for the export (normals, UVs, colours, materials)


def _textured_box():
    from PIL import Image

    box = _box()
    uv = np.random.default_rng(1).random((len(box.vertices), 2))
    image = Image.fromarray(np.arange(4 * 4 * 3, dtype=np.uint8).reshape(4, 4, 3))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=image)
    return box, uv


@pytest.mark.parametrize("suffix", [".obj", ".glb"])
def test_uvs_and_texture_kept(tmp_path, suffix):
    from PIL import Image
    import io

    box, uv = _textured_box()
    path = tmp_path / f"tex{suffix}"
    box.export(path)
    m = load_mesh(path)
    assert m.uvs is not None and m.uvs.shape == (len(m.vertices), 2)
    # same vertex order as written: the UVs are the box's, in OBJ convention
    order = np.lexsort(np.asarray(box.vertices).T)
    got = np.lexsort(m.vertices.T)
    np.testing.assert_allclose(m.uvs[got], uv[order], atol=1e-6)
    assert len(m.materials) == 1 and m.face_material.tolist() == [0] * 12
    image = Image.open(io.BytesIO(m.materials[0]["texture"]))
    np.testing.assert_array_equal(np.asarray(image.convert("RGB")), np.arange(48, dtype=np.uint8).reshape(4, 4, 3))


def test_vertex_colours_and_normals_kept(tmp_path):
    box = _box()
    colours = np.random.default_rng(2).integers(0, 256, (len(box.vertices), 4), dtype=np.uint8)
    box.visual = trimesh.visual.ColorVisuals(box, vertex_colors=colours)
    normals = np.array(box.vertex_normals)  # computed now, so trimesh writes them
    box.export(tmp_path / "c.ply")
    m = load_mesh(tmp_path / "c.ply", up="z")
    np.testing.assert_array_equal(m.colors, colours)
    # normals turn with the vertices (z up -> y up)
    np.testing.assert_allclose(m.normals, normals @ m.to_source, atol=1e-6)


def test_no_attributes_when_the_file_has_none(tmp_path):
    _box().export(tmp_path / "plain.stl")
    m = load_mesh(tmp_path / "plain.stl")
    assert m.normals is None and m.uvs is None and m.colors is None
    assert m.materials == () and m.face_material is None


def test_parts_with_and_without_material_get_the_default(tmp_path):
    box, _ = _textured_box()
    scene = trimesh.Scene()
    scene.add_geometry(box, node_name="textured")
    scene.add_geometry(_box(at=(3.0, 0.0, 0.0)), node_name="plain")
    scene.export(tmp_path / "mixed.glb")
    m = load_mesh(tmp_path / "mixed.glb")
    assert m.uvs is not None
    names = [mat["name"] for mat in m.materials]
    assert np.bincount(m.face_material).tolist() == [12, 12]
    assert len(names) == 2


def test_bundled_artist_ply_loads_plain():
    m = load_mesh(data_path("dev01_female_avg_T.ply"))
    assert m.normals is None and m.materials == ()


def test_compressed_gltf_refused(tmp_path):
    path = tmp_path / "draco.gltf"
    path.write_text(json.dumps({"asset": {"version": "2.0"}, "extensionsRequired": ["KHR_draco_mesh_compression"]}))
    with pytest.raises(InputError, match="compressed with KHR_draco_mesh_compression"):
        load_mesh(path)


# ---------------------------------------------------------------------------
# the plain binary PLY read from its bytes: the same mesh as trimesh's reader


def _ply(path, verts, faces, *, real="float", order="<", count="uchar", index="int", vertex_extra=(),
         extra_element=False, counts=None, tail=b""):
    """Write a binary PLY by hand: x, y, z (+ extra float properties) and a counted index list."""
    fmt = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    head = ["ply", f"format {fmt} 1.0", "comment made by a test", f"element vertex {len(verts)}"]
    head += [f"property {real} {a}" for a in ("x", "y", "z", *vertex_extra)]
    head += [f"element face {len(faces)}", f"property list {count} {index} vertex_indices"]
    if extra_element:
        head += ["element edge 0", "property int vertex1"]
    head.append("end_header")
    rt = order + {"float": "f4", "double": "f8"}[real]
    v = np.column_stack([verts] + [np.zeros(len(verts))] * len(vertex_extra)).astype(rt)
    ct, it = {"uchar": "u1", "ushort": order + "u2"}[count], order + {"int": "i4", "uint": "u4"}[index]
    rows = b"".join(np.array([k], ct).tobytes() + np.asarray(f, it).tobytes()
                    for k, f in zip(counts or [len(f) for f in faces], faces))
    path.write_bytes(("\n".join(head) + "\n").encode() + v.tobytes() + rows + tail)
    return path


@pytest.mark.parametrize("kw", [{}, {"real": "double"}, {"order": ">"}, {"index": "uint"},
                                # these go to trimesh: the same mesh either way
                                {"vertex_extra": ("nx", "ny", "nz")}, {"count": "ushort"}, {"extra_element": True}])
def test_plain_ply_reads_as_trimesh_does(tmp_path, kw, monkeypatch):
    import importlib

    mod = importlib.import_module("autorig_warp.io.mesh")
    box = _box(at=(0.5, 1.0, -0.25))
    path = _ply(tmp_path / "box.ply", box.vertices, box.faces, **kw)
    fast = load_mesh(path)
    plain = mod._read_plain_ply(path, "box.ply")
    assert (plain is None) == bool({"vertex_extra", "count", "extra_element"} & set(kw))
    monkeypatch.setattr(mod, "_read_plain_ply", lambda *a: None)
    slow = load_mesh(path)
    for name in ("vertices", "faces", "to_source", "normals", "uvs", "colors", "face_material"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert fast.materials == slow.materials and fast.name == slow.name


def test_plain_ply_quads_bad_indices_and_extra_bytes_go_to_trimesh(tmp_path):
    import importlib

    mod = importlib.import_module("autorig_warp.io.mesh")
    verts = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    quad = _ply(tmp_path / "quad.ply", verts, [[0, 1, 2, 3]])
    assert mod._read_plain_ply(quad, "quad.ply") is None
    assert len(load_mesh(quad).faces) == 2  # trimesh splits the quad
    bad = _ply(tmp_path / "bad.ply", verts, [[0, 1, 7]])
    assert mod._read_plain_ply(bad, "bad.ply") is None
    with pytest.raises(InputError):
        load_mesh(bad)
    longer = _ply(tmp_path / "longer.ply", verts, [[0, 1, 2]], tail=b"\x00" * 8)
    assert mod._read_plain_ply(longer, "longer.ply") is None


def test_plain_ply_nan_is_one_line(tmp_path):
    verts = np.array([[0.0, 0, 0], [1, 0, 0], [0, np.nan, 0]])
    path = _ply(tmp_path / "nan.ply", verts, [[0, 1, 2]])
    with pytest.raises(InputError, match=r"nan.ply: 1 vertices have NaN or infinite coordinates \(first: vertex 2"):
        load_mesh(path)
