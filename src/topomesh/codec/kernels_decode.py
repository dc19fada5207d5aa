"""Warp kernels of the Morton layout's decoder (``fast_morton.read``).

Every size these kernels index with has been checked against the header and the stream lengths by
``fast_morton.read`` before the launch (the kernels run unchecked, compiled C++ on the CPU), so a
damaged file is a CodecError raised in Python, never an access outside an array. ``*_serial``
kernels run one thread (see ``kernels_encode``). N voxels, R stored rows, M = R - E rows that are
not exceptions.
"""

# warp kernels need int(0) to declare mutable locals and int(...) to widen unsigned bytes
# ruff: noqa: UP018, RUF046

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def octree_count_serial(masks: wp.array(dtype=wp.uint8), start: int, n: int, popcount: wp.array(dtype=wp.int32),
                        totals: wp.array(dtype=wp.int32)):
    """One thread over masks[start:start + n]: totals = (children, empty masks)."""
    children = int(0)
    empty = int(0)
    for i in range(n):
        m = int(masks[start + i])
        children = children + popcount[m]
        if m == 0:
            empty = empty + 1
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
                         res: int, coords: wp.array2d(dtype=wp.int64), context: wp.array(dtype=wp.int32),
                         totals: wp.array(dtype=wp.int32)):
    """One thread: the last level's children as coords (N, 3) int64 and block context (N,)
    ``8 mask + slot``; totals[0] = leaves with a coordinate >= res."""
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
                context[c] = 8 * m + s
                c = c + 1
    totals[0] = outside


@wp.kernel
def histogram_serial(n: int, context: wp.array(dtype=wp.int32), histogram: wp.array(dtype=wp.int32)):
    """One thread: histogram of context (n,) values >= 0 (negative ones skipped)."""
    for i in range(n):
        c = context[i]
        if c >= 0:
            histogram[c] = histogram[c] + 1


@wp.kernel
def occupancy_serial(n: int, data: wp.array(dtype=wp.uint8), context: wp.array(dtype=wp.int32),
                     cursor: wp.array(dtype=wp.int32), owned: wp.array(dtype=wp.uint8),
                     rank: wp.array(dtype=wp.int32), transfer: wp.array3d(dtype=wp.uint8),
                     stored: wp.array(dtype=wp.uint8), cases: wp.array(dtype=wp.uint8),
                     totals: wp.array(dtype=wp.int32)):
    """One thread, voxels in Morton order: each voxel's owned bits from the context-grouped stream
    (N,) (``cursor`` (2048,) the exclusive scan of the context histogram, consumed), then its whole
    case (N,) with the shared corners copied from the earlier voxels of its block;
    totals[0] = voxels with bits stored for corners they do not own."""
    foreign = int(0)
    for i in range(n):
        ctx = context[i]
        p = cursor[ctx]
        cursor[ctx] = p + 1
        s = data[p]
        stored[i] = s
        if (s & ~owned[ctx]) != wp.uint8(0):
            foreign = foreign + 1
        slot = ctx & 7
        cv = s
        for lag in range(1, rank[ctx] + 1):
            t = i - lag
            cv = cv | transfer[context[t] & 7, slot, int(stored[t])]
        cases[i] = cv
    totals[0] = foreign


@wp.kernel
def rows_serial(n: int, cases: wp.array(dtype=wp.uint8), rows_per_case: wp.array(dtype=wp.int32),
                crossing: wp.array(dtype=wp.int32), popcount: wp.array(dtype=wp.int32),
                row_start: wp.array(dtype=wp.int32), bit_start: wp.array(dtype=wp.int32),
                totals: wp.array(dtype=wp.int32)):
    """One thread: first row (N,) and first crossing split bit (N,) of each voxel; totals = (R, bits)."""
    r = int(0)
    b = int(0)
    for i in range(n):
        c = int(cases[i])
        row_start[i] = r
        bit_start[i] = b
        r = r + rows_per_case[c]
        b = b + popcount[crossing[c]]
    totals[0] = r
    totals[1] = b


@wp.kernel
def row_positions_serial(n: int, cases: wp.array(dtype=wp.uint8), row_start: wp.array(dtype=wp.int32),
                         rows_per_case: wp.array(dtype=wp.int32), exception_index: wp.array(dtype=wp.int32),
                         cursor: wp.array(dtype=wp.int32), position: wp.array(dtype=wp.int32)):
    """One thread: where each row's residuals sit in the context-grouped stream (R,) (``cursor``
    (1024,) the exclusive scan of the histogram of 4 case + group over kept rows, consumed), or
    -1 - e for exception row number e (``exception_index`` (R,): e, or -1 for a kept row)."""
    for i in range(n):
        c = int(cases[i])
        for g in range(rows_per_case[c]):
            r = row_start[i] + g
            e = exception_index[r]
            if e >= 0:
                position[r] = -1 - e
            else:
                ctx = 4 * c + g
                p = cursor[ctx]
                cursor[ctx] = p + 1
                position[r] = p


