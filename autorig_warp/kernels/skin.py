"""Warp kernels of the skin binding: geodesic distance from bones through the solid.

Geodesic voxel binding (Dionne and de Lasa, SCA 2013) needs, for every solid
voxel, its distance to each bone *through the solid*. Holding a full distance
field per bone costs bones x voxels work per sweep; instead every solid voxel
keeps a short list of its ``SLOTS`` nearest bones (bone id, distance), sorted
by distance, with distinct bones, and the lists are relaxed over the
26-neighbourhood until nothing changes (a label-correcting shortest-path
search, Bellman-Ford style, run in parallel over voxels). Edges cost their
length in voxels (1, sqrt 2, sqrt 3), so distances are those of the
26-connected voxel graph; the seeds start at their exact Euclidean distance to
the bone segment, not 0, which keeps sub-voxel precision near the bones.

The nearest bone of every voxel, and its distance, are exact graph distances
(each voxel's best entry comes from a neighbour's best entry). Entries past
the first are exact unless a bone is among a voxel's ``SLOTS`` nearest while
not among those of the neighbour its shortest path comes through; then the
entry is an upper bound (a real path's length), or missing. The tests check
both against scipy's Dijkstra.

Coordinates are grid coordinates: (world - origin) / pitch; voxel ``(i, j, k)``
has its centre at ``(i, j, k) + 0.5``. Empty list slots hold bone -1 and
distance ``FAR``.
"""

import warp as wp

#: Bones kept per voxel (the list length).
SLOTS = 8
#: Distance of an empty slot, in voxels.
FAR = 1.0e30

vecsf = wp.types.vector(length=SLOTS, dtype=wp.float32)
vecsi = wp.types.vector(length=SLOTS, dtype=wp.int32)


@wp.func
def list_insert(ld: vecsf, lb: vecsi, b: wp.int32, d: wp.float32):
    """Insert bone ``b`` at distance ``d`` into the sorted list ``(ld, lb)``.

    The list keeps one entry per bone (the smallest distance) and the
    ``SLOTS`` smallest overall. Returns the new list and 1 if it changed.
    """
    if d >= ld[wp.static(SLOTS - 1)]:
        return ld, lb, 0
    pos = int(-1)
    for s in range(wp.static(SLOTS)):
        if lb[s] == b:
            pos = s
    j = int(wp.static(SLOTS - 1))
    if pos >= 0:
        if d >= ld[pos]:
            return ld, lb, 0
        j = pos
    # shift the larger entries one slot down (overwriting b's old entry or the last)
    while j > 0 and ld[j - 1] > d:
        ld[j] = ld[j - 1]
        lb[j] = lb[j - 1]
        j -= 1
    ld[j] = d
    lb[j] = b
    return ld, lb, 1


@wp.func
def point_segment_distance(p: wp.vec3, a: wp.vec3, b: wp.vec3) -> float:
    """Euclidean distance from ``p`` to the segment ``ab`` (a point when a == b)."""
    ab = b - a
    den = wp.dot(ab, ab)
    t = float(0.0)
    if den > 0.0:
        t = wp.clamp(wp.dot(p - a, ab) / den, 0.0, 1.0)
    return wp.length(p - (a + t * ab))


@wp.func
def joint_excess(
    p: wp.vec3,
    b: int,
    seg_a: wp.array(dtype=wp.vec3),
    seg_b: wp.array(dtype=wp.vec3),
    seg_flags: wp.array(dtype=wp.vec2i),
    bone_first: wp.array(dtype=wp.int32),
) -> float:
    """How far ``p`` lies past bone ``b``'s joints along the axis of the
    bone's segment nearest ``p`` (the first of equally near ones): beyond the
    segment's end where that is a child joint, before its start where the
    bone has a weighted parent; 0 between (see
    :func:`autorig_warp.skin.bones.joint_excess`, its reference). The nearest
    segment's, not the least over the segments: a root's segment up the
    spine would otherwise excuse the root everywhere below it (the buttock
    under a hip joint)."""
    nearest = float(1.0e30)
    best = float(0.0)
    for s in range(bone_first[b], bone_first[b + 1]):
        ab = seg_b[s] - seg_a[s]
        length = wp.length(ab)
        excess = float(0.0)
        if length > 0.0:
            along = wp.dot(p - seg_a[s], ab) / length
            if seg_flags[s][0] != 0 and along > length:
                excess = along - length
            if seg_flags[s][1] != 0 and along < 0.0:
                excess = -along
        d = point_segment_distance(p, seg_a[s], seg_b[s])
        if d < nearest:
            nearest = d
            best = excess
    return best


