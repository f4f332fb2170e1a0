"""Warp kernels of §3: directional sequential thinning (Palágyi et al. 2001).

The 3x3x3 neighbourhood of a voxel is packed into the low 27 bits of a uint32:
bit ``n = (dx + 1) * 9 + (dy + 1) * 3 + (dz + 1)`` holds the voxel at offset
(dx, dy, dz); bit 13 is the voxel itself. Connectivity inside the neighbourhood
is then a few shifts and masks (a dilation by one voxel), so the simple-point
test needs no lookup table and no recursion.

The volume is a flat uint8 array in C order with a background border of at
least one voxel, so a neighbour index never leaves the array.
"""

import warp as wp


def _bits(pred) -> int:
    """27-bit mask of the neighbourhood positions whose offset satisfies ``pred``."""
    mask = 0
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                if pred(dx, dy, dz):
                    mask |= 1 << ((dx + 1) * 9 + (dy + 1) * 3 + (dz + 1))
    return mask


CENTER_BIT = wp.constant(wp.uint32(1 << 13))
ALL27 = wp.constant(wp.uint32((1 << 27) - 1))
# N18(p) without p: offsets with at most two non-zero coordinates
N18_STAR = wp.constant(wp.uint32(_bits(lambda x, y, z: 0 < abs(x) + abs(y) + abs(z) <= 2)))
# the six face neighbours of p
FACES6 = wp.constant(wp.uint32(_bits(lambda x, y, z: abs(x) + abs(y) + abs(z) == 1)))
# positions whose z (y) offset is -1 or +1: shifts along z (y) must not wrap across them
Z_LO = wp.constant(wp.uint32(_bits(lambda x, y, z: z == -1)))
Z_HI = wp.constant(wp.uint32(_bits(lambda x, y, z: z == 1)))
Y_LO = wp.constant(wp.uint32(_bits(lambda x, y, z: y == -1)))
Y_HI = wp.constant(wp.uint32(_bits(lambda x, y, z: y == 1)))


@wp.func
def dilate6(m: wp.uint32) -> wp.uint32:
    """Grow a neighbourhood bit set by its 6-neighbours (faces) inside the 3x3x3 cube."""
    g = m
    g = g | ((m << wp.uint32(1)) & ~Z_LO) | ((m >> wp.uint32(1)) & ~Z_HI)
    g = g | ((m << wp.uint32(3)) & ~Y_LO) | ((m >> wp.uint32(3)) & ~Y_HI)
    g = g | (m << wp.uint32(9)) | (m >> wp.uint32(9))
    return g & ALL27


@wp.func
def dilate26(m: wp.uint32) -> wp.uint32:
    """Grow a neighbourhood bit set by its 26-neighbours: the 3x3x3 box is
    separable, so dilate along z, then y, then x."""
    g = m | ((m << wp.uint32(1)) & ~Z_LO) | ((m >> wp.uint32(1)) & ~Z_HI)
    # mask before the x shift: y shifts past bit 26 would come back down by >> 9
    g = (g | ((g << wp.uint32(3)) & ~Y_LO) | ((g >> wp.uint32(3)) & ~Y_HI)) & ALL27
    g = g | (g << wp.uint32(9)) | (g >> wp.uint32(9))
    return g & ALL27


@wp.func
def lowest_bit(m: wp.uint32) -> wp.uint32:
    return m & (~m + wp.uint32(1))