@wp.kernel
def kept_contexts(cases: wp.array(dtype=wp.uint8), row_start: wp.array(dtype=wp.int32),
                  rows_per_case: wp.array(dtype=wp.int32), exception_index: wp.array(dtype=wp.int32),
                  histogram: wp.array(dtype=wp.int32)):
    """Per voxel (N threads): histogram (1024,) of 4 case + group over the rows that are not exceptions."""
    i = wp.tid()
    c = int(cases[i])
    for g in range(rows_per_case[c]):
        if exception_index[row_start[i] + g] < 0:
            wp.atomic_add(histogram, 4 * c + g, 1)


@wp.kernel
def unpack_digits(data: wp.array(dtype=wp.uint8), count: int, k: int, digits: wp.array2d(dtype=wp.uint8),
                  out: wp.array(dtype=wp.uint8)):
    """Per byte (ceil(count / k) threads): its k base-L digits, first most significant, from the table
    digits (256, k) (``bitpack._digit_table``), to out (count,)."""
    b = wp.tid()
    sym = int(data[b])
    for d in range(k):
        j = b * k + d
        if j < count:
            out[j] = digits[sym, d]


@wp.kernel
def voxels_out(cases: wp.array(dtype=wp.uint8), coords: wp.array2d(dtype=wp.int64),
               row_start: wp.array(dtype=wp.int32), rows_per_case: wp.array(dtype=wp.int32),
               position: wp.array(dtype=wp.int32), data: wp.array(dtype=wp.uint8), kept: int, levels: int,
               two_bytes: int, predicted: wp.array3d(dtype=wp.int32),
               exception_offsets: wp.array2d(dtype=wp.float32), split_stream: wp.array(dtype=wp.uint8),
               all_split: int, bit_start: wp.array(dtype=wp.int32), crossing: wp.array(dtype=wp.int32),
               occ: wp.array2d(dtype=wp.uint8), split: wp.array2d(dtype=wp.uint8),
               verts: wp.array3d(dtype=wp.float32), beyond: wp.array(dtype=wp.int32)):
    """Per voxel (N threads): corner occupancy (N, 8) and split bits (N, 3) as 0/1 bytes, and the dual
    vertices (N, 4, 3) float32, ``coords + (q + 0.5) / levels`` (as ``quantize.dequantise`` rounds it)
    or the exact exception offset, 0 beyond the voxel's rows. ``data``: the folded residuals of the
    M kept rows, component-major by stream position (3 M bytes, or with two_bytes a low and a high
    plane of 3 M each); beyond[0] = 1 if one is >= levels."""
    i = wp.tid()
    c = int(cases[i])
    for b in range(8):
        occ[i, b] = wp.uint8((c >> b) & 1)
    if all_split != 0:
        s = int(split_stream[i])
        for a in range(3):
            split[i, a] = wp.uint8((s >> a) & 1)
    else:
        m = crossing[c]
        bit = bit_start[i]
        for a in range(3):
            v = int(0)
            if (m >> a) & 1 != 0:
                v = (int(split_stream[bit >> 3]) >> (bit & 7)) & 1
                bit = bit + 1
            split[i, a] = wp.uint8(v)
    corner = wp.vec3(float(coords[i, 0]), float(coords[i, 1]), float(coords[i, 2]))
    count = rows_per_case[c]
    step = wp.float64(1.0) / wp.float64(levels)
    for g in range(4):
        if g < count:
            p = position[row_start[i] + g]
            if p < 0:
                for a in range(3):
                    verts[i, g, a] = corner[a] + exception_offsets[-1 - p, a]
            else:
                for a in range(3):
                    j = a * kept + p
                    z = int(data[j])
                    if two_bytes != 0:
                        z = z | (int(data[3 * kept + j]) << 8)
                    if z >= levels:
                        beyond[0] = 1
                    q = predicted[c, g, a] + ((z >> 1) ^ (-(z & 1)))  # in [-L/2, 3L/2) for z < L
                    if q < 0:
                        q = q + levels
                    elif q >= levels:
                        q = q - levels
                    off = wp.float32((wp.float64(q) + wp.float64(0.5)) * step)
                    verts[i, g, a] = corner[a] + off
        else:
            for a in range(3):
                verts[i, g, a] = 0.0
