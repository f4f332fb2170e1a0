"""Load a triangle mesh from a file into a :class:`~autorig_warp.types.Mesh`.

OBJ, PLY (ascii and binary), STL and OFF are read with trimesh; glTF 2.0
(``.gltf`` with its buffers, ``.glb``) by :mod:`autorig_warp.io.gltf`, which
poses skinned models in their bind pose (see its notes). A file with several
parts becomes one mesh, every part placed by its node transform. Normals, UVs,
vertex colours and materials (base colour and its texture) are kept where the
file has them, so that the exported character looks like the input.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..types import Mesh
from .atomic import existing_file
from .gltf import _label, check_finite, read_gltf, read_materials
from ..voxelize import corners_of

__all__ = ["load_mesh", "mesh_from_arrays", "SUFFIXES", "UP_AXES"]

#: File suffixes :func:`load_mesh` reads.
SUFFIXES = (".glb", ".gltf", ".obj", ".off", ".ply", ".stl")

# Rotation taking a file's coordinates to the canonical +Y-up frame, per up
# axis. Rotations about X keep X (the character's left in the glTF/Mixamo
# convention) for the y/z cases, so a Blender-style Z-up file facing -Y ends up
# facing +Z; x-up files are turned about Z.
_TO_CANONICAL = {
    "y": np.eye(3),
    "-y": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),
    "z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
    "-z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
    "x": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),
    "-x": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),
}

#: Accepted values of ``up``.
UP_AXES = tuple(_TO_CANONICAL)


_AXES = {"x": 0, "y": 1, "z": 2}


def _axis(name: str, what: str) -> str:
    key = name.strip().lower().lstrip("+") if isinstance(name, str) else None
    if key not in _TO_CANONICAL:
        raise InputError(f"{what} must be one of {', '.join(UP_AXES)} (optionally with '+'), got {name!r}")
    return key


def _up_rotation(up, front=None) -> np.ndarray:
    """(3, 3) rotation from the source frame (``up`` axis up, facing ``front``)
    to the canonical frame: +Y up, facing +Z (so +X is the character's left).

    ``front=None`` keeps the default turn of each up axis (see
    ``_TO_CANONICAL``); otherwise the figure is also turned about the vertical
    so that its front points +Z.
    """
    rot = _TO_CANONICAL[_axis(up, "up")]
    if front is None:
        return rot
    key = _axis(front, "front")
    f = np.zeros(3)
    f[_AXES[key[-1]]] = -1.0 if key.startswith("-") else 1.0
    fc = rot @ f
    if abs(fc[1]) > 0.5:
        raise InputError(f"front ({front!r}) must be horizontal, not along the up axis ({up!r})")
    angle = np.arctan2(fc[0], fc[2])  # turn about +Y taking fc to +Z
    c, s = np.cos(angle), np.sin(angle)
    turn = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    return np.round(turn @ rot, 12)


def mesh_from_arrays(vertices, faces, *, up: str = "y", front: str | None = None, name: str = "mesh") -> Mesh:
    """Build a checked :class:`Mesh` from vertex and face arrays.

    The same checks :func:`load_mesh` applies to a file: shapes, finite
    coordinates, at least one triangle, face indices in range, non-zero height.

    Parameters
    ----------
    vertices : (n, 3) float
        Vertex positions in the source frame. Not modified.
    faces : (m, 3) int
        Vertex indices of each triangle.
    up : {"y", "z", "x", "-y", "-z", "-x"}
        The source frame's up axis; the mesh is rotated so that it points +Y
        and ``Mesh.to_source`` holds the rotation back.
    front : {"z", "x", "-z", "-x", ...}, optional
        The axis the character faces in the source frame; the mesh is also
        turned about the vertical so that it faces +Z (its left is then +X).
        Default: +Z for +Y-up files (glTF), -Y for +Z-up files.
    name : str
        Used in messages and kept as ``Mesh.name``.

    Returns
    -------
    Mesh
        Vertices in the canonical +Y-up frame.

    Raises
    ------
    InputError
        Naming ``name`` and what is wrong.

    Examples
    --------
    >>> m = mesh_from_arrays([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 1, 2]], up="z")
    >>> m.height
    1.0
    """
    return _build(vertices, faces, _up_rotation(up, front), up=up, label=str(name), name=str(name))


def _build(vertices, faces, rot: np.ndarray, *, up, label: str, name: str, attrs: dict | None = None) -> Mesh:
    """:func:`mesh_from_arrays` with the rotation resolved; messages start with ``label``.

    ``attrs`` holds the optional :class:`Mesh` surface fields in the source
    frame (normals are rotated with the vertices).
    """
    try:
        verts = np.array(vertices, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{label}: vertices must be an (n, 3) array of numbers, got {type(vertices).__name__}") from None
    if verts.ndim != 2 or verts.shape[1] != 3:
        raise InputError(f"{label}: vertices must have shape (n, 3), got {verts.shape}")
    try:
        tri = np.array(faces)
    except (TypeError, ValueError):
        raise InputError(f"{label}: faces must be an (m, 3) array of integers, got {type(faces).__name__}") from None
    if tri.size == 0:
        raise InputError(f"{label}: no triangles (the mesh has {len(verts)} vertices and no faces)")
    if tri.ndim != 2 or tri.shape[1] != 3:
        raise InputError(f"{label}: faces must have shape (m, 3) (triangles), got {tri.shape}")
    if not np.issubdtype(tri.dtype, np.integer):
        raise InputError(f"{label}: faces must hold integer vertex indices, got dtype {tri.dtype}")
    tri = tri.astype(np.int64, copy=False)  # np.array above made it the record's own
    if tri.min() < 0 or tri.max() >= len(verts):
        raise InputError(
            f"{label}: face indices must lie in [0, {len(verts)}), got [{tri.min()}, {tri.max()}]"
        )
    check_finite(verts, label)
    # +Y up already: no product (np.array copied the caller's array; a BLAS product
    # of a 13k-vertex body can cost milliseconds on a busy machine)
    canonical = verts if np.array_equal(rot, np.eye(3)) else verts @ rot.T
    mask = np.zeros(len(canonical), bool)
    mask[tri.ravel()] = True  # a mask, not np.unique: no sort of every index
    attrs = dict(attrs or {})
    if attrs.get("normals") is not None:
        attrs["normals"] = np.asarray(attrs["normals"], np.float64) @ rot.T
    lo, hi = corners_of(canonical, mask)
    extent = hi - lo
    scale = float(max(np.abs(lo).max(), np.abs(hi).max()))  # = np.abs(used).max()
    # relative to the coordinates' magnitude, so float noise on a flat mesh far
    # from the origin still counts as flat
    tiny = 1e-12 * max(scale, 1e-300)
    if extent.max() <= tiny:
        used = canonical[mask]
        raise InputError(f"{label}: zero extent: all {len(used)} used vertices coincide at {used[0].tolist()}")
    if extent[1] <= tiny:
        raise InputError(
            f"{label}: zero height along the up axis ({up!r}): the mesh is flat "
            f"(extent {extent.tolist()} in the +Y-up frame); expected a standing body, "
            "or pass the right up="
        )
    return Mesh(vertices=canonical, faces=tri, to_source=rot.T.copy(), name=name, **attrs)


def load_mesh(path, *, up: str = "y", front: str | None = None) -> Mesh:
    """Read a triangle mesh file, merge its parts and rotate it to +Y up.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.obj``, ``.ply``, ``.stl``, ``.off``, ``.glb`` or ``.gltf`` file.
    up : {"y", "z", "x", "-y", "-z", "-x"}
        The file's up axis (glTF is +Y by its spec; many OBJ/STL exports are
        +Z). ``Mesh.to_source`` holds the rotation back to the file's frame.
    front : str, optional
        The axis the character faces in the file (see :func:`mesh_from_arrays`).

    Returns
    -------
    Mesh
        ``vertices`` (n, 3) float64 in the +Y-up frame, every part placed by its
        node transform (glTF skinned parts by their joints, in the bind pose; see
        the module notes); ``faces`` (m, 3) int64; ``name`` the file name.

    Raises
    ------
    InputError
        One message naming the file and the problem: missing or unreadable file,
        unknown format, no triangles, NaN or infinite coordinates, zero extent or
        zero height, bad ``up``.

    Notes
    -----
    Vertices are kept as stored (trimesh ``process=False``): nothing is welded,
    so a file's duplicate vertices stay duplicated; faces referencing them are
    unchanged.
    """
    rot = _up_rotation(up, front)  # a bad `up` or `front` fails before any file work
    path = existing_file(path)  # missing, a folder, a link loop, unreadable: one line each
    label = _label(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(f"{label}: unknown mesh format {_label(path.suffix)!r}; expected one of {', '.join(SUFFIXES)}")
    _sniff(path, suffix, label)
    if suffix in (".glb", ".gltf"):
        parts, header, _, buffers = read_gltf(path)
        materials = read_materials(header, buffers)
    else:
        plain = _read_plain_ply(path, label) if suffix == ".ply" else None
        parts, materials = ([plain], []) if plain is not None else _read_trimesh(path, suffix, label)
    vertices, faces, attrs = _merge(parts, materials)
    if len(faces) == 0:
        raise InputError(f"{label}: no triangles in the file (expected a triangle or polygon mesh)")
    return _build(vertices, faces, rot, up=up, label=label, name=label.rsplit("/", 1)[-1], attrs=attrs)


# what each format's files start with; a file named for another format is
# refused here, not by a parser saying something unrelated ("no triangles")
_MAGIC = ((b"ply", ".ply", "PLY"), (b"glTF", ".glb", "GLB"), (b"OFF", ".off", "OFF"))


def _sniff(path: Path, suffix: str, label: str) -> None:
    with open(path, "rb") as f:
        head = f.read(4096)
    if not head.strip():
        raise InputError(f"{label}: the file is empty; expected a {suffix[1:].upper()} mesh")
    for magic, right, name in _MAGIC:
        if head.startswith(magic) and suffix != right and not (right == ".glb" and suffix == ".gltf"):
            raise InputError(
                f"{label}: the file is {name} (it starts with {magic.decode()!r}) but is named {suffix}; "
                f"rename it to {right}"
            )
    if suffix == ".ply" and not head.startswith(b"ply"):
        raise InputError(f"{label}: not a PLY file (a PLY starts with 'ply')")
    if suffix in (".obj", ".gltf") and b"\x00" in head:
        raise InputError(f"{label}: binary data, but a {suffix} file is text (is it another format, misnamed?)")


_PLY_FLOATS = {"float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_PLY_COUNTS = {"uchar": "u1", "uint8": "u1"}
_PLY_INDICES = {"int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4"}


def _read_plain_ply(path: Path, label: str):
    """The part of a binary PLY holding only what a plain triangle mesh has
    (``vertex`` with float x, y, z; ``face`` with a uchar-counted int list of
    three indices each; nothing else), read straight from its bytes: the
    same vertices and faces as trimesh's reader, without its scene and
    visuals (4-5 ms of a 13k-vertex body, about 5 % of a fit). Any other
    PLY (ASCII, colours, normals, UVs, polygons, other elements, a size
    that does not match the header) returns None and is read by trimesh.

    Returns
    -------
    GltfPart or None
        ``vertices`` (n, 3) float64 and ``faces`` (m, 3) int64, as in the file.
    """
    from .gltf import GltfPart

    with open(path, "rb") as f:
        data = f.read()
    end = data.find(b"end_header", 0, 65536)
    if end < 0:
        return None
    newline = data.find(b"\n", end)
    if newline < 0:
        return None  # no body after the header: trimesh's reader says what is wrong
    body = newline + 1
    lines = [line.split() for line in data[:end].decode("ascii", "replace").splitlines()]
    lines = [w for w in lines if w and w[0] not in ("comment", "obj_info", "ply")]
    if not lines or lines[0][:1] != ["format"] or len(lines[0]) < 3 or lines[0][2] != "1.0":
        return None
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(lines[0][1])
    props = [w for w in lines[1:]]
    want = [["element", "vertex"], ["property", None, "x"], ["property", None, "y"], ["property", None, "z"],
            ["element", "face"], ["property", "list", None, None, None]]
    if order is None or len(props) != len(want):
        return None
    for got, pattern in zip(props, want):
        if got[:1] == ["element"] and len(got) != 3 or got[:1] != ["element"] and len(got) != len(pattern):
            return None
        if any(p is not None and g != p for g, p in zip(got, pattern)):
            return None
    kinds = {props[k][1] for k in (1, 2, 3)}
    count, index = props[5][2], props[5][3]
    if (len(kinds) != 1 or kinds.pop() not in _PLY_FLOATS or count not in _PLY_COUNTS or index not in _PLY_INDICES
            or props[5][4] not in ("vertex_indices", "vertex_index")):
        return None
    try:
        n, m = int(props[0][2]), int(props[4][2])
    except ValueError:
        return None
    real = order + _PLY_FLOATS[props[1][1]]
    face = np.dtype([("k", _PLY_COUNTS[count]), ("i", order + _PLY_INDICES[index], (3,))])
    size = np.dtype(real).itemsize
    if n <= 0 or m <= 0 or len(data) != body + 3 * n * size + m * face.itemsize:
        return None
    verts = np.frombuffer(data, real, 3 * n, body).reshape(n, 3).astype(np.float64)
    rows = np.frombuffer(data, face, m, body + 3 * n * size)
    if (rows["k"] != 3).any():
        return None
    faces = rows["i"].astype(np.int64)
    if faces.min() < 0 or faces.max() >= n:
        return None  # trimesh says what is wrong
    return GltfPart(vertices=verts, faces=faces)  # NaN: the builder's check_finite says so, in the same words


def _trimesh_load(path: Path, suffix: str, label: str):
    import warnings

    import trimesh  # deferred: trimesh's import pulls in a lot

    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            # trimesh's own numpy warnings on bad numbers would precede our one line
            warnings.simplefilter("ignore")
            # an open file, not the name: trimesh names scene nodes after the
            # file and fails on a name that is not UTF-8; the resolver finds an
            # OBJ's .mtl and textures beside it
            with open(path, "rb") as f:
                resolver = trimesh.resolvers.FilePathResolver(str(path.parent) + "/")
                return trimesh.load(f, file_type=suffix[1:], force="scene", process=False, resolver=resolver)
    except Exception as exc:  # trimesh raises many types for a broken file
        raise InputError(f"{label}: could not read as {suffix[1:].upper()}: {exc}") from None


def _read_trimesh(path: Path, suffix: str, label: str) -> tuple:
    """(parts, materials) of an OBJ/PLY/STL/OFF file, each part placed by its node."""
    import trimesh

    from .gltf import GltfPart

    scene = _trimesh_load(path, suffix, label)
    parts, materials, seen, offset = [], [], {}, 0
    for frame in scene.graph.nodes_geometry:
        matrix, geom_name = scene.graph[frame]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue  # point clouds, paths: nothing to voxelize
        verts = np.asarray(geom.vertices, dtype=np.float64)
        bad = ~np.isfinite(verts).all(axis=1)
        if bad.any():  # before any transform, so the message quotes the file's numbers
            first = int(np.flatnonzero(bad)[0])
            raise InputError(
                f"{label}: {int(bad.sum())} vertices have NaN or infinite coordinates "
                f"(first: vertex {offset + first} = {verts[first].tolist()}); expected finite numbers"
            )
        offset += len(verts)
        m = np.asarray(matrix, dtype=np.float64)
        part = GltfPart(vertices=verts @ m[:3, :3].T + m[:3, 3], faces=np.asarray(geom.faces, dtype=np.int64))
        if "vertex_normals" in geom._cache:  # given by the file, not computed
            n = np.asarray(geom.vertex_normals, dtype=np.float64) @ np.linalg.inv(m[:3, :3])
            part.normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        visual = geom.visual
        if visual.kind == "vertex":
            part.colors = np.asarray(visual.vertex_colors, dtype=np.uint8)
        elif visual.kind == "texture" or getattr(visual, "material", None) is not None:
            if getattr(visual, "uv", None) is not None and len(visual.uv) == len(verts):
                part.uvs = np.asarray(visual.uv, dtype=np.float64)
            key = id(visual.material)
            if key not in seen:
                seen[key] = len(materials)
                materials.append(_material_dict(visual.material, len(materials)))
            part.material = seen[key]
        parts.append(part)
    return parts, materials


def _material_dict(material, k: int) -> dict:
    """A trimesh material (OBJ/MTL simple or PBR) as a Mesh material dict."""
    color = getattr(material, "baseColorFactor", None)
    if color is None:
        color = getattr(material, "diffuse", None)
    color = np.ones(4) if color is None else np.asarray(color, dtype=np.float64).ravel()
    color = color / 255.0 if color.max() > 1.0 else color
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    texture = None
    if image is not None:
        buf = io.BytesIO()
        image.save(buf, format="PNG")  # lossless; trimesh holds decoded images only
        texture = buf.getvalue()
    return {
        "name": str(getattr(material, "name", None) or f"material_{k}"),
        "base_color": [float(c) for c in np.resize(color, 4)],
        "metallic": float(getattr(material, "metallicFactor", None) or 0.0),
        "roughness": float(getattr(material, "roughnessFactor", None) or 1.0),
        "double_sided": bool(getattr(material, "doubleSided", False) or False),
        "alpha_mode": str(getattr(material, "alphaMode", None) or "OPAQUE"),
        "texture": texture,
        "texture_mime": "image/png" if texture is not None else None,
    }


def _merge(parts: list, materials: list) -> tuple:
    """One vertex and face list, and the surface attributes some part has.

    A part lacking an attribute others have gets a neutral value: white
    colour, UV (0, 0), the default material; normals only when every part has
    them (made-up normals would change the shading the user gave).
    """
    if not parts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), {}
    if len(parts) == 1:  # nothing to join (the record's builder copies them)
        vertices, faces = parts[0].vertices, parts[0].faces
    else:
        offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
        vertices = np.concatenate([p.vertices for p in parts])
        faces = np.concatenate([p.faces + o for p, o in zip(parts, offsets)])
    attrs = {}
    if all(p.normals is not None for p in parts):
        attrs["normals"] = np.concatenate([p.normals for p in parts])
    if any(p.uvs is not None for p in parts):
        attrs["uvs"] = np.concatenate([p.uvs if p.uvs is not None else np.zeros((len(p.vertices), 2)) for p in parts])
    if any(p.colors is not None for p in parts):
        attrs["colors"] = np.concatenate(
            [p.colors if p.colors is not None else np.full((len(p.vertices), 4), 255, np.uint8) for p in parts]
        )
    per_face = ([] if all(p.material is None for p in parts) else
                [np.full(len(p.faces), -1 if p.material is None else p.material, np.int64) for p in parts])
    if any((m >= 0).any() for m in per_face):
        materials = list(materials)
        if any((m < 0).any() for m in per_face):
            # the glTF default material (§3.9.6): white, metallic 1, roughness 1
            materials.append({"name": "default", "base_color": [1.0, 1.0, 1.0, 1.0], "metallic": 1.0,
                              "roughness": 1.0, "double_sided": False, "alpha_mode": "OPAQUE",
                              "texture": None, "texture_mime": None})
        fallback = len(materials) - 1
        attrs["materials"] = tuple(materials)
        fm = np.concatenate(per_face)
        attrs["face_material"] = np.where(fm < 0, fallback, fm).astype(np.int32)
    return vertices, faces, attrs
