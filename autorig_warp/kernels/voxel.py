"""Warp kernels of §2 (voxelization): mark the voxels a triangle passes through.

Coordinates are *grid coordinates*: world position minus the grid origin,
divided by the pitch, so voxel ``(i, j, k)`` is the unit cube
``[i, i+1] x [j, j+1] x [k, k+1]`` and its centre is ``(i, j, k) + 0.5``.

Work is split into items of up to ``COLUMNS_PER_ITEM`` voxel columns of one
triangle (columns along its dominant normal axis, over its bounding box), so
that one large triangle does not serialise a GPU thread: ``count_items``
counts each triangle's items, ``wp.utils.array_scan`` turns the counts into
ends, and ``mark_surface`` runs one thread per item. Inside a column the
triangle's plane limits the range to a few voxels, and each of those is tested
with the exact separating-axis test (:func:`tri_box_overlap`).

All geometry is float64 (see ``voxelize.py`` for why float32 is not enough).
"""

import warp as wp


@wp.func
def axis_separates(
    axis: wp.vec3d,
    v0: wp.vec3d,
    v1: wp.vec3d,
    v2: wp.vec3d,
    half: wp.float64,
) -> bool:
    """True if ``axis`` separates the triangle from the box ``[-half, half]^3``.

    All three vertices are projected (Akenine-Möller projects only the ones
    that differ), so ANY axis gives a valid test: a badly rounded normal of a
    sliver triangle, or a zero axis from a degenerate edge, can only fail to
    separate, never separate wrongly.
    """
    p0 = wp.dot(axis, v0)
    p1 = wp.dot(axis, v1)
    p2 = wp.dot(axis, v2)
    r = half * (wp.abs(axis[0]) + wp.abs(axis[1]) + wp.abs(axis[2]))
    lo = wp.min(p0, wp.min(p1, p2))
    hi = wp.max(p0, wp.max(p1, p2))
    return lo > r or hi < -r


@wp.func
def unit_cross(a: int, e: wp.vec3d) -> wp.vec3d:
    """Cross product of the unit vector of axis ``a`` with ``e``, written out
    (the zero components are exact zeros, not rounded products)."""
    zero = wp.float64(0.0)
    if a == 0:
        return wp.vec3d(zero, -e[2], e[1])
    if a == 1:
        return wp.vec3d(e[2], zero, -e[0])
    return wp.vec3d(-e[1], e[0], zero)


@wp.func
def at_axes(d: int, k: int, a: int, ia: int, ib: int) -> wp.vec3i:
    """The index vector with ``k`` on axis ``d``, ``ia`` on axis ``a`` and
    ``ib`` on the remaining one."""
    i = wp.vec3i(0, 0, 0)
    for c in range(3):
        if c == d:
            i[c] = k
        elif c == a:
            i[c] = ia
        else:
            i[c] = ib
    return i


@wp.func
def tri_box_overlap(
    v0: wp.vec3d,
    v1: wp.vec3d,
    v2: wp.vec3d,
    half: wp.float64,
) -> bool:
    """Separating axis test of a triangle against the box ``[-half, half]^3``.

    The triangle is given relative to the box centre. The 13 candidate axes
    (Akenine-Möller 2001): the 3 box normals, the triangle normal, and the 9
    cross products of a box axis with a triangle edge. For a degenerate
    triangle the normal and some edges are zero and the remaining axes are
    exactly those of the segment (or point) against the box, so the test stays
    exact.
    """
    # box normals first: the cheapest and the most often separating
    for a in range(3):
        lo = wp.min(v0[a], wp.min(v1[a], v2[a]))
        hi = wp.max(v0[a], wp.max(v1[a], v2[a]))
        if lo > half or hi < -half:
            return False
    e0 = v1 - v0
    e1 = v2 - v1
    e2 = v0 - v2
    if axis_separates(wp.cross(e0, e1), v0, v1, v2, half):
        return False
    for a in range(3):
        if axis_separates(unit_cross(a, e0), v0, v1, v2, half):
            return False
        if axis_separates(unit_cross(a, e1), v0, v1, v2, half):
            return False
        if axis_separates(unit_cross(a, e2), v0, v1, v2, half):
            return False
    return True


