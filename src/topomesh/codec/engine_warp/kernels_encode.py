"""Warp kernels of the Morton layout's encoder (``engine_warp.layout_morton.write``): the same streams
as ``engine_numpy.layout_morton.write``, in a few compiled passes instead of dozens of numpy ones.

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
def morton_code(x: wp.int64, y: wp.int64, z: wp.int64, spread: wp.array(dtype=wp.uint64)) -> wp.uint64:
    """Morton code of (x, y, z) < 2**20 (``engine_numpy.morton.morton_encode``), by lookups in
    ``spread`` (1024,), bit i of a 10-bit integer moved to bit 3 i."""
    lo = wp.int64(1023)
    ten = wp.int64(10)
    sx = spread[int(x & lo)] | (spread[int((x >> ten) & lo)] << wp.uint64(30))
    sy = spread[int(y & lo)] | (spread[int((y >> ten) & lo)] << wp.uint64(30))
    sz = spread[int(z & lo)] | (spread[int((z >> ten) & lo)] << wp.uint64(30))
    return (sx << wp.uint64(2)) | (sy << wp.uint64(1)) | sz


@wp.func
def fold(q: int, pred: int, levels: int, half: int) -> int:
    """Zig-zag folded ``q - pred`` modulo ``levels`` (``engine_numpy.quantize.fold_residual``) for q, pred in
    [0, levels), half = (levels + 1) // 2: two compares instead of a division."""
    r = q - pred
    if r < 0:
        r = r + levels
    if r >= half:
        r = r - levels
    return (r << 1) ^ (r >> 31)


@wp.kernel
def voxel_records(start: int, coords: wp.array2d(dtype=wp.int64), occ: wp.array(dtype=wp.uint64),
                  split: wp.array2d(dtype=wp.uint8), verts: wp.array3d(dtype=wp.float32), res: wp.int64,
                  levels: int, spread: wp.array(dtype=wp.uint64), rows_per_case: wp.array(dtype=wp.int32),
                  predicted: wp.array3d(dtype=wp.int32), codes: wp.array(dtype=wp.uint64),
                  words: wp.array(dtype=wp.uint16), two_bytes: int, record8: wp.array2d(dtype=wp.uint8),
                  record16: wp.array2d(dtype=wp.uint16), histogram: wp.array(dtype=wp.int32),
                  counters: wp.array(dtype=wp.int32), key_shift: int, top_histogram: wp.array(dtype=wp.int32)):
    """Per voxel (threads for voxels start, start + 1, ..., in input order, so every read is
    sequential; two launches share the voxels between two threads), corner occupancy as one word a
    voxel (N,) (its 8 bytes 0/1): Morton code (N,) uint64, the word (N,) uint16 corner case (bit c =
    corner c) | split byte << 8 (bit a = axis a) | exceptions << 11 (bit g set for an exception row:
    an offset outside [0, 1] or not finite), and the record (N, 12) that the Morton pass gathers:
    [3 g + k] for each of its ``rows_per_case`` rows g the quantised offsets (``engine_numpy.quantize.quantise``)
    folded against the case prediction, in record8 (uint8: levels <= 256) or, with two_bytes,
    record16 (uint16) (the other one unused). histogram (1024,): rows by
    context 4 case + g, exceptions left out; counters = (voxels outside [0, res), exception rows,
    rows, pairs (i - 1, i) with i > start whose codes are not strictly increasing) of these voxels;
    top_histogram (1024,): with key_shift >= 0, the histogram of the codes' top digit
    ``(code >> key_shift) & 1023`` (``sort_top_pass``). (CPU atomics are plain adds, and the
    threads of a CPU launch run one after another in tid order: each launch has its own histograms
    and counters, and voxel i - 1's code is written before voxel i reads it.)"""
    i = start + wp.tid()
    x = coords[i, 0]
    y = coords[i, 1]
    z = coords[i, 2]
    if x < wp.int64(0) or y < wp.int64(0) or z < wp.int64(0) or x >= res or y >= res or z >= res:
        wp.atomic_add(counters, 0, 1)
        x = wp.int64(0)
        y = wp.int64(0)
        z = wp.int64(0)
    code = morton_code(x, y, z, spread)
    codes[i] = code
    if i > start:
        if code <= codes[i - 1]:
            wp.atomic_add(counters, 3, 1)
    if key_shift >= 0:
        digit = int((code >> wp.uint64(key_shift)) & wp.uint64(1023))
        top_histogram[digit] = top_histogram[digit] + 1
    # the 8 corner bytes (0/1) as one little-endian word: a multiply gathers their low bits into the top byte
    c = int((occ[i] * wp.uint64(0x0102040810204080)) >> wp.uint64(56))
    # no branch on the split bits (random along a surface: a branch a bit is mispredicted half the time)
    s = wp.min(int(split[i, 0]), 1) | (wp.min(int(split[i, 1]), 1) << 1) | (wp.min(int(split[i, 2]), 1) << 2)
    count = rows_per_case[c]
    wp.atomic_add(counters, 2, count)
    scale = float(levels)
    top = scale - 1.0
    half = (levels + 1) / 2
    corner = wp.vec3(float(coords[i, 0]), float(coords[i, 1]), float(coords[i, 2]))
    exceptions = int(0)
    for g in range(count):
        bad = False
        qs = wp.vec3i()
        for k in range(3):
            v = (verts[i, g, k] - corner[k]) * scale
            if not (v >= 0.0 and v <= scale):
                bad = True
            qs[k] = int(wp.min(v, top))
        if bad:
            exceptions = exceptions | (1 << g)
            wp.atomic_add(counters, 1, 1)
        else:
            wp.atomic_add(histogram, 4 * c + g, 1)
            for k in range(3):
                value = fold(qs[k], predicted[c, g, k], levels, half)
                if two_bytes != 0:
                    record16[i, 3 * g + k] = wp.uint16(value)
                else:
                    record8[i, 3 * g + k] = wp.uint8(value)
    words[i] = wp.uint16(c | (s << 8) | (exceptions << 11))


