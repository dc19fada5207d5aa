"""Warp kernels of the Morton layout's decoder (``engine_warp.layout_morton.read``).

Every size these kernels index with has been checked against the header and the stream lengths by
``engine_warp.layout_morton.read`` before the launch (the kernels run unchecked, compiled C++ on the
CPU), so a damaged file is a CodecError raised in Python, never an access outside an array. ``*_serial``
kernels run one thread (see ``kernels_encode``). N voxels, R stored rows, M = R - E rows that are not
exceptions.
"""

# warp kernels need int(0) to declare mutable locals and int(...) to widen unsigned bytes
# ruff: noqa: UP018, RUF046

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def octree_count_serial(masks: wp.array(dtype=wp.uint8), start: int, n: int, popcount: wp.array(dtype=wp.int32),
                        totals: wp.array(dtype=wp.int32), last: int, histogram: wp.array(dtype=wp.int32)):
    """One thread over masks[start:start + n]: totals = (children, empty masks); with ``last``, the
    masks' histogram (256,) (the octree's last level: its children's block contexts ``8 mask + slot``)."""
    children = int(0)
    empty = int(0)
    for i in range(n):
        m = int(masks[start + i])
        children = children + popcount[m]
        if m == 0:
            empty = empty + 1
        if last != 0:
            histogram[m] = histogram[m] + 1
    totals[0] = children
    totals[1] = empty


@wp.kernel
def octree_expand_serial(masks: wp.array(dtype=wp.uint8), start: int, n: int, xyz: wp.array2d(dtype=wp.int32),
                         child: wp.array2d(dtype=wp.int32)):
    """One thread: the children (sum of popcounts, 3) of the n nodes xyz (n, 3) with masks
    masks[start:start + n], in Morton order (slot s = 4 bx + 2 by + bz)."""
    c = int(0)
    for i in range(n):
        m = int(masks[start + i])
        for s in range(8):
            if (m >> s) & 1 != 0:
                child[c, 0] = (xyz[i, 0] << 1) | ((s >> 2) & 1)
                child[c, 1] = (xyz[i, 1] << 1) | ((s >> 1) & 1)
                child[c, 2] = (xyz[i, 2] << 1) | (s & 1)
                c = c + 1


@wp.kernel
def octree_leaves_serial(masks: wp.array(dtype=wp.uint8), start: int, n: int, xyz: wp.array2d(dtype=wp.int32),
                         res: int, coords: wp.array2d(dtype=wp.int64), totals: wp.array(dtype=wp.int32)):
    """One thread: the last level's children as coords (N, 3) int64; totals[0] = leaves with a
    coordinate >= res. (Their block contexts: ``cases_serial``, beside it on the other thread.)"""
    c = int(0)
    outside = int(0)
    for i in range(n):
        m = int(masks[start + i])
        for s in range(8):
            if (m >> s) & 1 != 0:
                x = (xyz[i, 0] << 1) | ((s >> 2) & 1)
                y = (xyz[i, 1] << 1) | ((s >> 1) & 1)
                z = (xyz[i, 2] << 1) | (s & 1)
                if x >= res or y >= res or z >= res:
                    outside = outside + 1
                coords[c, 0] = wp.int64(x)
                coords[c, 1] = wp.int64(y)
                coords[c, 2] = wp.int64(z)
                c = c + 1
    totals[0] = outside