@wp.func
def dominant_axis(n: wp.vec3d) -> int:
    """Axis along which ``|n|`` is largest (0 for a zero normal)."""
    ax = wp.abs(n[0])
    ay = wp.abs(n[1])
    az = wp.abs(n[2])
    if ay > ax and ay >= az:
        return 1
    if az > ax and az > ay:
        return 2
    return 0


@wp.func
def voxel_range_lo(x: wp.float64, tol: wp.float64) -> int:
    """First voxel index whose grown box ``[i - tol, i + 1 + tol]`` may reach
    down to ``x``, clamped to the interior (>= 1). ``x`` must be well inside
    the int range (callers clamp it first)."""
    # the extra 1e-9 makes x - tol exactly on an integer include the voxel below
    i = int(wp.floor(x - tol - wp.float64(1.0e-9)))
    return wp.max(i, 1)


@wp.func
def voxel_range_hi(x: wp.float64, tol: wp.float64, n: int) -> int:
    """Last voxel index whose grown box may reach up to ``x``, clamped to the
    interior ``[1, n - 2]``."""
    i = int(wp.floor(x + tol + wp.float64(1.0e-9)))
    return wp.min(i, n - 2)


@wp.func
def tri_lo(v0: wp.vec3d, v1: wp.vec3d, v2: wp.vec3d, tol: wp.float64) -> wp.vec3i:
    """Lower corner of the triangle's voxel bounding box (interior-clamped)."""
    return wp.vec3i(
        voxel_range_lo(wp.min(v0[0], wp.min(v1[0], v2[0])), tol),
        voxel_range_lo(wp.min(v0[1], wp.min(v1[1], v2[1])), tol),
        voxel_range_lo(wp.min(v0[2], wp.min(v1[2], v2[2])), tol),
    )


@wp.func
def tri_hi(v0: wp.vec3d, v1: wp.vec3d, v2: wp.vec3d, tol: wp.float64, shape: wp.vec3i) -> wp.vec3i:
    """Upper corner of the triangle's voxel bounding box (interior-clamped)."""
    return wp.vec3i(
        voxel_range_hi(wp.max(v0[0], wp.max(v1[0], v2[0])), tol, shape[0]),
        voxel_range_hi(wp.max(v0[1], wp.max(v1[1], v2[1])), tol, shape[1]),
        voxel_range_hi(wp.max(v0[2], wp.max(v1[2], v2[2])), tol, shape[2]),
    )


#: Columns one thread of ``mark_surface`` handles. Small triangles (a body's,
#: at R = 150, span ~4 columns) get one thread each, which keeps the per-thread
#: setup and search cheap on the CPU; a large triangle is cut into chunks of this
#: many columns, so that on a GPU it does not serialise one thread.
COLUMNS_PER_ITEM = wp.constant(16)


@wp.kernel
def count_items(
    tris: wp.array2d(dtype=wp.vec3d),
    shape: wp.vec3i,
    tol: wp.float64,
    out_counts: wp.array(dtype=wp.int64),
):
    """Per triangle: the number of work items of ``mark_surface``, i.e. the
    voxel columns (along its dominant normal axis) of its bounding box,
    ``COLUMNS_PER_ITEM`` to an item; 0 when the box is empty after clamping."""
    t = wp.tid()
    v0 = tris[t, 0]
    v1 = tris[t, 1]
    v2 = tris[t, 2]
    lo = tri_lo(v0, v1, v2, tol)
    hi = tri_hi(v0, v1, v2, tol, shape)
    d = dominant_axis(wp.cross(v1 - v0, v2 - v1))
    a = (d + 1) % 3
    b = (d + 2) % 3
    count = wp.int64(0)
    if hi[0] >= lo[0] and hi[1] >= lo[1] and hi[2] >= lo[2]:
        columns = wp.int64(hi[a] - lo[a] + 1) * wp.int64(hi[b] - lo[b] + 1)
        count = (columns + wp.int64(COLUMNS_PER_ITEM) - wp.int64(1)) / wp.int64(COLUMNS_PER_ITEM)
    out_counts[t] = count


