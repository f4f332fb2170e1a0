"""GLB assembly for :func:`autorig_warp.io.character.save_character`.

The arrays are made here (float32 normalisation of the weights, column-major
inverse bind matrices, index types that fit); pygltflib writes the JSON and the
GLB container (glTF 2.0 §4.4), so the chunk layout and padding are a
maintained library's, not ours. See character.py for the layout.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..pose import quat_from_matrix

_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY, _ELEMENTS = 34962, 34963
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


class _Packer:
    """One binary buffer: each array in its own 4-byte aligned bufferView (§3.6.2)."""

    def __init__(self):
        import pygltflib

        self.g = pygltflib
        self.chunks, self.size, self.views, self.accessors = [], 0, [], []

    def view(self, data: bytes, target=None) -> int:
        pad = -self.size % 4
        self.chunks.append(b"\x00" * pad)
        self.size += pad
        self.views.append(self.g.BufferView(buffer=0, byteOffset=self.size, byteLength=len(data), target=target))
        self.chunks.append(data)
        self.size += len(data)
        return len(self.views) - 1

    def add(self, array: np.ndarray, component: int, *, target=None, bounds=False, normalized=False) -> int:
        arr = np.ascontiguousarray(array)
        width = 1 if arr.ndim == 1 else arr.shape[1]
        acc = self.g.Accessor(
            bufferView=self.view(arr.tobytes(), target),
            componentType=component,
            count=len(arr),
            type=_TYPE[width],
            normalized=True if normalized else None,
        )
        if bounds:  # required for POSITION and animation inputs (§3.6.2.5, §3.11)
            flat = arr.reshape(len(arr), -1)
            acc.min = [float(v) for v in flat.min(axis=0)]
            acc.max = [float(v) for v in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def blob(self) -> bytes:
        return b"".join(self.chunks) + b"\x00" * (-self.size % 4)


def float32_weights(skin, columns: np.ndarray) -> tuple:
    """(index, weight) padded to a multiple of 4 slots, ``weight`` float32 rows
    summing to 1 in float32 (the remainder on the largest weight) and unused
    slots on joint 0 with weight 0: what the glTF validator checks (§3.7.3.1)."""
    index = columns[skin.index].astype(np.int64)
    weight = skin.weight.astype(np.float64)
    k = skin.influences
    slots = max(4, -(-k // 4) * 4)
    index = np.pad(index, ((0, 0), (0, slots - k)))
    weight = np.pad(weight, ((0, 0), (0, slots - k)))
    # largest first; the binding's own weights come sorted so (the sort would
    # be the identity, a stable one on rows already non-increasing), ~0.6 ms
    # of every character written
    if not (weight[:, :-1] >= weight[:, 1:]).all():
        order = np.argsort(-weight, axis=1, kind="stable")
        weight = np.take_along_axis(weight, order, axis=1)
        index = np.take_along_axis(index, order, axis=1)
    w32 = (weight / weight.sum(axis=1, keepdims=True)).astype(np.float32)
    w32[:, 0] = (1.0 - w32[:, 1:].astype(np.float64).sum(axis=1)).astype(np.float32)
    index[w32 == 0] = 0
    return index, w32


def _unit_normals(normals: np.ndarray) -> np.ndarray:
    n = normals.astype(np.float64)
    length = np.linalg.norm(n, axis=1)
    n[length <= 1e-12] = (0.0, 1.0, 0.0)  # a zero normal is invalid glTF; up is a harmless stand-in
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n.astype(np.float32)


def _vertex_attributes(pack: _Packer, mesh, rig, skin, scale: float) -> dict:
    attrs = {"POSITION": pack.add((mesh.vertices * scale).astype(np.float32), _FLOAT, target=_ARRAY, bounds=True)}
    if mesh.normals is not None:
        attrs["NORMAL"] = pack.add(_unit_normals(mesh.normals), _FLOAT, target=_ARRAY)
    if mesh.uvs is not None:
        uv = np.stack([mesh.uvs[:, 0], 1.0 - mesh.uvs[:, 1]], axis=1)  # glTF's origin is top-left
        attrs["TEXCOORD_0"] = pack.add(uv.astype(np.float32), _FLOAT, target=_ARRAY)
    if mesh.colors is not None:
        attrs["COLOR_0"] = pack.add(mesh.colors.astype(np.uint8), _UBYTE, target=_ARRAY, normalized=True)
    if skin is not None:
        position = {n: i for i, n in enumerate(rig.names)}
        columns = np.array([position[n] for n in skin.joints], np.int64)
        index, weight = float32_weights(skin, columns)
        joint_type, joint_dtype = (_UBYTE, np.uint8) if len(rig) <= 256 else (_USHORT, np.uint16)
        for s in range(index.shape[1] // 4):
            cols = slice(4 * s, 4 * s + 4)
            attrs[f"JOINTS_{s}"] = pack.add(index[:, cols].astype(joint_dtype), joint_type, target=_ARRAY)
            attrs[f"WEIGHTS_{s}"] = pack.add(np.ascontiguousarray(weight[:, cols]), _FLOAT, target=_ARRAY)
    return attrs


def _materials(pack: _Packer, mesh) -> tuple:
    """(materials, textures, images, samplers) of the mesh's material dicts (§3.9)."""
    g = pack.g
    materials, textures, images = [], [], []
    for m in mesh.materials:
        pbr = g.PbrMetallicRoughness(
            baseColorFactor=[float(c) for c in m.get("base_color", (1, 1, 1, 1))],
            metallicFactor=float(m.get("metallic", 1.0)),
            roughnessFactor=float(m.get("roughness", 1.0)),
        )
        if m.get("texture") and mesh.uvs is not None:  # a texture needs TEXCOORD_0 to be drawn
            images.append(g.Image(bufferView=pack.view(bytes(m["texture"])), mimeType=m.get("texture_mime") or "image/png"))
            textures.append(g.Texture(source=len(images) - 1, sampler=0))
            pbr.baseColorTexture = g.TextureInfo(index=len(textures) - 1)
        materials.append(
            g.Material(
                name=str(m.get("name", f"material_{len(materials)}")),
                pbrMetallicRoughness=pbr,
                doubleSided=bool(m.get("double_sided", False)),
                alphaMode=str(m.get("alpha_mode", "OPAQUE")),
            )
        )
    samplers = [g.Sampler(magFilter=9729, minFilter=9987, wrapS=10497, wrapT=10497)] if textures else []
    return materials, textures, images, samplers


