"""Load a triangle mesh from a file into a :class:`~autorig_warp.types.Mesh`.

Every format trimesh reads for these suffixes is accepted: OBJ, PLY (ascii and
binary), STL, OFF, glTF 2.0 (``.gltf`` with its buffers, ``.glb``). A file with
several parts becomes one mesh, every part placed by its node transform.

glTF skinned meshes follow the glTF 2.0 skinning rule (§3.7.3): the transform of
the node that holds a skinned mesh is ignored; the vertices are placed by the
joints, ``v' = sum_j w_j * G_j @ IBM_j @ v``. Trimesh's scene loader applies the
node transform instead, which puts some models (a Blender export whose joint
matrices undo their inverse bind matrices) rotated against their skeleton. This
module reads the skins from the file's glTF JSON and poses the model in its
*bind pose*, the pose the mesh was modelled and skinned in:

- each skin is anchored at its top joint ``t`` (the one whose ancestors are not
  joints of that skin): ``C = G_t @ IBM_t``, so that joint keeps its stored place;
- a joint's bind transform is ``B_j = C @ inverse(IBM_j)``;
- skinned vertices are placed by ``C`` (every ``B_j @ IBM_j`` equals ``C``, so
  the weights do not matter in the bind pose);
- a rigid mesh below a joint ``a`` keeps its offset to it: ``B_a @ inverse(G_a) @ G``;
- everything else is placed by its node's global transform ``G``.

When the stored node pose already is the bind pose (``G_j @ IBM_j`` the same for
every joint, the usual case), this is the glTF skinning rule exactly and every
rigid part stays where its node puts it. Animations and morph targets are not
applied: the mesh is the rest shape.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..types import Mesh
from .atomic import existing_file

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


def _build(vertices, faces, rot: np.ndarray, *, up, label: str, name: str) -> Mesh:
    """:func:`mesh_from_arrays` with the rotation resolved; messages start with ``label``."""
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
    tri = tri.astype(np.int64)
    if tri.min() < 0 or tri.max() >= len(verts):
        raise InputError(
            f"{label}: face indices must lie in [0, {len(verts)}), got [{tri.min()}, {tri.max()}]"
        )
    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{label}: {int(bad.sum())} vertices have NaN or infinite coordinates "
            f"(first: vertex {first} = {verts[first].tolist()}); expected finite numbers"
        )
    canonical = verts @ rot.T
    used = canonical[np.unique(tri)]
    extent = used.max(axis=0) - used.min(axis=0)
    scale = float(np.abs(used).max())
    # relative to the coordinates' magnitude, so float noise on a flat mesh far
    # from the origin still counts as flat
    tiny = 1e-12 * max(scale, 1e-300)
    if extent.max() <= tiny:
        raise InputError(f"{label}: zero extent: all {len(used)} used vertices coincide at {used[0].tolist()}")
    if extent[1] <= tiny:
        raise InputError(
            f"{label}: zero height along the up axis ({up!r}): the mesh is flat "
            f"(extent {extent.tolist()} in the +Y-up frame); expected a standing body, "
            "or pass the right up="
        )
    return Mesh(vertices=canonical, faces=tri, to_source=rot.T.copy(), name=name)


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
    path = existing_file(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(f"{path}: unknown mesh format {path.suffix!r}; expected one of {', '.join(SUFFIXES)}")
    if suffix in (".glb", ".gltf"):
        vertices, faces = _read_gltf(path)
    else:
        vertices, faces = _read_trimesh(path, suffix)
    if len(faces) == 0:
        raise InputError(f"{path}: no triangles in the file (expected a triangle or polygon mesh)")
    return _build(vertices, faces, rot, up=up, label=str(path), name=path.name)


def _trimesh_load(path: Path, suffix: str):
    import trimesh  # deferred: trimesh's import pulls in a lot

    try:
        return trimesh.load(str(path), file_type=suffix[1:], force="scene", process=False)
    except Exception as exc:  # trimesh raises many types for a broken file
        raise InputError(f"{path}: could not read as {suffix[1:].upper()}: {exc}") from None


def _concatenate(parts) -> tuple:
    """Stack ``(vertices, faces)`` pairs into one vertex and face list."""
    verts, faces, offset = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(verts), np.concatenate(faces)


def _transform(vertices: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return vertices @ matrix[:3, :3].T + matrix[:3, 3]


def _mesh_parts(scene):
    """Yield (frame, transform, vertices, faces) for every triangle geometry."""
    import trimesh

    for frame in scene.graph.nodes_geometry:
        matrix, geom_name = scene.graph[frame]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue  # point clouds, paths: nothing to voxelize
        yield frame, np.asarray(matrix, dtype=np.float64), np.asarray(geom.vertices, dtype=np.float64), np.asarray(
            geom.faces, dtype=np.int64
        )


def _read_trimesh(path: Path, suffix: str) -> tuple:
    scene = _trimesh_load(path, suffix)
    return _concatenate((_transform(v, m), f) for _, m, v, f in _mesh_parts(scene))


# ---------------------------------------------------------------------------
# glTF: skins read from the file's own JSON (glTF 2.0 spec, §3.7 and §5)


def _read_gltf(path: Path) -> tuple:
    scene = _trimesh_load(path, path.suffix.lower())
    header, bin_chunk = _gltf_header(path)
    nodes = header.get("nodes", [])
    if not header.get("skins"):
        # no skins: trimesh's node transforms are the glTF placement
        return _concatenate((_transform(v, m), f) for _, m, v, f in _mesh_parts(scene))

    try:
        glob = _node_globals(header)
        placement = _bind_placement(header, glob, path, bin_chunk)
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        # trimesh read the geometry, but the skin / node tables are malformed
        raise InputError(f"{path}: malformed glTF nodes or skins: {type(exc).__name__}: {exc}") from None
    frame_node = _trimesh_frame_nodes(header)
    parents = scene.graph.transforms.parents
    parts = []
    for frame, matrix, v, f in _mesh_parts(scene):
        node = frame_node.get(frame)
        if node is None:
            # trimesh puts each primitive of a multi-primitive mesh on a child
            # frame (identity transform) of the node's own frame
            node = frame_node.get(parents.get(frame))
        if node is None or node not in glob or not np.allclose(matrix, glob[node], atol=1e-6 * max(1.0, np.abs(matrix).max())):
            raise InputError(
                f"{path}: cannot match trimesh's scene frame {frame!r} to a glTF node; "
                "the skinned placement cannot be applied (report this with the file)"
            )
        if "mesh" not in nodes[node]:
            raise InputError(f"{path}: scene frame {frame!r} holds geometry but glTF node {node} has no mesh")
        parts.append((_transform(v, placement[node]), f))
    return _concatenate(parts)


def _gltf_header(path: Path) -> tuple:
    """The glTF JSON of ``path`` and, for ``.glb``, its BIN chunk (or None).

    Follows the GLB container layout of the glTF 2.0 spec, §4.4: a 12-byte
    header, then chunks of (length, type, data); the first is JSON.
    """
    data = path.read_bytes()
    bin_chunk = None
    if path.suffix.lower() == ".glb":
        if len(data) < 20 or data[:4] != b"glTF":
            raise InputError(f"{path}: not a GLB file (no 'glTF' magic)")
        length, kind = struct.unpack_from("<I4s", data, 12)
        if kind != b"JSON":
            raise InputError(f"{path}: the first GLB chunk is {kind!r}, expected JSON")
        text = data[20 : 20 + length]
        offset = 20 + length
        if offset + 8 <= len(data):
            blen, bkind = struct.unpack_from("<I4s", data, offset)
            if bkind == b"BIN\x00":
                bin_chunk = data[offset + 8 : offset + 8 + blen]
    else:
        text = data
    try:
        return json.loads(text), bin_chunk
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: the glTF JSON is invalid: {exc}") from None


def _local_matrix(node: dict) -> np.ndarray:
    """(4, 4) local transform of a glTF node: ``matrix`` (column-major) or T @ R @ S."""
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
    out = np.eye(4)
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    # unit quaternion (x, y, z, w) to a rotation matrix
    out[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    out[:3, :3] *= np.asarray(node.get("scale", (1.0, 1.0, 1.0)), dtype=np.float64)
    out[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return out


def _node_globals(header: dict) -> dict:
    """Node index -> (4, 4) global transform for the nodes of the default scene."""
    nodes = header.get("nodes", [])
    scenes = header.get("scenes", [])
    if scenes:
        roots = scenes[header.get("scene", 0)].get("nodes", [])
    else:
        # no scene: every node that is nobody's child is a root
        children = {c for n in nodes for c in n.get("children", [])}
        roots = [i for i in range(len(nodes)) if i not in children]
    glob = {}
    stack = [(r, np.eye(4)) for r in roots]
    while stack:
        i, parent = stack.pop()
        if i in glob:
            continue  # the spec forbids cycles and shared children; do not loop on them
        glob[i] = parent @ _local_matrix(nodes[i])
        stack.extend((c, glob[i]) for c in nodes[i].get("children", []))
    return glob


def _trimesh_frame_nodes(header: dict) -> dict:
    """Trimesh scene-frame name -> glTF node index.

    Trimesh names a node's frame after the node, made unique in node order, and
    renames a node that collides with its base frame (trimesh/exchange/gltf.py).
    """
    from trimesh.exchange.gltf import DEFAULT_BASE_FRAME
    from trimesh.util import unique_name

    index, counts = {}, {}
    for i, node in enumerate(header.get("nodes", [])):
        index[unique_name(node.get("name", str(i)), index, counts=counts)] = i
    if DEFAULT_BASE_FRAME in index:
        i = index.pop(DEFAULT_BASE_FRAME)
        index[unique_name(DEFAULT_BASE_FRAME, set(index) | {DEFAULT_BASE_FRAME})] = i
    return index


def _bind_placement(header: dict, glob: dict, path: Path, bin_chunk) -> dict:
    """Mesh node index -> (4, 4) transform placing its vertices in the bind pose.

    See the module notes for the rule.
    """
    nodes = header.get("nodes", [])
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    buffers = {}
    bind, skin_anchor = {}, {}
    for s, skin in enumerate(header.get("skins", [])):
        joints = [j for j in skin.get("joints", []) if j in glob]
        if not joints:
            continue
        if "inverseBindMatrices" in skin:
            ibm = _read_mat4(header, skin["inverseBindMatrices"], path, bin_chunk, buffers)
            ibm = {j: ibm[k] for k, j in enumerate(skin["joints"]) if j in glob}
        else:
            ibm = {j: np.eye(4) for j in joints}  # the spec's default
        members = set(joints)

        def is_top(j):
            a = parent.get(j)
            while a is not None:
                if a in members:
                    return False
                a = parent.get(a)
            return True

        top = next(j for j in joints if is_top(j))
        anchor = glob[top] @ ibm[top]
        skin_anchor[s] = anchor
        for j in joints:
            # a joint shared by two skins keeps the first skin's bind pose
            if j not in bind:
                bind[j] = anchor @ _safe_inv(ibm[j], glob[j])

    placement = {}
    for i in glob:
        node = nodes[i]
        if "mesh" not in node:
            continue
        if "skin" in node and node["skin"] in skin_anchor:
            placement[i] = skin_anchor[node["skin"]]
            continue
        a = i
        while a is not None and a not in bind:
            a = parent.get(a)
        if a is None:
            placement[i] = glob[i]
        else:
            placement[i] = bind[a] @ _safe_inv(glob[a], None) @ glob[i]
    return placement


def _safe_inv(matrix: np.ndarray, fallback) -> np.ndarray:
    try:
        return np.linalg.inv(matrix)
    except np.linalg.LinAlgError:
        # a degenerate (zero-scale) joint: keep its stored placement
        return np.linalg.inv(fallback) if fallback is not None else np.eye(4)


def _read_mat4(header: dict, accessor_index: int, path: Path, bin_chunk, cache: dict) -> np.ndarray:
    """(count, 4, 4) float64 matrices of a MAT4 FLOAT accessor (spec §3.6.2)."""
    try:
        acc = header["accessors"][accessor_index]
        if acc.get("componentType") != 5126 or acc.get("type") != "MAT4":
            raise InputError(
                f"{path}: inverseBindMatrices accessor {accessor_index} is "
                f"{acc.get('type')}/{acc.get('componentType')}, expected MAT4/5126 (float)"
            )
        count = int(acc["count"])
        if "bufferView" not in acc:
            return np.tile(np.eye(4), (count, 1, 1))  # no data: zeros per spec; identity is the usable reading
        view = header["bufferViews"][acc["bufferView"]]
        data = _buffer(header, view.get("buffer", 0), path, bin_chunk, cache)
        start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        stride = view.get("byteStride", 64)
        rows = [
            np.frombuffer(data, dtype="<f4", count=16, offset=start + k * stride).reshape(4, 4).T for k in range(count)
        ]
    except InputError:
        raise
    except (KeyError, IndexError, ValueError, TypeError) as exc:
        raise InputError(f"{path}: cannot read skin inverseBindMatrices (accessor {accessor_index}): {exc}") from None
    return np.array(rows, dtype=np.float64).reshape(count, 4, 4)


def _buffer(header: dict, index: int, path: Path, bin_chunk, cache: dict) -> bytes:
    if index in cache:
        return cache[index]
    spec = header["buffers"][index]
    uri = spec.get("uri")
    if uri is None:
        if bin_chunk is None:
            raise InputError(f"{path}: buffer {index} has no uri and the file has no BIN chunk")
        data = bin_chunk
    elif uri.startswith("data:"):
        data = base64.b64decode(uri.split(",", 1)[1])
    else:
        from urllib.parse import unquote

        file = path.parent / unquote(uri)
        if not file.is_file():
            raise InputError(f"{path}: buffer file {uri!r} not found next to it")
        data = file.read_bytes()
    cache[index] = data
    return data
