"""Reference topology measures for the tests, written from their definitions
with numpy/scipy, independently of the Warp kernels."""

import numpy as np
from scipy import ndimage

S26 = np.ones((3, 3, 3), bool)
S6 = ndimage.generate_binary_structure(3, 1)
N18 = np.ones((3, 3, 3), bool)
N18[::2, ::2, ::2] = False  # the eight corners are not in N18
FACES = ((0, 1, 1), (2, 1, 1), (1, 0, 1), (1, 2, 1), (1, 1, 0), (1, 1, 2))


def components(mask) -> int:
    """26-connected object components."""
    return ndimage.label(mask, S26)[1]


def cavities(mask) -> int:
    """6-connected background components not connected to the outside."""
    bg = np.pad(~np.asarray(mask, bool), 1, constant_values=True)
    return ndimage.label(bg, S6)[1] - 1


def euler_number(mask) -> int:
    """Euler characteristic of the union of closed unit cubes (the topology of
    a 26-connected object): vertices - edges + faces - cubes, each counted once
    where any voxel it bounds is set."""
    m = np.pad(np.asarray(mask, bool), 1)
    cubes = int(m.sum())
    # a lattice cell k bounds the voxels k - s for s in the cell's 'spread' axes
    def count(axes):
        occ = np.zeros(np.array(m.shape) + 1, bool)
        shifts = [(0, 1) if a in axes else (0,) for a in range(3)]
        for sx in shifts[0]:
            for sy in shifts[1]:
                for sz in shifts[2]:
                    occ[sx : sx + m.shape[0], sy : sy + m.shape[1], sz : sz + m.shape[2]] |= m
        # keep only cells that exist: along non-spread axes the cell has the voxel's own extent
        sl = tuple(slice(None) if a in axes else slice(0, m.shape[a]) for a in range(3))
        return int(occ[sl].sum())

    vertices = count((0, 1, 2))
    edges = count((1, 2)) + count((0, 2)) + count((0, 1))
    faces = count((0,)) + count((1,)) + count((2,))
    return vertices - edges + faces - cubes


def is_simple_reference(cube) -> bool:
    """Bertrand & Malandain's characterisation, by counting components."""
    obj = np.array(cube, bool)
    obj[1, 1, 1] = False
    if ndimage.label(obj, S26)[1] != 1:
        return False
    bg = ~np.array(cube, bool) & N18
    bg[1, 1, 1] = False
    lab = ndimage.label(bg, S6)[0]
    touching = {lab[f] for f in FACES if lab[f] > 0}
    return len(touching) == 1


def simple_reference_batch(cubes) -> np.ndarray:
    """:func:`is_simple_reference` for many cubes at once: the cubes are laid
    side by side in one volume, one background voxel apart, and labelled by
    ``scipy.ndimage.label`` in a single call; components are then counted per
    cube."""
    cubes = np.asarray(cubes, bool).reshape(-1, 3, 3, 3)
    n = len(cubes)
    side = int(np.ceil(n ** (1 / 3)))
    cells = np.zeros((side**3, 4, 4, 4), bool)

    def per_cube_labels(member, structure):
        cells[:] = False
        cells[:n, :3, :3, :3] = member
        # (i, j, k, x, y, z) -> one volume of side*4 voxels per axis
        vol = cells.reshape(side, side, side, 4, 4, 4).transpose(0, 3, 1, 4, 2, 5).reshape(side * 4, side * 4, side * 4)
        lab = ndimage.label(vol, structure)[0]
        lab = lab.reshape(side, 4, side, 4, side, 4).transpose(0, 2, 4, 1, 3, 5).reshape(side**3, 4, 4, 4)
        return lab[:n, :3, :3, :3].reshape(n, 27)

    def count_distinct(lab):
        # distinct non-zero labels per row
        srt = np.sort(lab, axis=1)
        new = np.diff(srt, axis=1, prepend=0) != 0
        return (new & (srt > 0)).sum(axis=1)

    obj = cubes.copy()
    obj[:, 1, 1, 1] = False
    n_obj = count_distinct(per_cube_labels(obj, S26))
    bg = ~cubes & N18[None]
    bg[:, 1, 1, 1] = False
    lab6 = per_cube_labels(bg, S6)
    faces = [f[0] * 9 + f[1] * 3 + f[2] for f in FACES]
    n_bg = count_distinct(lab6[:, faces])
    return (n_obj == 1) & (n_bg == 1)


def has_2x2x2_block(mask) -> bool:
    m = np.asarray(mask, bool)
    block = m[:-1, :-1, :-1] & m[1:, :-1, :-1] & m[:-1, 1:, :-1] & m[:-1, :-1, 1:]
    block &= m[1:, 1:, :-1] & m[1:, :-1, 1:] & m[:-1, 1:, 1:] & m[1:, 1:, 1:]
    return bool(block.any())


def neighbourhoods(mask, index) -> np.ndarray:
    """(n, 3, 3, 3) bool cubes around the given voxel indices."""
    m = np.pad(np.asarray(mask, bool), 1)
    index = np.asarray(index) + 1
    offs = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)])
    pts = index[:, None, :] + offs[None, :, :]
    return m[pts[..., 0], pts[..., 1], pts[..., 2]].reshape(-1, 3, 3, 3)