def _primitives(pack: _Packer, mesh, attrs: dict) -> list:
    g = pack.g
    index_type, index_dtype = (_USHORT, np.uint16) if len(mesh.vertices) <= 65535 else (_UINT, np.uint32)
    groups = [(None, np.arange(len(mesh.faces)))]
    if mesh.face_material is not None:
        groups = [(int(k), np.flatnonzero(mesh.face_material == k)) for k in np.unique(mesh.face_material)]
    out = []
    for material, faces in groups:
        tri = mesh.faces[faces].ravel().astype(index_dtype)
        out.append(
            g.Primitive(
                attributes=g.Attributes(**attrs),
                indices=pack.add(tri, index_type, target=_ELEMENTS),
                material=material,
                mode=4,
            )
        )
    return out


def _joint_nodes(pack: _Packer, rig, scale: float) -> list:
    g = pack.g
    nodes = []
    for j, name in enumerate(rig.names):
        p = rig.parents[j]
        offset = rig.positions[j] - (rig.positions[p] if p >= 0 else 0.0)
        node = g.Node(name=name, translation=[float(v) for v in offset * scale], children=rig.children(j) or [])
        if np.all(np.isfinite(rig.end_sites[j])):
            node.extras = {"end_site": [float(v) for v in (rig.end_sites[j] - rig.positions[j]) * scale]}
        nodes.append(node)
    return nodes


