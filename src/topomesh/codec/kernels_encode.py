"""Warp kernels of the Morton layout's encoder (``fast_morton.write``): the same streams as
``layout_morton.write``, in a few compiled passes instead of dozens of numpy ones.

Kernels named ``*_serial`` run one thread that walks the voxels in Morton order (stable counting
sorts, runs of octree siblings, bit cursors): on the CPU, where warp runs every kernel on one thread,
a loop is what a parallel kernel would be anyway, minus the scans. Shapes are in each docstring;
N voxels, R stored rows.
"""

# warp kernels need int(0) to declare mutable locals and int(...) to widen unsigned bytes
# ruff: noqa: UP018, RUF046

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def spread_bits(v: wp.uint64) -> wp.uint64:
    """Bit i of a 21-bit integer to bit 3 i (see ``morton._SPREAD``)."""
    v = v & wp.uint64(0x1FFFFF)
    v = (v | (v << wp.uint64(32))) & wp.uint64(0x001F00000000FFFF)
    v = (v | (v << wp.uint64(16))) & wp.uint64(0x001F0000FF0000FF)
    v = (v | (v << wp.uint64(8))) & wp.uint64(0x100F00F00F00F00F)
    v = (v | (v << wp.uint64(4))) & wp.uint64(0x10C30C30C30C30C3)
    v = (v | (v << wp.uint64(2))) & wp.uint64(0x1249249249249249)
    return v


@wp.kernel
def voxel_keys(coords: wp.array2d(dtype=wp.int64), occ: wp.array2d(dtype=wp.uint8), split: wp.array2d(dtype=wp.uint8),
               res: wp.int64, codes: wp.array(dtype=wp.uint64), cases: wp.array(dtype=wp.uint8),
               split8: wp.array(dtype=wp.uint8), out_of_grid: wp.array(dtype=wp.int32)):
    """Per voxel (N threads): Morton code (N,) uint64, corner case (N,) uint8 (bit c = corner c) and
    split byte (N,) uint8 (bit a = axis a); counts coordinates outside [0, res) in out_of_grid[0]."""
    i = wp.tid()
    x = coords[i, 0]
    y = coords[i, 1]
    z = coords[i, 2]
    if x < wp.int64(0) or y < wp.int64(0) or z < wp.int64(0) or x >= res or y >= res or z >= res:
        wp.atomic_add(out_of_grid, 0, 1)
        codes[i] = wp.uint64(0)
    else:
        codes[i] = (spread_bits(wp.uint64(x)) << wp.uint64(2)) | (spread_bits(wp.uint64(y)) << wp.uint64(1)) \
            | spread_bits(wp.uint64(z))
    c = int(0)
    for k in range(8):
        if occ[i, k] != wp.uint8(0):
            c = c | (1 << k)
    cases[i] = wp.uint8(c)
    s = int(0)
    for a in range(3):
        if split[i, a] != wp.uint8(0):
            s = s | (1 << a)
    split8[i] = wp.uint8(s)


@wp.kernel
def order_check(codes: wp.array(dtype=wp.uint64), counts: wp.array(dtype=wp.int32)):
    """N - 1 threads: counts[0] += pairs not strictly increasing, counts[1] += equal pairs."""
    i = wp.tid()
    a = codes[i]
    b = codes[i + 1]
    if b <= a:
        wp.atomic_add(counts, 0, 1)
        if b == a:
            wp.atomic_add(counts, 1, 1)


