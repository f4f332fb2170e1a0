"""The geometric records: the mesh, the voxel grid, the skeleton voxels and graph, the landmarks."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._base import _frozen_array, _set
from .rig import ROLE_NAMES

__all__ = ["Mesh", "VoxelGrid", "SkeletonVoxels", "SkeletonGraph", "Landmarks", "END", "FLOW", "INTERNAL"]


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh with every part merged into one vertex and face list.

    Attributes
    ----------
    vertices : (n, 3) float64
        Vertex positions in the canonical frame (+Y up). Finite.
    faces : (m, 3) int64
        Vertex indices of each triangle, all in ``[0, n)``.
    to_source : (3, 3) float64
        Rotation taking canonical coordinates back to the file's own frame
        (identity when the file is already +Y up). Outputs are written with it.
    name : str
        Where the mesh came from (file name), for messages.
    normals : (n, 3) float32 or None
        Unit vertex normals in the canonical frame, where the file had them.
    uvs : (n, 2) float32 or None
        Texture coordinates, origin at the image's bottom-left (OBJ/trimesh
        convention; glTF's top-left origin is flipped on reading and writing).
    colors : (n, 4) uint8 or None
        Vertex colours, RGBA.
    materials : tuple of dict
        The file's materials, each ``{"name", "base_color": [r, g, b, a],
        "metallic", "roughness", "double_sided", "alpha_mode", "texture":
        encoded image bytes or None, "texture_mime"}`` (glTF 2.0 §3.9,
        metallic-roughness, base colour only).
    face_material : (m,) int32 or None
        Index into ``materials`` of each face; None when there are none.
    """

    vertices: np.ndarray
    faces: np.ndarray
    to_source: np.ndarray = field(default_factory=lambda: np.eye(3))
    name: str = "mesh"
    normals: np.ndarray | None = None
    uvs: np.ndarray | None = None
    colors: np.ndarray | None = None
    materials: tuple = ()
    face_material: np.ndarray | None = None

    def __post_init__(self):
        _set(self, "vertices", _frozen_array(self.vertices, np.float64, "Mesh.vertices", (None, 3)))
        _set(self, "faces", _frozen_array(self.faces, np.int64, "Mesh.faces", (None, 3)))
        _set(self, "to_source", _frozen_array(self.to_source, np.float64, "Mesh.to_source", (3, 3)))
        n = len(self.vertices)
        # optional surface attributes travel with the mesh so the export keeps them
        for attr, dtype, width in (("normals", np.float32, 3), ("uvs", np.float32, 2), ("colors", np.uint8, 4)):
            if getattr(self, attr) is not None:
                _set(self, attr, _frozen_array(getattr(self, attr), dtype, f"Mesh.{attr}", (n, width)))
        _set(self, "materials", tuple(dict(m) for m in self.materials))
        if self.face_material is not None:
            fm = _frozen_array(self.face_material, np.int32, "Mesh.face_material", (len(self.faces),))
            if len(fm) and (fm.min() < 0 or fm.max() >= len(self.materials)):
                raise ValueError(f"Mesh.face_material must index the {len(self.materials)} materials")
            _set(self, "face_material", fm)
        if not np.all(np.isfinite(self.vertices)):
            raise ValueError(f"{self.name}: vertex coordinates must be finite, found NaN or infinity")
        if len(self.faces) and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise ValueError(
                f"{self.name}: face indices must lie in [0, {len(self.vertices)}), "
                f"got [{self.faces.min()}, {self.faces.max()}]"
            )

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float: min and max corner of the vertices that faces use."""
        if len(self.faces):
            used = np.zeros(len(self.vertices), bool)
            used[self.faces.ravel()] = True  # a mask: np.unique would sort every index
            used = self.vertices[used]
        else:
            used = self.vertices
        return np.stack([used.min(axis=0), used.max(axis=0)])

    @property
    def height(self) -> float:
        """Extent along the up (Y) axis, over the vertices that faces use."""
        y = self.vertices[:, 1]
        if len(self.faces):
            y = y[self.faces.ravel()]  # one column only: a tenth of ``bounds``' cost, asked once a fit
        return float(y.max() - y.min())


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """A labelled voxel grid (§2 of the paper).

    Attributes
    ----------
    labels : (X, Y, Z) uint8
        0 empty, 1 surface (a triangle passes through the voxel), 2 filled
        (interior: not reachable from the margin through empty voxels), 3
        inner surface (a surface inside the solid, where a mesh has several
        shells; it counts as filled). As in the paper, labels > 1 are filled.
    origin : (3,) float64
        World position of the corner of voxel (0, 0, 0). Voxel centres are
        ``origin + (index + 0.5) * pitch``.
    pitch : float
        Edge length of the cubic voxels, in mesh units.
    """

    labels: np.ndarray
    origin: np.ndarray
    pitch: float

    EMPTY = 0
    SURFACE = 1
    FILLED = 2
    INNER_SURFACE = 3

    def __post_init__(self):
        _set(self, "labels", _frozen_array(self.labels, np.uint8, "VoxelGrid.labels", (None, None, None)))
        _set(self, "origin", _frozen_array(self.origin, np.float64, "VoxelGrid.origin", (3,)))
        pitch = float(self.pitch)
        if not (np.isfinite(pitch) and pitch > 0):
            raise ValueError(f"VoxelGrid.pitch must be a positive finite number, got {self.pitch!r}")
        _set(self, "pitch", pitch)

    @property
    def shape(self) -> tuple:
        return self.labels.shape

    @property
    def surface(self) -> np.ndarray:
        """(X, Y, Z) bool: surface voxels."""
        return self.labels == self.SURFACE

    @property
    def filled(self) -> np.ndarray:
        """(X, Y, Z) bool: interior voxels, the ones the paper thins."""
        return self.labels >= self.FILLED

    @property
    def solid(self) -> np.ndarray:
        """(X, Y, Z) bool: every non-empty voxel."""
        return self.labels != self.EMPTY

    def centers(self, index) -> np.ndarray:
        """World positions of voxel centres.

        Parameters
        ----------
        index : (n, 3) int
            Voxel indices.

        Returns
        -------
        (n, 3) float64
        """
        return self.origin + (np.asarray(index, dtype=np.float64) + 0.5) * self.pitch


@dataclass(frozen=True, eq=False)
class SkeletonVoxels:
    """A one-voxel-thin curve skeleton on a grid's lattice (§3).

    Attributes
    ----------
    mask : (X, Y, Z) bool
        Skeleton voxels.
    origin : (3,) float64
        Same as the grid it was thinned from.
    pitch : float
        Same as the grid it was thinned from.
    iterations : int
        Full thinning iterations (six sub-iterations each) that were run.
    """

    mask: np.ndarray
    origin: np.ndarray
    pitch: float
    iterations: int = 0

    def __post_init__(self):
        _set(self, "mask", _frozen_array(self.mask, bool, "SkeletonVoxels.mask", (None, None, None)))
        _set(self, "origin", _frozen_array(self.origin, np.float64, "SkeletonVoxels.origin", (3,)))
        pitch = float(self.pitch)
        if not (np.isfinite(pitch) and pitch > 0):
            raise ValueError(f"SkeletonVoxels.pitch must be a positive finite number, got {self.pitch!r}")
        _set(self, "pitch", pitch)
        _set(self, "iterations", int(self.iterations))

    @property
    def indices(self) -> np.ndarray:
        """(n, 3) int64: indices of the skeleton voxels, in C order."""
        return np.argwhere(self.mask)

    @property
    def points(self) -> np.ndarray:
        """(n, 3) float64: world positions of the skeleton voxel centres, in C order."""
        return self.origin + (self.indices + 0.5) * self.pitch


#: Point kinds of a skeleton graph (§4.1), by their number of 26-neighbours.
END, FLOW, INTERNAL = 1, 2, 3


@dataclass(frozen=True, eq=False)
class SkeletonGraph:
    """The skeleton as a graph of voxels (§4.1, §4.3).

    Only the main 26-component of the skeleton is kept (the others are counted
    in ``dropped_components``); short spurs are pruned and loops broken first,
    so the graph is a tree.

    Attributes
    ----------
    points : (p, 3) int64
        Voxel indices of the graph's points on the grid lattice.
    positions : (p, 3) float64
        World positions of their centres.
    kind : (p,) uint8
        END (1 neighbour), FLOW (2) or INTERNAL (> 2), counted on ``edges``.
    edges : (e, 2) int64
        Pairs of 26-adjacent points, ``i < j``.
    merged : (p,) int64
        For an internal point, the internal point it was merged into (§4.3:
        internal points closer than the merge distance collapse onto the one
        with the most neighbours); -1 for end and flow points.
    junctions : (q,) int64
        The merged internal points that remain (each ``merged[i] == i``).
    branches : tuple of (n_i,) int64 arrays
        Ordered point paths between key points (end points and junctions),
        both ends included.
    origin : (3,) float64
    pitch : float
    dropped_components : int
        Skeleton components other than the main one, dropped.
    pruned_spurs : int
        Branches from a junction to an end point shorter than the spur length,
        removed.
    loops_broken : int
        Edges removed to make the graph a tree.
    """

    points: np.ndarray
    positions: np.ndarray
    kind: np.ndarray
    edges: np.ndarray
    merged: np.ndarray
    junctions: np.ndarray
    branches: tuple
    origin: np.ndarray
    pitch: float
    dropped_components: int = 0
    pruned_spurs: int = 0
    loops_broken: int = 0

    def __post_init__(self):
        _set(self, "points", _frozen_array(self.points, np.int64, "SkeletonGraph.points", (None, 3)))
        p = len(self.points)
        _set(self, "positions", _frozen_array(self.positions, np.float64, "SkeletonGraph.positions", (p, 3)))
        _set(self, "kind", _frozen_array(self.kind, np.uint8, "SkeletonGraph.kind", (p,)))
        _set(self, "edges", _frozen_array(np.reshape(self.edges, (-1, 2)), np.int64, "SkeletonGraph.edges", (None, 2)))
        _set(self, "merged", _frozen_array(self.merged, np.int64, "SkeletonGraph.merged", (p,)))
        _set(self, "junctions", _frozen_array(self.junctions, np.int64, "SkeletonGraph.junctions", (None,)))
        _set(self, "branches", tuple(_frozen_array(b, np.int64, "SkeletonGraph.branches[i]", (None,)) for b in self.branches))
        _set(self, "origin", _frozen_array(self.origin, np.float64, "SkeletonGraph.origin", (3,)))
        _set(self, "pitch", float(self.pitch))
        if len(self.edges) and (self.edges.min() < 0 or self.edges.max() >= p):
            raise ValueError(f"SkeletonGraph.edges must index the {p} points")

    @property
    def ends(self) -> np.ndarray:
        """(k,) int64: indices of the end points."""
        return np.flatnonzero(self.kind == END)


@dataclass(frozen=True, eq=False)
class Landmarks:
    """The skeleton points matched to the rig's root and limb ends (§4.4).

    Attributes
    ----------
    root : (3,) float64
        Where the rig's root goes: the gravity centre of the filled voxels
        (§4.2) for the paper's correspondence, the pelvis for the tree's.
    head, hand_l, hand_r, foot_l, foot_r : (3,) float64
        World positions of the matched skeleton end points (``_l`` = the
        character's left, +X).
    index : dict
        Role name -> index of the point in the SkeletonGraph (also
        ``"pelvis"`` and ``"chest"`` when they were found).
    octant : dict
        Role name -> the octant label it was taken from (e.g. "Q1-1").
    box : (2, 3) float64
        The skeleton's axis-aligned bounding box the octants split.
    pelvis, chest : (3,) float64 or None
        The skeleton tree's junctions where the legs and the spine meet and
        where the arms and the neck meet
        (:func:`autorig_warp.tree.correspond_tree`); None from the paper's
        octant correspondence, which does not find them.
    """

    root: np.ndarray
    head: np.ndarray
    hand_l: np.ndarray
    hand_r: np.ndarray
    foot_l: np.ndarray
    foot_r: np.ndarray
    index: dict = field(default_factory=dict)
    octant: dict = field(default_factory=dict)
    box: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    pelvis: np.ndarray | None = None
    chest: np.ndarray | None = None

    def __post_init__(self):
        for name in ROLE_NAMES:
            _set(self, name, _frozen_array(getattr(self, name), np.float64, f"Landmarks.{name}", (3,)))
        for name in ("pelvis", "chest"):
            if getattr(self, name) is not None:
                _set(self, name, _frozen_array(getattr(self, name), np.float64, f"Landmarks.{name}", (3,)))
        _set(self, "box", _frozen_array(self.box, np.float64, "Landmarks.box", (2, 3)))
        _set(self, "index", dict(self.index))
        _set(self, "octant", dict(self.octant))

    def as_dict(self) -> dict:
        """Role name -> (3,) position."""
        return {name: getattr(self, name) for name in ROLE_NAMES}