@wp.func
def mark_columns(
    v0: wp.vec3d,
    v1: wp.vec3d,
    v2: wp.vec3d,
    item: wp.int64,
    per_item: int,
    shape: wp.vec3i,
    tol: wp.float64,
    out_labels: wp.array3d(dtype=wp.uint8),
):
    """Label 1 on the voxels of columns ``item * per_item`` up to (not
    including) ``(item + 1) * per_item`` of one triangle's box (its columns
    along its dominant normal axis) whose box, grown by ``tol``, the
    triangle meets (the work of :func:`mark_surface` and
    :func:`mark_surface_serial`)."""
    lo = tri_lo(v0, v1, v2, tol)
    hi = tri_hi(v0, v1, v2, tol, shape)
    n = wp.cross(v1 - v0, v2 - v1)
    d = dominant_axis(n)
    a = (d + 1) % 3
    b = (d + 2) % 3
    # a triangle has at most (1024 + 2)^2 columns: int32 is enough from here
    width_a = hi[a] - lo[a] + 1
    columns = width_a * (hi[b] - lo[b] + 1)
    first = int(item) * per_item
    last = wp.min(first + per_item, columns)

    # The range along d of each column is where the triangle's plane crosses
    # the column's footprint (grown by tol). The plane through v0 holds the
    # triangle only up to the rounding of n, which moves it by at most
    # ~eps * |e0| |e1| * extent / |n_d|; `slack` bounds that generously
    # (1e-9 >> float64 eps). Slivers and degenerate triangles get a large
    # slack, i.e. the full bounding box range: this is only a filter, the
    # exact test decides.
    nd = n[d]
    ext = wp.float64(hi[0] - lo[0] + hi[1] - lo[1] + hi[2] - lo[2] + 3)
    slack = ext
    if nd != wp.float64(0.0):
        slack = wp.float64(1.0e-4) + wp.float64(1.0e-9) * wp.length(v1 - v0) * wp.length(v2 - v1) * ext / wp.abs(nd)
    # |n_a|, |n_b| <= |n_d| (d is dominant), so the slopes are in [-1, 1]
    use_plane = slack < ext
    ca = wp.float64(0.0)
    cb = wp.float64(0.0)
    if use_plane:
        ca = -n[a] / nd
        cb = -n[b] / nd
    half = wp.float64(0.5) + tol

    for col in range(first, last):
        ia = lo[a] + col % width_a
        ib = lo[b] + col / width_a
        klo = lo[d]
        khi = hi[d]
        if use_plane:
            a0 = wp.float64(ia) - tol - v0[a]
            a1 = wp.float64(ia + 1) + tol - v0[a]
            b0 = wp.float64(ib) - tol - v0[b]
            b1 = wp.float64(ib + 1) + tol - v0[b]
            # p_d = v0_d + ca * da + cb * db is linear: extremes at the corners
            pmin = v0[d] + wp.min(ca * a0, ca * a1) + wp.min(cb * b0, cb * b1) - slack
            pmax = v0[d] + wp.max(ca * a0, ca * a1) + wp.max(cb * b0, cb * b1) + slack
            # the slack may reach ext: clamp to the box range before the conversion to int
            pmin = wp.clamp(pmin, wp.float64(klo - 1), wp.float64(khi + 1))
            pmax = wp.clamp(pmax, wp.float64(klo - 1), wp.float64(khi + 1))
            klo = wp.max(klo, voxel_range_lo(pmin, tol))
            khi = wp.min(khi, voxel_range_hi(pmax, tol, shape[d]))
        for k in range(klo, khi + 1):
            idx = at_axes(d, k, a, ia, ib)
            # Neighbouring triangles share most voxels: skip the test where one
            # of them already marked it. A stale read (another thread writing
            # at the same time) only costs a redundant test.
            if out_labels[idx[0], idx[1], idx[2]] != wp.uint8(0):
                continue
            c = wp.vec3d(
                wp.float64(idx[0]) + wp.float64(0.5),
                wp.float64(idx[1]) + wp.float64(0.5),
                wp.float64(idx[2]) + wp.float64(0.5),
            )
            if tri_box_overlap(v0 - c, v1 - c, v2 - c, half):
                out_labels[idx[0], idx[1], idx[2]] = wp.uint8(1)