#: A bone spanning this angle (radians) or more, seen from a vertex, is not
#: short from there (see :func:`bone_view`).
SPAN_ANGLE = 0.7
#: Spans below this count as this (a point-like bone: a bounded factor).
SPAN_FLOOR = 0.05


@wp.func
def bone_view(
    p: wp.vec3,
    n: wp.vec3,
    b: int,
    seg_a: wp.array(dtype=wp.vec3),
    seg_b: wp.array(dtype=wp.vec3),
    seg_flags: wp.array(dtype=wp.vec2i),
    bone_first: wp.array(dtype=wp.int32),
) -> wp.vec2:
    """How bone ``b`` is seen from ``p`` (normal ``n``), on its segment
    nearest ``p``: x, the cosine between the inward normal ``-n`` and the
    direction to the segment's nearest point (1 where ``n`` is zero or ``p``
    lies on the bone); y, the angle in radians the segment spans from ``p``
    (pi for a leaf's segment, whose length is ours, not the rig's).

    Both are bone glow's (Wareham and Lasenby 2008), whose weight is the
    integral over the bone of cos / r^2: a bone straight behind the surface
    lights it more than one beside it, a long bone more than a short one at
    the same distance."""
    best = float(1.0e30)
    cosine = float(1.0)
    span = float(3.14159265)
    for s in range(bone_first[b], bone_first[b + 1]):
        a = seg_a[s]
        ab = seg_b[s] - a
        den = wp.dot(ab, ab)
        t = float(0.0)
        if den > 0.0:
            t = wp.clamp(wp.dot(p - a, ab) / den, 0.0, 1.0)
        to_bone = a + t * ab - p
        d = wp.length(to_bone)
        if d < best:
            best = d
            cosine = 1.0
            if d > 0.0 and wp.length(n) > 0.0:
                cosine = -wp.dot(to_bone, n) / (d * wp.length(n))
            span = 3.14159265
            if seg_flags[s][0] != 0 and d > 0.0:
                ea = a - p
                eb = seg_b[s] - p
                span = wp.atan2(wp.length(wp.cross(ea, eb)), wp.dot(ea, eb))
    return wp.vec2(cosine, span)


@wp.kernel
def seed_bones(
    coords: wp.array(dtype=wp.vec3i),
    rows: wp.array(dtype=wp.int32),
    seg_a: wp.array(dtype=wp.vec3),
    seg_b: wp.array(dtype=wp.vec3),
    seg_bone: wp.array(dtype=wp.int32),
    radius: float,
    out_dist: wp.array(dtype=vecsf),
    out_bone: wp.array(dtype=vecsi),
):
    """Start the lists of the solid voxels ``rows`` (the candidates near some
    segment; the caller starts the others empty): the bones whose segment
    passes within ``radius`` voxels of the voxel's centre, at their exact
    distance; an empty list where none does."""
    i = rows[wp.tid()]
    c = coords[i]
    p = wp.vec3(float(c[0]) + 0.5, float(c[1]) + 0.5, float(c[2]) + 0.5)
    ld = vecsf()
    lb = vecsi()
    for s in range(wp.static(SLOTS)):
        ld[s] = wp.static(FAR)
        lb[s] = -1
    for s in range(seg_a.shape[0]):
        d = point_segment_distance(p, seg_a[s], seg_b[s])
        if d <= radius:
            ld, lb, changed = list_insert(ld, lb, seg_bone[s], d)
    out_dist[i] = ld
    out_bone[i] = lb