@wp.kernel
def sort_top_pass(start: int, end: int, shift: int, codes: wp.array(dtype=wp.uint64),
                  cursor: wp.array(dtype=wp.int32), packed: wp.array(dtype=wp.uint64)):
    """One thread, the first pass of the counting sort of codes (N,) of at most 30 bits
    (``sort_buckets`` the rest): elements start..end - 1 stably by their top digit
    ``(code >> shift) & 1023`` to packed[cursor[digit]] (N,) as ``code << 32 | index`` (cursor
    (1024,) the exclusive scan of the digit histogram plus the counts before ``start``; consumed)."""
    s = wp.uint64(shift)
    mask = wp.uint64(1023)
    for v in range(start, end):
        code = codes[v]
        digit = int((code >> s) & mask)
        p = cursor[digit]
        cursor[digit] = p + 1
        packed[p] = (code << wp.uint64(32)) | wp.uint64(v)


@wp.func
def bucket_pass(lo: int, hi: int, shift: int, src: wp.array(dtype=wp.uint64), cursor: wp.array(dtype=wp.int32),
                base: int, dst: wp.array(dtype=wp.uint64)):
    """A stable counting-sort pass of src[lo:hi] into dst by the 10-bit digit at ``shift`` of the
    code (cursor[base:base + 1024] the bucket's exclusive scan, from lo; consumed)."""
    s = wp.uint64(shift + 32)
    mask = wp.uint64(1023)
    for v in range(lo, hi):
        x = src[v]
        d = base + int((x >> s) & mask)
        p = cursor[d]
        cursor[d] = p + 1
        dst[p] = x


@wp.func
def unpack_sorted(lo: int, hi: int, sorted_words: wp.array(dtype=wp.uint64), codes_out: wp.array(dtype=wp.uint64),
                  order: wp.array(dtype=wp.int32), words: wp.array(dtype=wp.uint16),
                  words_out: wp.array(dtype=wp.uint16)):
    """``code << 32 | index`` words [lo, hi) to the codes, the indices and the gathered words."""
    for v in range(lo, hi):
        x = sorted_words[v]
        codes_out[v] = x >> wp.uint64(32)
        src = int(x & wp.uint64(0xFFFFFFFF))
        order[v] = src
        words_out[v] = words[src]