@wp.kernel
def cases_serial(nodes: int, masks: wp.array(dtype=wp.uint8), start: int, raw: int, data: wp.array(dtype=wp.uint8),
                 slots: wp.array(dtype=wp.uint8),
                 cursor: wp.array(dtype=wp.int32), owned: wp.array(dtype=wp.uint8), rank: wp.array(dtype=wp.int32),
                 transfer: wp.array3d(dtype=wp.uint8), rows_per_case: wp.array(dtype=wp.int32),
                 crossing: wp.array(dtype=wp.int32), popcount: wp.array(dtype=wp.int32),
                 exception_rows: wp.array(dtype=wp.int32), num_exceptions: int, stored: wp.array(dtype=wp.uint8),
                 cases: wp.array(dtype=wp.uint8), row_histogram: wp.array(dtype=wp.int32), mid: int,
                 mid_histogram: wp.array(dtype=wp.int32), totals: wp.array(dtype=wp.int32)):
    """One thread, voxels in Morton order, the children of the octree's last level (``nodes`` masks
    from masks[start], N children; each one's block context ``8 mask + slot``, its slot noted in
    slots (N,)): the corner cases (N,), either the stream itself (raw) or
    each voxel's owned bits from the context-grouped stream (N,) (``cursor`` (2048,) the exclusive
    scan of the block context histogram, consumed) with the shared corners copied from the earlier
    voxels of its block; then the histogram (1024,) of 4 case + group over the rows that are not
    exceptions (``exception_rows`` (E,) strictly increasing row ids), and that histogram as it
    stands before voxel ``mid`` (where ``voxels_serial``'s second thread starts). totals = (voxels
    with bits stored for corners they do not own, rows R, crossing split bits, and the rows,
    exceptions and crossing bits before voxel mid)."""
    foreign = int(0)
    r = int(0)
    bits = int(0)
    e = int(0)
    i = int(0)
    for node in range(nodes):
        m = int(masks[start + node])
        for slot in range(8):
            if (m >> slot) & 1 != 0:
                if i == mid:
                    for b in range(1024):
                        mid_histogram[b] = row_histogram[b]
                    totals[3] = r
                    totals[4] = e
                    totals[5] = bits
                cv = data[i]
                if raw == 0:
                    ctx = 8 * m + slot
                    slots[i] = wp.uint8(slot)
                    p = cursor[ctx]
                    cursor[ctx] = p + 1
                    s = data[p]
                    stored[i] = s
                    if (s & ~owned[ctx]) != wp.uint8(0):
                        foreign = foreign + 1
                    cv = s
                    for lag in range(1, rank[ctx] + 1):
                        t = i - lag
                        cv = cv | transfer[int(slots[t]), slot, int(stored[t])]
                cases[i] = cv
                c = int(cv)
                for g in range(rows_per_case[c]):
                    if e < num_exceptions and exception_rows[e] == r:
                        e = e + 1
                    else:
                        row_histogram[4 * c + g] = row_histogram[4 * c + g] + 1
                    r = r + 1
                bits = bits + popcount[crossing[c]]
                i = i + 1
    totals[0] = foreign
    totals[1] = r
    totals[2] = bits


@wp.kernel
def unpack_digits(data: wp.array(dtype=wp.uint8), count: int, k: int, digits: wp.array2d(dtype=wp.uint8),
                  out: wp.array(dtype=wp.uint8)):
    """Per byte (ceil(count / k) threads): its k base-L digits, first most significant, from the table
    digits (256, k) (``tables.digit_table``), to out (count,)."""
    b = wp.tid()
    sym = int(data[b])
    for d in range(k):
        j = b * k + d
        if j < count:
            out[j] = digits[sym, d]