@wp.kernel
def relax_lists(
    coords: wp.array(dtype=wp.vec3i),
    index_map: wp.array3d(dtype=wp.int32),
    src_dist: wp.array(dtype=vecsf),
    src_bone: wp.array(dtype=vecsi),
    reverse: int,
    sweep: int,
    band: float,
    serial: int,
    out_dist: wp.array(dtype=vecsf),
    out_bone: wp.array(dtype=vecsi),
    out_stamp: wp.array(dtype=wp.int64),
    out_changed: wp.array(dtype=wp.int32),
):
    """One relaxation pass: each voxel takes its neighbours' entries plus the
    edge length and keeps the ``SLOTS`` best.

    With ``src`` and ``out`` the same arrays and a serial device (the CPU runs
    threads in order), this is a Gauss-Seidel sweep: later voxels see the
    updates of earlier ones in the same pass, and alternating ``reverse``
    carries distances both ways, so few passes are needed. On a parallel
    device the caller passes two buffers (a Jacobi step), which needs more
    passes but no ordering.

    Only bones within ``band`` times the voxel's nearest distance (plus two
    voxels) are carried: farther ones get no weight from any falloff worth
    using, and tracking them is most of the work.

    ``out_stamp[i]`` says when voxel ``i``'s list last changed, and a voxel
    merges only the neighbours that changed since its own last visit: the
    states before were merged then, and an entry a list refused once it
    refuses again (its last distance and its nearest only shrink). A voxel
    with no such neighbour merges nothing, so a pass costs little once most
    of the solid has settled. ``out_changed[0]`` counts voxels whose list
    changed. With ``serial`` (Gauss-Seidel on the CPU, threads in order) the
    time of a visit is ``sweep * n + tid`` (``sweep`` counted from 1, ``tid``
    the position in the pass), so a voxel skips the neighbours it saw
    already in this pass's order (half of them in a pass that runs the other
    way than the last); stamps start at -1 for seeds, -3 for empty lists.
    Otherwise (Jacobi) a stamp is the pass: a voxel merges the neighbours
    that changed in the last pass (this one writes the other buffer), seeds
    0, empty lists -1; a racing read of a stamp on a parallel device only
    sees a newer pass, which merges more, not less.
    """
    tid = wp.tid()
    n = coords.shape[0]
    i = tid
    if reverse != 0:
        i = n - 1 - tid
    now = wp.int64(sweep)
    seen = wp.int64(sweep - 2)
    if serial != 0:
        now = wp.int64(sweep) * wp.int64(n) + wp.int64(tid)
        seen = wp.int64(-2)
        if sweep > 1:
            before = i  # this voxel's position in the last pass, which ran the other way
            if reverse == 0:
                before = n - 1 - i
            seen = wp.int64(sweep - 1) * wp.int64(n) + wp.int64(before)
    c = coords[i]
    ld = src_dist[i]
    lb = src_bone[i]
    any_change = int(0)
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            for dz in range(-1, 2):
                steps = wp.abs(dx) + wp.abs(dy) + wp.abs(dz)
                if steps == 0:
                    continue
                j = index_map[c[0] + dx, c[1] + dy, c[2] + dz]
                if j < 0:
                    continue
                if out_stamp[j] <= seen:
                    continue  # merged already, and unchanged since
                step = wp.sqrt(float(steps))
                nd = src_dist[j]
                nb = src_bone[j]
                for s in range(wp.static(SLOTS)):
                    d = nd[s] + step
                    # entries are sorted: once one cannot enter, none after it can
                    if nb[s] < 0 or d >= ld[wp.static(SLOTS - 1)] or d > band * wp.min(ld[0], d) + 2.0:
                        break
                    ld, lb, changed = list_insert(ld, lb, nb[s], d)
                    any_change = any_change | changed
    if any_change != 0 or serial == 0:  # a list that stands is written only to a second (Jacobi) buffer
        out_dist[i] = ld
        out_bone[i] = lb
    if any_change != 0:
        out_stamp[i] = now
        wp.atomic_add(out_changed, 0, 1)


@wp.func
def sort_list(ld: vecsf, lb: vecsi):
    """The list ``(ld, lb)`` sorted by distance (insertion sort: SLOTS is small)."""
    for s in range(1, wp.static(SLOTS)):
        d = ld[s]
        b = lb[s]
        j = s
        while j > 0 and ld[j - 1] > d:
            ld[j] = ld[j - 1]
            lb[j] = lb[j - 1]
            j -= 1
        ld[j] = d
        lb[j] = b
    return ld, lb