@wp.kernel
def rows_serial(n: int, order: wp.array(dtype=wp.int32), case_in: wp.array(dtype=wp.uint8),
                split_in: wp.array(dtype=wp.uint8), rows_per_case: wp.array(dtype=wp.int32),
                crossing: wp.array(dtype=wp.int32), cases: wp.array(dtype=wp.uint8), split8: wp.array(dtype=wp.uint8),
                row_start: wp.array(dtype=wp.int32), split_bits: wp.array(dtype=wp.uint8),
                totals: wp.array(dtype=wp.int32)):
    """One thread, voxels in Morton order (``order`` (N,) their input index): case and split byte in
    that order (N,), first stored row of each voxel (N,), the crossing split bits packed 8 a byte
    (zeroed buffer of at least ceil(3N / 8)); totals = (rows R, crossing bits, voxels with a split
    bit on a non-crossing edge)."""
    r = int(0)
    bit = int(0)
    stray = int(0)
    for i in range(n):
        src = order[i]
        c = case_in[src]
        s = int(split_in[src])
        cases[i] = c
        split8[i] = wp.uint8(s)
        row_start[i] = r
        r = r + rows_per_case[int(c)]
        m = crossing[int(c)]
        if (s & ~m) != 0:
            stray = stray + 1
        for a in range(3):
            if (m >> a) & 1 != 0:
                if (s >> a) & 1 != 0:
                    split_bits[bit >> 3] = split_bits[bit >> 3] | wp.uint8(1 << (bit & 7))
                bit = bit + 1
    totals[0] = r
    totals[1] = bit
    totals[2] = stray


@wp.func
def fold(q: int, pred: int, levels: int, half: int) -> int:
    """Zig-zag folded ``q - pred`` modulo ``levels`` (``quantize.fold_residual``) for q, pred in
    [0, levels), half = (levels + 1) // 2: two compares instead of a division."""
    r = q - pred
    if r < 0:
        r = r + levels
    if r >= half:
        r = r - levels
    return (r << 1) ^ (r >> 31)


@wp.kernel
def quantise_rows(order: wp.array(dtype=wp.int32), coords: wp.array2d(dtype=wp.int64),
                  verts: wp.array3d(dtype=wp.float32), cases: wp.array(dtype=wp.uint8),
                  row_start: wp.array(dtype=wp.int32), rows_per_case: wp.array(dtype=wp.int32),
                  predicted: wp.array3d(dtype=wp.int32), levels: int, folded: wp.array2d(dtype=wp.uint16),
                  context: wp.array(dtype=wp.int32), histogram: wp.array(dtype=wp.int32),
                  exceptions: wp.array(dtype=wp.int32)):
    """Per voxel (N threads, Morton order): each stored row quantised (``quantize.quantise``) and
    folded against the case prediction, folded (R, 3) uint16; context (R,) int32 = 4 case + group, or
    -1 for an exception row (an offset outside [0, 1] or not finite), counted in exceptions[0];
    histogram (1024,) of the contexts of the other rows."""
    i = wp.tid()
    src = order[i]
    c = int(cases[i])
    scale = float(levels)
    top = scale - 1.0
    half = (levels + 1) / 2
    for g in range(rows_per_case[c]):
        r = row_start[i] + g
        bad = False
        qs = wp.vec3i()
        for k in range(3):
            o = verts[src, g, k] - float(coords[src, k])
            s = o * scale
            if not (s >= 0.0 and s <= scale):
                bad = True
            qs[k] = int(wp.min(s, top))
        if bad:
            context[r] = -1
            wp.atomic_add(exceptions, 0, 1)
            for k in range(3):
                folded[r, k] = wp.uint16(0)
        else:
            ctx = 4 * c + g
            context[r] = ctx
            wp.atomic_add(histogram, ctx, 1)
            for k in range(3):
                folded[r, k] = wp.uint16(fold(qs[k], predicted[c, g, k], levels, half))


@wp.kernel
def scatter_residuals_serial(num_rows: int, kept: int, folded: wp.array2d(dtype=wp.uint16),
                             context: wp.array(dtype=wp.int32), cursor: wp.array(dtype=wp.int32),
                             two_bytes: int, out: wp.array(dtype=wp.uint8)):
    """One thread: the kept rows' residuals, stable by context (``cursor`` (1024,) the exclusive scan
    of the histogram, consumed), component-major: value j = k M + position at out[j] (low byte) and,
    with two_bytes, its high byte at out[3 M + j] (M = kept rows)."""
    for r in range(num_rows):
        ctx = context[r]
        if ctx >= 0:
            p = cursor[ctx]
            cursor[ctx] = p + 1
            for k in range(3):
                v = int(folded[r, k])
                j = k * kept + p
                out[j] = wp.uint8(v & 255)
                if two_bytes != 0:
                    out[3 * kept + j] = wp.uint8(v >> 8)


