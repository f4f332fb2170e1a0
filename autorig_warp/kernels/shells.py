"""Warp kernel of :mod:`autorig_warp.shells`: whether a mesh's triangles are
all connected, by union-find over its edges (one CPU thread)."""

import warp as wp


@wp.func
def find_root(parent: wp.array(dtype=wp.int32), i: int) -> int:
    """The root of ``i``'s set, halving the path on the way (Tarjan 1975)."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = int(parent[i])
    return i


@wp.kernel
def all_connected(
    edge_a: wp.array(dtype=wp.int64),
    edge_b: wp.array(dtype=wp.int64),
    firsts: wp.array(dtype=wp.int64),
    out_parent: wp.array(dtype=wp.int32),
    out_connected: wp.array(dtype=wp.int32),
):
    """One thread: the vertices joined along every edge (``edge_a[e]``,
    ``edge_b[e]``); ``out_connected[0]`` is 1 when all ``firsts`` (each
    triangle's first corner) end in one set, else 0. ``out_parent`` holds
    ``0 .. n-1`` on entry."""
    for e in range(edge_a.shape[0]):
        ra = find_root(out_parent, int(edge_a[e]))
        rb = find_root(out_parent, int(edge_b[e]))
        if ra != rb:
            # the larger root under the smaller: any rule gives the same sets
            if ra < rb:
                out_parent[rb] = ra
            else:
                out_parent[ra] = rb
    root = find_root(out_parent, int(firsts[0]))
    ok = int(1)
    for f in range(1, firsts.shape[0]):
        if find_root(out_parent, int(firsts[f])) != root:
            ok = 0
            break
    out_connected[0] = ok