@wp.kernel
def sort_buckets(first: int, last: int, bucket_start: wp.array(dtype=wp.int32), passes: int,
                 packed: wp.array(dtype=wp.uint64), temp: wp.array(dtype=wp.uint64), cursor: wp.array(dtype=wp.int32),
                 codes_out: wp.array(dtype=wp.uint64), order: wp.array(dtype=wp.int32),
                 words: wp.array(dtype=wp.uint16), words_out: wp.array(dtype=wp.uint16)):
    """One thread, buckets first..last - 1 of ``sort_top_pass`` (bucket b: packed[bucket_start[b]:
    bucket_start[b + 1]], (1025,)), each sorted on its own (in cache) by the code bits below the top
    digit, ``passes`` (0 to 2) 10-bit digits, and unpacked to the sorted codes (N,) and their input
    indices (N,) (codes_out may be packed itself: each word is read before its place is written), and
    ``voxel_records``' words (N,) gathered in that order to words_out (N,).
    Within a bucket the indices increase (a stable pass), so ordering ``code << 32 |
    index`` is the stable order: small buckets take an insertion sort of these words. temp (N,)
    scratch (may be the input codes, read by then); cursor (2048,) this thread's counters."""
    for b in range(first, last):
        lo = bucket_start[b]
        hi = bucket_start[b + 1]
        if hi - lo < 48 or passes == 0:
            for v in range(lo + 1, hi):
                x = packed[v]
                t = v
                while t > lo:
                    if packed[t - 1] <= x:
                        break
                    packed[t] = packed[t - 1]
                    t = t - 1
                packed[t] = x
        else:
            for d in range(passes * 1024):
                cursor[d] = 0
            for v in range(lo, hi):
                k = packed[v] >> wp.uint64(32)
                for d in range(passes):
                    digit = d * 1024 + int((k >> wp.uint64(10 * d)) & wp.uint64(1023))
                    cursor[digit] = cursor[digit] + 1
            for d in range(passes):
                total = lo
                for j in range(1024):
                    c = cursor[d * 1024 + j]
                    cursor[d * 1024 + j] = total
                    total = total + c
            bucket_pass(lo, hi, 0, packed, cursor, 0, temp)
            if passes == 2:
                bucket_pass(lo, hi, 10, temp, cursor, 1024, packed)
        if passes == 1 and hi - lo >= 48:
            unpack_sorted(lo, hi, temp, codes_out, order, words, words_out)
        else:
            unpack_sorted(lo, hi, packed, codes_out, order, words, words_out)


@wp.kernel
def pack_digits(values: wp.array(dtype=wp.uint8), count: int, levels: int, k: int, out: wp.array(dtype=wp.uint8)):
    """ceil(count / k) threads: k consecutive values as one base-``levels`` byte, first most
    significant, zero padded (``engine_numpy.bitpack.pack_digits``)."""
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
def rows_pass_serial(n: int, order: wp.array(dtype=wp.int32), words: wp.array(dtype=wp.uint16),
                     record8: wp.array2d(dtype=wp.uint8), record16: wp.array2d(dtype=wp.uint16),
                     rows_per_case: wp.array(dtype=wp.int32), row_cursor: wp.array(dtype=wp.int32),
                     kept: int, two_bytes: int,
                     residuals: wp.array(dtype=wp.uint8), exception_rows: wp.array2d(dtype=wp.int32)):
    """One thread over the voxels in Morton order (``order`` (N,) their input index, ``words`` (N,)
    from ``voxel_records`` in Morton order, the record (N, 12) in input order: record16 with
    two_bytes, else record8):

    * each kept row's folded residuals, stably grouped by context (``row_cursor`` (1024,) the
      exclusive scan of ``voxel_records``' histogram, consumed), component-major: value j = k M + p
      at residuals[j] (low byte) and, with two_bytes, residuals[3 M + j] (high byte), M = kept;
    * each exception row as (row id, Morton voxel index, group) in exception_rows (E, 3), row order.

    (The case and split streams: ``split_pass_serial``, on the other thread.)"""
    r = int(0)
    e = int(0)
    for v in range(n):
        packed = int(words[v])
        c = packed & 255
        em = packed >> 11
        src = order[v]
        for g in range(rows_per_case[c]):
            if (em >> g) & 1 != 0:
                exception_rows[e, 0] = r
                exception_rows[e, 1] = v
                exception_rows[e, 2] = g
                e = e + 1
            else:
                ctx = 4 * c + g
                p = row_cursor[ctx]
                row_cursor[ctx] = p + 1
                if two_bytes != 0:
                    for k in range(3):
                        value = int(record16[src, 3 * g + k])
                        j = k * kept + p
                        residuals[j] = wp.uint8(value & 255)
                        residuals[3 * kept + j] = wp.uint8(value >> 8)
                else:
                    for k in range(3):
                        residuals[k * kept + p] = record8[src, 3 * g + k]
            r = r + 1