@wp.kernel
def voxels_serial(start: int, end: int, r0: int, e0: int, bit0: int, cases: wp.array(dtype=wp.uint8),
                  coords: wp.array2d(dtype=wp.int64),
                  rows_per_case: wp.array(dtype=wp.int32), exception_rows: wp.array(dtype=wp.int32),
                  num_exceptions: int, exception_offsets: wp.array2d(dtype=wp.float32),
                  cursor: wp.array(dtype=wp.int32), data: wp.array(dtype=wp.uint8), kept: int, levels: int,
                  two_bytes: int, predicted: wp.array3d(dtype=wp.int32), dequantised: wp.array(dtype=wp.float32),
                  split_stream: wp.array(dtype=wp.uint8),
                  all_split: int, crossing: wp.array(dtype=wp.int32), expand: wp.array(dtype=wp.uint64),
                  deposit: wp.array(dtype=wp.int32), popcount: wp.array(dtype=wp.int32), last_byte: int,
                  occ: wp.array(dtype=wp.uint64),
                  split: wp.array2d(dtype=wp.uint8), verts: wp.array3d(dtype=wp.float32),
                  beyond: wp.array(dtype=wp.int32)):
    """One thread, voxels start..end - 1 in Morton order (r0, e0, bit0: the rows, exceptions and
    crossing split bits before voxel start): corner occupancy (N,) as words of 8 bytes 0/1 (``expand``
    (256,) the word of each case), split bits (N, 3) as 0/1 bytes, and the dual vertices (N, 4, 3)
    float32, ``coords + (q + 0.5) / levels`` (as ``tables.dequantise`` rounds it: ``dequantised``
    (levels,) float32 of q) or ``coords`` +
    the exact exception offset (E, 3), 0 beyond the voxel's rows. The crossing split bits: the next
    popcount(m) bits of split_stream (last index ``last_byte``) put on the crossing axes m by
    ``deposit`` (64,) at 8 m + the next 3 bits. ``data``: the kept rows' folded
    residuals, grouped by row context (``cursor`` (1024,) the exclusive scan of ``cases_serial``'s
    histogram, consumed), component-major (3 M bytes, or with two_bytes a low and a high plane of
    3 M each); beyond[0] = 1 if one is >= levels."""
    r = r0
    e = e0
    bit = bit0
    for i in range(start, end):
        c = int(cases[i])
        occ[i] = expand[c]
        if all_split != 0:
            sv = int(split_stream[i])
            for a in range(3):
                split[i, a] = wp.uint8((sv >> a) & 1)
        else:
            m = crossing[c]
            byte = wp.min(bit >> 3, last_byte)  # past the end only where m takes no bit
            word = int(split_stream[byte]) | (int(split_stream[wp.min(byte + 1, last_byte)]) << 8)
            sv = deposit[8 * m + ((word >> (bit & 7)) & 7)]
            bit = bit + popcount[m]
            for a in range(3):
                split[i, a] = wp.uint8((sv >> a) & 1)
        corner = wp.vec3(float(coords[i, 0]), float(coords[i, 1]), float(coords[i, 2]))
        count = rows_per_case[c]
        for g in range(4):
            if g >= count:
                for a in range(3):
                    verts[i, g, a] = 0.0
            elif e < num_exceptions and exception_rows[e] == r:
                for a in range(3):
                    verts[i, g, a] = corner[a] + exception_offsets[e, a]
                e = e + 1
                r = r + 1
            else:
                ctx = 4 * c + g
                p = cursor[ctx]
                cursor[ctx] = p + 1
                for a in range(3):
                    j = a * kept + p
                    z = int(data[j])
                    if two_bytes != 0:
                        z = z | (int(data[3 * kept + j]) << 8)
                    if z >= levels:
                        beyond[0] = 1
                    q = predicted[c, g, a] + ((z >> 1) ^ (-(z & 1)))  # in [-L/2, 3L/2) for z < L
                    # selects, not branches: the residuals' signs are random
                    q = q + wp.where(q < 0, levels, 0) - wp.where(q >= levels, levels, 0)
                    verts[i, g, a] = corner[a] + dequantised[q]
                r = r + 1


@wp.kernel
def unpack_nibbles_serial(data: wp.array(dtype=wp.uint8), size: int, count: int, levels: int,
                          out: wp.array(dtype=wp.uint8), totals: wp.array(dtype=wp.int32)):
    """One thread: inverse of ``engine_numpy.bitpack.pack_nibbles`` from data[:size] (size >= ceil(count
    / 2), checked by the caller) to out (count,); totals = (escape bytes missing or left over, or
    nonzero padding; a value >= levels, stored as 0)."""
    half = (count + 1) // 2
    e = half
    bad = int(0)
    beyond = int(0)
    for j in range(count):
        byte = int(data[j >> 1])
        v = byte & 15
        if (j & 1) == 0:
            v = byte >> 4
        if v == 15:
            if e < size:
                v = 15 + int(data[e])
                e = e + 1
            else:
                bad = 1
        if v >= levels:
            beyond = 1
            v = 0
        out[j] = wp.uint8(v)
    if (count & 1) != 0 and (int(data[half - 1]) & 15) != 0:
        bad = 1
    if e != size:
        bad = 1
    totals[0] = bad
    totals[1] = beyond