def _animation(pack: _Packer, clip, rig, scale: float):
    g = pack.g
    position = {n: i for i, n in enumerate(rig.names)}
    missing = [n for n in clip.joints if n not in position]
    if missing:
        raise InputError(f"clip {clip.name!r} animates joints the rig does not have: {missing[:5]}")
    if clip.frames == 0:
        raise InputError(f"clip {clip.name!r} has no frames")
    times = pack.add((np.arange(clip.frames) * clip.frame_time).astype(np.float32), _FLOAT, bounds=True)
    quats = quat_from_matrix(clip.rotations)  # (f, j, 4) xyzw
    # one hemisphere from frame to frame, so interpolation takes the short way
    for f in range(1, len(quats)):
        flip = np.einsum("jq,jq->j", quats[f], quats[f - 1]) < 0
        quats[f, flip] *= -1
    samplers, channels = [], []
    for k, name in enumerate(clip.joints):
        samplers.append(g.AnimationSampler(input=times, output=pack.add(quats[:, k].astype(np.float32), _FLOAT),
                                           interpolation="LINEAR"))
        channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                           target=g.AnimationChannelTarget(node=position[name], path="rotation")))
    root = int(np.flatnonzero(rig.parents < 0)[0])
    moves = ((rig.positions[root] + clip.translation) * scale).astype(np.float32)
    samplers.append(g.AnimationSampler(input=times, output=pack.add(moves, _FLOAT), interpolation="LINEAR"))
    channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                       target=g.AnimationChannelTarget(node=root, path="translation")))
    return g.Animation(name=clip.name, samplers=samplers, channels=channels)


def build_glb(mesh, rig, skin, clips: list, scale: float) -> bytes:
    """The GLB bytes of a character (arguments checked by save_character)."""
    from .. import __version__

    pack = _Packer()
    g = pack.g
    attrs = _vertex_attributes(pack, mesh, rig, skin, scale)
    materials, textures, images, samplers = _materials(pack, mesh)
    primitives = _primitives(pack, mesh, attrs)
    nodes = _joint_nodes(pack, rig, scale)
    root = int(np.flatnonzero(rig.parents < 0)[0])
    mesh_name = mesh.name.rsplit(".", 1)[0] or "mesh"
    while mesh_name in set(rig.names):  # our own node: renamed rather than collide with a joint
        mesh_name += "_mesh"
    mesh_node = g.Node(name=mesh_name, mesh=0)
    skins = []
    if skin is not None:
        ibm = np.tile(np.eye(4), (len(rig), 1, 1))
        ibm[:, :3, 3] = -rig.positions * scale
        # column-major (§3.6.2.4): the transpose of each matrix, flattened
        ibm_acc = pack.add(ibm.transpose(0, 2, 1).reshape(-1, 16).astype(np.float32), _FLOAT)
        skins = [g.Skin(name="skin", joints=list(range(len(rig))), inverseBindMatrices=ibm_acc, skeleton=root,
                        extras={"method": skin.method, "influences": skin.influences})]
        mesh_node.skin = 0
    nodes.append(mesh_node)
    animations = [_animation(pack, clip, rig, scale) for clip in clips]
    blob = pack.blob()
    gltf = g.GLTF2(
        asset=g.Asset(version="2.0", generator=f"autorig_warp {__version__} (pygltflib)",
                      extras={"units": rig.units or "m", "to_metres": scale}),
        scene=0,
        scenes=[g.Scene(nodes=[root, len(nodes) - 1])],
        nodes=nodes,
        meshes=[g.Mesh(name=mesh_name, primitives=primitives)],
        skins=skins,
        materials=materials,
        textures=textures,
        images=images,
        samplers=samplers,
        animations=animations,
        accessors=pack.accessors,
        bufferViews=pack.views,
        buffers=[g.Buffer(byteLength=len(blob))],
    )
    gltf.set_binary_blob(blob)
    data = gltf.save_to_bytes()
    return b"".join(data) if isinstance(data, list) else bytes(data)