@wp.func
def is_simple(nb: wp.uint32) -> bool:
    """Simple-point test for (26, 6) adjacency from its definition.

    Bertrand & Malandain (1994): p is simple iff the object voxels of N26*(p)
    form exactly one 26-component, and the background voxels of N18(p) that are
    6-adjacent to p form exactly one 6-component inside N18(p).

    ``nb`` is the packed 3x3x3 neighbourhood (bit 13, p itself, is ignored).
    """
    obj = nb & ALL27 & ~CENTER_BIT
    if obj == wp.uint32(0):
        return False  # isolated point: deleting it removes a component
    # one 26-component: flood from one object voxel must reach all of them
    comp = lowest_bit(obj)
    grown = dilate26(comp) & obj
    while grown != comp:
        comp = grown
        grown = dilate26(comp) & obj
    if comp != obj:
        return False
    # one 6-component of background in N18 touching p through a face
    bg = ~nb & N18_STAR
    seeds = bg & FACES6
    if seeds == wp.uint32(0):
        return False  # interior point: deleting it makes a cavity
    comp = lowest_bit(seeds)
    grown = dilate6(comp) & bg
    while grown != comp:
        comp = grown
        grown = dilate6(comp) & bg
    return (seeds & ~comp) == wp.uint32(0)


@wp.func
def is_end(nb: wp.uint32) -> bool:
    """Curve end point: exactly one object voxel among the 26 neighbours."""
    obj = nb & ALL27 & ~CENTER_BIT
    return obj != wp.uint32(0) and (obj & (obj - wp.uint32(1))) == wp.uint32(0)


@wp.func
def gather(vol: wp.array(dtype=wp.uint8), l: int, sx: int, sy: int) -> wp.uint32:
    """Pack the 3x3x3 neighbourhood of flat index ``l`` (strides sx, sy, 1)."""
    nb = wp.uint32(0)
    bit = wp.uint32(1)
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            base = l + dx * sx + dy * sy
            for dz in range(-1, 2):
                if vol[base + dz] != wp.uint8(0):
                    nb = nb | bit
                bit = bit << wp.uint32(1)
    return nb


@wp.kernel
def find_candidates(
    vol: wp.array(dtype=wp.uint8),
    order: wp.array(dtype=wp.int32),
    direction_offset: int,
    sx: int,
    sy: int,
    out_flag: wp.array(dtype=wp.uint8),
):
    """Step 1 of a sub-iteration, in parallel: flag the deletion candidates of
    one direction. ``order[i]`` is a flat voxel index; a candidate is an object
    voxel whose neighbour in the direction is background, that is simple and is
    not a curve end point."""
    i = wp.tid()
    l = int(order[i])
    flag = wp.uint8(0)
    if vol[l] != wp.uint8(0) and vol[l + direction_offset] == wp.uint8(0):
        nb = gather(vol, l, sx, sy)
        if not is_end(nb) and is_simple(nb):
            flag = wp.uint8(1)
    out_flag[i] = flag


@wp.kernel
def delete_sequential(
    order: wp.array(dtype=wp.int32),
    flag: wp.array(dtype=wp.uint8),
    count: int,
    sx: int,
    sy: int,
    vol: wp.array(dtype=wp.uint8),
    out_deleted: wp.array(dtype=wp.int32),
):
    """Step 3 of a sub-iteration, one thread: walk the candidates in ``order``
    and delete each one that is still simple and still not an end point in the
    current volume. Deleting one simple point at a time is what keeps the
    topology (a set of simple points deleted at once may not be simple)."""
    deleted = int(0)
    for i in range(count):
        if flag[i] != wp.uint8(0):
            l = int(order[i])
            nb = gather(vol, l, sx, sy)
            if not is_end(nb) and is_simple(nb):
                vol[l] = wp.uint8(0)
                deleted += 1
    out_deleted[0] = out_deleted[0] + deleted


@wp.kernel
def simple_and_end(
    nbs: wp.array(dtype=wp.uint32),
    out_simple: wp.array(dtype=wp.uint8),
    out_end: wp.array(dtype=wp.uint8),
):
    """Evaluate the two point tests on packed neighbourhoods (for tests and
    for the thinness check of a result)."""
    i = wp.tid()
    nb = nbs[i]
    out_simple[i] = wp.where(is_simple(nb), wp.uint8(1), wp.uint8(0))
    out_end[i] = wp.where(is_end(nb), wp.uint8(1), wp.uint8(0))