@wp.kernel
def pack_digits(values: wp.array(dtype=wp.uint8), count: int, levels: int, k: int, out: wp.array(dtype=wp.uint8)):
    """ceil(count / k) threads: k consecutive values as one base-``levels`` byte, first most
    significant, zero padded (``bitpack.pack_digits``)."""
    b = wp.tid()
    sym = int(0)
    for d in range(k):
        j = b * k + d
        v = int(0)
        if j < count:
            v = int(values[j])
        sym = sym * levels + v
    out[b] = wp.uint8(sym)


@wp.kernel
def blocks_serial(n: int, codes: wp.array(dtype=wp.uint64), cases: wp.array(dtype=wp.uint8),
                  owned: wp.array(dtype=wp.uint8), transfer: wp.array3d(dtype=wp.uint8),
                  masks: wp.array(dtype=wp.uint8), parents: wp.array(dtype=wp.uint64),
                  context: wp.array(dtype=wp.int32), stored: wp.array(dtype=wp.uint8),
                  histogram: wp.array(dtype=wp.int32), totals: wp.array(dtype=wp.int32)):
    """One thread over the sorted codes (N,): the 2x2x2 blocks (runs of equal ``code >> 3``) give the
    octree's last level (masks, parents: one per block) and each voxel's block context (N,)
    ``8 mask + slot`` and owned corner bits (N,) (``occupancy``), with the context histogram (2048,);
    totals = (blocks, voxels whose corners disagree with an earlier voxel of their block)."""
    nb = int(0)
    disagree = int(0)
    i = int(0)
    while i < n:
        parent = codes[i] >> wp.uint64(3)
        j = i
        m = int(0)
        while j < n:
            if (codes[j] >> wp.uint64(3)) != parent:
                break
            m = m | (1 << int(codes[j] & wp.uint64(7)))
            j = j + 1
        masks[nb] = wp.uint8(m)
        parents[nb] = parent
        nb = nb + 1
        for v in range(i, j):
            slot = int(codes[v] & wp.uint64(7))
            ctx = 8 * m + slot
            cv = cases[v]
            own = cv & owned[ctx]
            context[v] = ctx
            stored[v] = own
            histogram[ctx] = histogram[ctx] + 1
            rebuilt = own
            for t in range(i, v):
                rebuilt = rebuilt | transfer[int(codes[t] & wp.uint64(7)), slot, int(stored[t])]
            if rebuilt != cv:
                disagree = disagree + 1
        i = j
    totals[0] = nb
    totals[1] = disagree


@wp.kernel
def scatter_bytes_serial(n: int, values: wp.array(dtype=wp.uint8), context: wp.array(dtype=wp.int32),
                         cursor: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.uint8)):
    """One thread: values (N,) stably grouped by context (``cursor`` the exclusive scan of the context
    histogram, consumed) into out (N,)."""
    for v in range(n):
        ctx = context[v]
        p = cursor[ctx]
        cursor[ctx] = p + 1
        out[p] = values[v]


@wp.kernel
def octree_level_serial(n: int, codes: wp.array(dtype=wp.uint64), masks: wp.array(dtype=wp.uint8),
                        parents: wp.array(dtype=wp.uint64), totals: wp.array(dtype=wp.int32)):
    """One thread over sorted node codes (n,): a child mask and a parent code per run of siblings;
    totals[0] = number of parents."""
    nb = int(0)
    i = int(0)
    while i < n:
        parent = codes[i] >> wp.uint64(3)
        m = int(0)
        while i < n:
            if (codes[i] >> wp.uint64(3)) != parent:
                break
            m = m | (1 << int(codes[i] & wp.uint64(7)))
            i = i + 1
        masks[nb] = wp.uint8(m)
        parents[nb] = parent
        nb = nb + 1
    totals[0] = nb