@wp.kernel
def split_pass_serial(n: int, words: wp.array(dtype=wp.uint16), crossing: wp.array(dtype=wp.int32),
                      compact: wp.array(dtype=wp.int32), popcount: wp.array(dtype=wp.int32),
                      cases: wp.array(dtype=wp.uint8), split8: wp.array(dtype=wp.uint8),
                      split_bits: wp.array(dtype=wp.uint8), totals: wp.array(dtype=wp.int32)):
    """One thread over the words (N,) of ``voxel_records`` in Morton order: case and split byte (N,);
    the crossing split bits packed 8 a byte, first bit lowest, into split_bits (zeroed, at least
    ceil(3 N / 8)) (``compact`` (64,): for 8 crossing mask + split byte, the split bits of the
    crossing axes moved down together); totals = (crossing split bits, voxels with a split bit on a
    non-crossing edge)."""
    stray = int(0)
    acc = int(0)  # the bits not yet written, lowest first
    held = int(0)
    out = int(0)
    for v in range(n):
        packed = int(words[v])
        c = packed & 255
        sv = (packed >> 8) & 7
        cases[v] = wp.uint8(c)
        split8[v] = wp.uint8(sv)
        cross = crossing[c]
        if (sv & ~cross) != 0:
            stray = stray + 1
        acc = acc | (compact[8 * cross + sv] << held)
        held = held + popcount[cross]
        if held >= 8:
            split_bits[out] = wp.uint8(acc & 255)
            out = out + 1
            acc = acc >> 8
            held = held - 8
    if held > 0:
        split_bits[out] = wp.uint8(acc & 255)
    totals[0] = 8 * out + held
    totals[1] = stray


@wp.kernel
def blocks_pass_serial(n: int, codes: wp.array(dtype=wp.uint64), words: wp.array(dtype=wp.uint16),
                       owned: wp.array(dtype=wp.uint8),
                       transfer: wp.array3d(dtype=wp.uint8), masks: wp.array(dtype=wp.uint8),
                       parents: wp.array(dtype=wp.uint64), context: wp.array(dtype=wp.int32),
                       stored: wp.array(dtype=wp.uint8), block_histogram: wp.array(dtype=wp.int32),
                       totals: wp.array(dtype=wp.int32)):
    """One thread over the sorted codes (N,), block by block (runs of equal ``code >> 3``; cases from
    the low byte of ``words`` (N,), Morton order): the octree's last level, one child mask and parent code per block
    (masks, parents), and each voxel's block context ``8 mask + slot`` (N,), owned corner bits (N,)
    (``occupancy``) and their histogram (2048,); totals = (blocks, voxels disagreeing with an
    earlier voxel of their block on a shared corner, voxels with the code of the one before).
    Independent of ``rows_pass_serial``: the two run on two threads."""
    nb = int(0)
    disagree = int(0)
    duplicates = int(0)
    i = int(0)
    while i < n:
        parent = codes[i] >> wp.uint64(3)
        j = i
        m = int(0)
        while j < n:
            if (codes[j] >> wp.uint64(3)) != parent:
                break
            m = m | (1 << int(codes[j] & wp.uint64(7)))
            if j > i and codes[j] == codes[j - 1]:
                duplicates = duplicates + 1
            j = j + 1
        masks[nb] = wp.uint8(m)
        parents[nb] = parent
        nb = nb + 1
        for v in range(i, j):
            cv = wp.uint8(int(words[v]) & 255)
            slot = int(codes[v] & wp.uint64(7))
            bctx = 8 * m + slot
            own = cv & owned[bctx]
            context[v] = bctx
            stored[v] = own
            block_histogram[bctx] = block_histogram[bctx] + 1
            rebuilt = own
            for t in range(i, v):
                rebuilt = rebuilt | transfer[int(codes[t] & wp.uint64(7)), slot, int(stored[t])]
            if rebuilt != cv:
                disagree = disagree + 1
        i = j
    totals[0] = nb
    totals[1] = disagree
    totals[2] = duplicates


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


@wp.kernel
def pack_nibbles_serial(values: wp.array(dtype=wp.uint8), count: int, out: wp.array(dtype=wp.uint8),
                        totals: wp.array(dtype=wp.int32)):
    """One thread: ``engine_numpy.bitpack.pack_nibbles`` of values (count,) into out (at least ceil(count / 2) +
    count): the 4-bit codes, then the escape bytes; totals[0] = escapes."""
    half = (count + 1) // 2
    e = int(0)
    for j in range(half):
        a = int(values[2 * j])
        b = int(0)
        if 2 * j + 1 < count:
            b = int(values[2 * j + 1])
        out[j] = wp.uint8((wp.min(a, 15) << 4) | wp.min(b, 15))
        if a >= 15:
            out[half + e] = wp.uint8(a - 15)
            e = e + 1
        if b >= 15:
            out[half + e] = wp.uint8(b - 15)
            e = e + 1
    totals[0] = e