@wp.kernel
def vertex_lists(
    points: wp.array(dtype=wp.vec3),
    index_map: wp.array3d(dtype=wp.int32),
    dist: wp.array(dtype=vecsf),
    bone: wp.array(dtype=vecsi),
    seg_a: wp.array(dtype=wp.vec3),
    seg_b: wp.array(dtype=wp.vec3),
    seg_flags: wp.array(dtype=wp.vec2i),
    bone_first: wp.array(dtype=wp.int32),
    penalty: float,
    normals: wp.array(dtype=wp.vec3),
    facing: float,
    span_power: float,
    out_dist: wp.array(dtype=vecsf),
    out_bone: wp.array(dtype=vecsi),
    out_found: wp.array(dtype=wp.int32),
):
    """Each vertex reads the 2 x 2 x 2 voxels whose centres surround it: a
    bone's distance is the smallest voxel distance plus the voxel centre's
    Euclidean distance to the vertex. ``out_found`` is 0 where none of the
    eight voxels is solid (the caller falls back).

    Then each entry gets ``penalty`` times its :func:`joint_excess` added
    and the list is sorted again. Segments are sorted by bone: bone ``b``'s
    are ``bone_first[b]`` to ``bone_first[b + 1]``; ``seg_flags`` says, for
    each, whether its end is a child joint of the bone (x) and whether the
    bone has a parent that takes weight (y).

    Last, with :func:`bone_view`'s cosine ``c`` (at the vertex's outward
    normal ``normals[v]``) and span ``phi``, each entry is multiplied by
    ``1 + facing * (1 - c) / 2`` (1 for a bone straight behind the surface,
    up to ``1 + facing`` for one in front of it) and by
    ``(SPAN_ANGLE / clamp(phi, SPAN_FLOOR, SPAN_ANGLE)) ** span_power`` (1
    for a bone that spans SPAN_ANGLE or more from the vertex, more for a short
    one seen from afar)."""
    v = wp.tid()
    p = points[v]
    ld = vecsf()
    lb = vecsi()
    for s in range(wp.static(SLOTS)):
        ld[s] = wp.static(FAR)
        lb[s] = -1
    nx = index_map.shape[0]
    ny = index_map.shape[1]
    nz = index_map.shape[2]
    x0 = int(wp.floor(p[0] - 0.5))
    y0 = int(wp.floor(p[1] - 0.5))
    z0 = int(wp.floor(p[2] - 0.5))
    found = int(0)
    for dx in range(2):
        for dy in range(2):
            for dz in range(2):
                x = x0 + dx
                y = y0 + dy
                z = z0 + dz
                if x < 0 or y < 0 or z < 0 or x >= nx or y >= ny or z >= nz:
                    continue
                j = index_map[x, y, z]
                if j < 0:
                    continue
                found = 1
                centre = wp.vec3(float(x) + 0.5, float(y) + 0.5, float(z) + 0.5)
                off = wp.length(p - centre)
                nd = dist[j]
                nb = bone[j]
                for s in range(wp.static(SLOTS)):
                    if nb[s] < 0:
                        break
                    ld, lb, changed = list_insert(ld, lb, nb[s], nd[s] + off)
    if penalty > 0.0 or facing > 0.0 or span_power > 0.0:
        n = normals[v]
        for s in range(wp.static(SLOTS)):
            if lb[s] >= 0:
                if penalty > 0.0:
                    ld[s] = ld[s] + penalty * joint_excess(p, lb[s], seg_a, seg_b, seg_flags, bone_first)
                if facing > 0.0 or span_power > 0.0:
                    view = bone_view(p, n, lb[s], seg_a, seg_b, seg_flags, bone_first)
                    ld[s] = ld[s] * (1.0 + 0.5 * facing * (1.0 - view[0]))
                    if span_power > 0.0:
                        span = wp.clamp(view[1], wp.static(SPAN_FLOOR), wp.static(SPAN_ANGLE))
                        ld[s] = ld[s] * wp.pow(wp.static(SPAN_ANGLE) / span, span_power)
        # the penalty and the view factors may reorder the entries
        ld, lb = sort_list(ld, lb)
    out_dist[v] = ld
    out_bone[v] = lb
    out_found[v] = found