@wp.kernel
def mark_surface(
    tris: wp.array2d(dtype=wp.vec3d),
    ends: wp.array(dtype=wp.int64),
    shape: wp.vec3i,
    tol: wp.float64,
    out_labels: wp.array3d(dtype=wp.uint8),
):
    """One thread per work item (up to ``COLUMNS_PER_ITEM`` columns of one
    triangle): label 1 on every voxel of those columns whose box, grown by
    ``tol``, the triangle meets.

    ``ends`` is the inclusive scan of :func:`count_items`; the triangle of a
    thread is the first one whose end is > the thread id (a triangle with no
    item has the same end as the one before it and is never chosen).
    Several threads may write 1 to the same voxel: the race is benign, every
    writer stores the same value.
    """
    tid = wp.int64(wp.tid())
    lo_t = int(0)
    hi_t = ends.shape[0] - 1
    while lo_t < hi_t:
        mid = (lo_t + hi_t) // 2
        if ends[mid] > tid:
            hi_t = mid
        else:
            lo_t = mid + 1
    t = lo_t
    start = wp.int64(0)
    if t > 0:
        start = ends[t - 1]
    item = tid - start

    mark_columns(tris[t, 0], tris[t, 1], tris[t, 2], item, COLUMNS_PER_ITEM, shape, tol, out_labels)


@wp.kernel
def mark_surface_serial(
    tris: wp.array2d(dtype=wp.vec3d),
    shape: wp.vec3i,
    tol: wp.float64,
    out_labels: wp.array3d(dtype=wp.uint8),
):
    """:func:`mark_surface` for the CPU, one thread per triangle doing all its
    columns: where threads run one after another, splitting a large triangle
    gains nothing, and there is no count, scan and search of the work items.
    The same voxels are marked (a voxel is marked when some triangle meets
    it; the order only decides which test finds it first)."""
    t = wp.tid()
    v0 = tris[t, 0]
    v1 = tris[t, 1]
    v2 = tris[t, 2]
    lo = tri_lo(v0, v1, v2, tol)
    hi = tri_hi(v0, v1, v2, tol, shape)
    if hi[0] >= lo[0] and hi[1] >= lo[1] and hi[2] >= lo[2]:  # as count_items: no item for an empty box
        mark_columns(v0, v1, v2, wp.int64(0), 1 << 30, shape, tol, out_labels)


@wp.kernel
def fill_by_winding(
    mesh: wp.uint64,
    shape: wp.vec3i,
    candidates: wp.array3d(dtype=wp.uint8),
    labels: wp.array3d(dtype=wp.uint8),
    out_labels: wp.array3d(dtype=wp.uint8),
):
    """Label 2 on each empty candidate voxel whose centre the mesh winds
    around (winding number > 1/2), for meshes with holes, where a flood fill
    from the margin would leak in. The mesh is in grid coordinates (voxel
    units). Voxels that are not candidates are known to be outside and skip
    the (costly) query."""
    i, j, k = wp.tid()
    if labels[i, j, k] != wp.uint8(0) or candidates[i, j, k] == wp.uint8(0):
        return
    if i == 0 or j == 0 or k == 0 or i == shape[0] - 1 or j == shape[1] - 1 or k == shape[2] - 1:
        return  # the margin stays empty
    c = wp.vec3(float(i) + 0.5, float(j) + 0.5, float(k) + 0.5)
    q = wp.mesh_query_point_sign_winding_number(mesh, c, 1.0e7, 2.0, 0.5)
    if q.result and q.sign < 0.0:
        out_labels[i, j, k] = wp.uint8(2)


@wp.kernel
def column_ends(
    voxels: wp.array(dtype=wp.int64),
    ny: int,
    nz: int,
    out_z: wp.array3d(dtype=wp.int32),
    out_y: wp.array3d(dtype=wp.int32),
    out_x: wp.array3d(dtype=wp.int32),
):
    """One thread: for every column of the grid along each axis, the index of
    its first and of its last non-empty voxel (``out_z[i, j] = (first,
    last)`` along Z, ``out_y[i, k]`` along Y, ``out_x[j, k]`` along X; left
    as initialised, first > last, where a column has none). ``voxels``: the
    flat (C-order) indices of the non-empty voxels, ascending."""
    for m in range(voxels.shape[0]):
        l = voxels[m]
        k = int(l % wp.int64(nz))
        j = int((l / wp.int64(nz)) % wp.int64(ny))
        i = int(l / (wp.int64(nz) * wp.int64(ny)))
        if out_z[i, j, 0] > k:
            out_z[i, j, 0] = k
        out_z[i, j, 1] = k
        if out_y[i, k, 0] > j:
            out_y[i, k, 0] = j
        out_y[i, k, 1] = j
        if out_x[j, k, 0] > i:
            out_x[j, k, 0] = i
        out_x[j, k, 1] = i


@wp.func
def hidden(ends_z: wp.array3d(dtype=wp.int32), ends_y: wp.array3d(dtype=wp.int32), ends_x: wp.array3d(dtype=wp.int32),
           i: int, j: int, k: int) -> bool:
    """Whether voxel (i, j, k) has a non-empty voxel on both sides along every
    axis: a voxel that has not sees the grid's boundary along a straight row
    of empty voxels."""
    return (ends_z[i, j, 0] < k and k < ends_z[i, j, 1] and ends_y[i, k, 0] < j and j < ends_y[i, k, 1]
            and ends_x[j, k, 0] < i and i < ends_x[j, k, 1])


# label values fill_enclosed gives voxels while it works (a wall to the search either way)
SEARCHED = wp.constant(wp.uint8(254))
LEAKED = wp.constant(wp.uint8(255))


@wp.func
def visit(labels: wp.array3d(dtype=wp.uint8), ends_z: wp.array3d(dtype=wp.int32), ends_y: wp.array3d(dtype=wp.int32),
          ends_x: wp.array3d(dtype=wp.int32), i: int, j: int, k: int, queue: wp.array(dtype=wp.vec3i), tail: int) -> int:
    """One neighbour of the search: queued if empty and hidden (returns the
    new tail), -1 if empty and not hidden (the piece reaches the outside)."""
    if labels[i, j, k] != wp.uint8(0):
        return tail
    if not hidden(ends_z, ends_y, ends_x, i, j, k):
        return -1
    labels[i, j, k] = SEARCHED
    queue[tail] = wp.vec3i(i, j, k)
    return tail + 1


@wp.kernel
def fill_enclosed(
    ends_z: wp.array3d(dtype=wp.int32),
    ends_y: wp.array3d(dtype=wp.int32),
    ends_x: wp.array3d(dtype=wp.int32),
    filled: wp.uint8,
    labels: wp.array3d(dtype=wp.uint8),
    out_queue: wp.array(dtype=wp.vec3i),
):
    """One thread: ``filled`` on every empty voxel that no path of empty
    voxels (through faces) links to the grid's boundary, for a grid whose
    boundary layer is all empty. A voxel that sees the boundary along a row
    (not :func:`hidden`) is linked; so the empty voxels that are not linked
    are the 6-connected pieces of hidden empty voxels that touch no unhidden
    empty voxel, and only the hidden ones are searched (breadth first,
    ``out_queue`` holding each piece's voxels), not the whole outside."""
    tail = int(0)
    for i in range(1, labels.shape[0] - 1):
        for j in range(1, labels.shape[1] - 1):
            for k in range(ends_z[i, j, 0] + 1, ends_z[i, j, 1]):
                if labels[i, j, k] != wp.uint8(0) or not hidden(ends_z, ends_y, ends_x, i, j, k):
                    continue
                start = tail
                labels[i, j, k] = SEARCHED
                out_queue[tail] = wp.vec3i(i, j, k)
                tail += 1
                head = int(start)
                leaks = bool(False)
                while head < tail:
                    p = out_queue[head]
                    head += 1
                    # a hidden voxel is inside the boundary layer: its neighbours are in the grid
                    for n in range(6):
                        axis = n // 2
                        step = 2 * (n % 2) - 1
                        got = visit(labels, ends_z, ends_y, ends_x, p[0] + wp.where(axis == 0, step, 0),
                                    p[1] + wp.where(axis == 1, step, 0), p[2] + wp.where(axis == 2, step, 0),
                                    out_queue, tail)
                        if got < 0:
                            leaks = True
                        else:
                            tail = got
                value = wp.where(leaks, LEAKED, filled)
                for m in range(start, tail):
                    p = out_queue[m]
                    labels[p[0], p[1], p[2]] = value
    # the pieces that reach the outside are empty again
    for m in range(tail):
        p = out_queue[m]
        if labels[p[0], p[1], p[2]] == LEAKED:
            labels[p[0], p[1], p[2]] = wp.uint8(0)
