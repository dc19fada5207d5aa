"""Bit-packed sets of lattice corners, and the warp kernels that dilate and flood-fill them.

The corner lattice of a grid at resolution ``res`` has ``R = res + 1`` points per axis. A set of
corners is stored as ``R * R * W`` uint32 words, ``W = ceil(R / 32)``: word ``(x * R + y) * W + z // 32``
holds bit ``z % 32`` of corner ``(x, y, z)``. Rows along z start on a word boundary, so iterating the
words in order visits corners in grid point-key order (``geometry.grid.point_keys``). At res 1024
one set is 139 MB; nothing else in the remesher is dense in ``res``.

Kernels work on CPU and CUDA alike; the device follows the arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import warp as wp


@dataclass(frozen=True)
class Layout:
    """Word layout of the corner lattice of a grid at resolution ``res``."""

    res: int

    @property
    def r(self) -> int:
        return self.res + 1

    @property
    def w(self) -> int:
        return (self.r + 31) // 32

    @property
    def num_words(self) -> int:
        return self.r * self.r * self.w

    def zeros(self, device) -> wp.array:
        return wp.zeros(self.num_words, dtype=wp.uint32, device=device)

    @property
    def last_word_mask(self) -> int:
        """Valid bits of the last word of a row (bits for z >= R are always 0)."""
        rem = self.r - 32 * (self.w - 1)
        return 0xFFFFFFFF if rem == 32 else (1 << rem) - 1


@wp.func
def _word(x: int, y: int, z: int, r: int, w: int) -> int:
    return (x * r + y) * w + z // 32


@wp.func
def _bit(z: int) -> wp.uint32:
    return wp.uint32(1) << wp.uint32(z % 32)


@wp.kernel
def set_points_kernel(pts: wp.array(dtype=wp.vec3i), r: int, w: int, words: wp.array(dtype=wp.uint32)):
    i = wp.tid()
    p = pts[i]
    wp.atomic_or(words, _word(p[0], p[1], p[2], r, w), _bit(p[2]))


@wp.kernel
def set_points_where_kernel(pts: wp.array(dtype=wp.vec3i), flag: wp.array(dtype=wp.int32), r: int, w: int,
                            words: wp.array(dtype=wp.uint32)):
    i = wp.tid()
    if flag[i] != 0:
        p = pts[i]
        wp.atomic_or(words, _word(p[0], p[1], p[2], r, w), _bit(p[2]))


@wp.kernel
def clear_points_kernel(pts: wp.array(dtype=wp.vec3i), r: int, w: int, words: wp.array(dtype=wp.uint32)):
    i = wp.tid()
    p = pts[i]
    wp.atomic_and(words, _word(p[0], p[1], p[2], r, w), ~_bit(p[2]))


@wp.kernel
def dilate_xy_kernel(src: wp.array(dtype=wp.uint32), dst: wp.array(dtype=wp.uint32), r: int, w: int,
                     axis: int, rad: int):
    """Dilate along x (axis 0) or y (axis 1) by ``rad`` lattice steps; one thread per word."""
    i = wp.tid()
    wi = i % w
    y = (i // w) % r
    x = i // (w * r)
    acc = wp.uint32(0)
    for d in range(-rad, rad + 1):
        xx = x
        yy = y
        if axis == 0:
            xx = x + d
        else:
            yy = y + d
        if xx >= 0 and xx < r and yy >= 0 and yy < r:
            acc = acc | src[(xx * r + yy) * w + wi]
    dst[i] = acc


@wp.kernel
def dilate_z_kernel(src: wp.array(dtype=wp.uint32), dst: wp.array(dtype=wp.uint32), w: int, rad: int,
                    last_mask: wp.uint32):
    """Dilate along z by ``rad`` (< 32) bits, carrying across the words of a row."""
    i = wp.tid()
    wi = i % w
    s = src[i]
    prev = wp.uint32(0)
    nxt = wp.uint32(0)
    if wi > 0:
        prev = src[i - 1]
    if wi < w - 1:
        nxt = src[i + 1]
    acc = s
    for k in range(1, rad + 1):
        uk = wp.uint32(k)
        acc = acc | (s << uk) | (s >> uk) | (prev >> (wp.uint32(32) - uk)) | (nxt << (wp.uint32(32) - uk))
    if wi == w - 1:
        acc = acc & last_mask
    dst[i] = acc


@wp.kernel
def paired_kernel(src: wp.array(dtype=wp.uint32), dst: wp.array(dtype=wp.uint32), r: int, w: int,
                  last_mask: wp.uint32):
    """Keep the corners of the set that have, along each of x, y and z, at least one of their two
    neighbours in the set too (corners beyond the lattice count as out)."""
    i = wp.tid()
    wi = i % w
    y = (i // w) % r
    x = i // (w * r)
    s = src[i]
    ax = wp.uint32(0)
    if x > 0:
        ax = ax | src[i - r * w]
    if x < r - 1:
        ax = ax | src[i + r * w]
    ay = wp.uint32(0)
    if y > 0:
        ay = ay | src[i - w]
    if y < r - 1:
        ay = ay | src[i + w]
    lo_in = wp.uint32(0)  # bit 31 of the previous word: the z - 1 neighbour of bit 0
    hi_in = wp.uint32(0)  # bit 0 of the next word: the z + 1 neighbour of bit 31
    if wi > 0:
        lo_in = src[i - 1] >> wp.uint32(31)
    if wi < w - 1:
        hi_in = (src[i + 1] & wp.uint32(1)) << wp.uint32(31)
    az = (s << wp.uint32(1)) | lo_in | (s >> wp.uint32(1)) | hi_in
    acc = s & ax & ay & az
    if wi == w - 1:
        acc = acc & last_mask
    dst[i] = acc


@wp.kernel
def complement_kernel(src: wp.array(dtype=wp.uint32), dst: wp.array(dtype=wp.uint32), w: int, last_mask: wp.uint32):
    i = wp.tid()
    v = ~src[i]
    if i % w == w - 1:
        v = v & last_mask
    dst[i] = v


@wp.kernel
def seed_boundary_kernel(free: wp.array(dtype=wp.uint32), reach: wp.array(dtype=wp.uint32), r: int, w: int):
    """reach = free corners on the lattice boundary."""
    i = wp.tid()
    wi = i % w
    y = (i // w) % r
    x = i // (w * r)
    f = free[i]
    if x == 0 or x == r - 1 or y == 0 or y == r - 1:
        reach[i] = f
    else:
        m = wp.uint32(0)
        if wi == 0:
            m = m | wp.uint32(1)
        if wi == (r - 1) // 32:
            m = m | _bit(r - 1)
        reach[i] = f & m


@wp.func
def _sweep_line(free: wp.array(dtype=wp.uint32), reach: wp.array(dtype=wp.uint32), base: int, stride: int,
                start: int, step: int, r: int) -> int:
    """Carry reach along one line of r words (word k at base + k * stride) from ``start`` in direction
    ``step`` (+1 or -1) through free words; 1 if a word changed."""
    dirty = int(0)
    prev = reach[base + start * stride]
    for k in range(1, r):
        j = base + (start + step * k) * stride
        old = reach[j]
        cur = old | (prev & free[j])
        if cur != old:
            reach[j] = cur
            dirty = 1
        prev = cur
    return dirty


@wp.kernel
def sweep_xy_kernel(free: wp.array(dtype=wp.uint32), reach: wp.array(dtype=wp.uint32), r: int, w: int, axis: int,
                    changed: wp.array(dtype=wp.int32)):
    """Propagate reach along x (axis 0) or y (axis 1), forward then backward; one thread per row of words."""
    i = wp.tid()
    wi = i % w
    c = i // w  # the other lattice coordinate
    # word (x, y, wi) sits at (x * r + y) * w + wi
    stride = r * w  # along x: c = y
    base = c * w + wi
    if axis == 1:  # along y: c = x
        stride = w
        base = c * r * w + wi
    dirty = _sweep_line(free, reach, base, stride, 0, 1, r)
    dirty = dirty | _sweep_line(free, reach, base, stride, r - 1, -1, r)
    if dirty != 0:
        wp.atomic_add(changed, 0, 1)


@wp.func
def _fill_word(cur: wp.uint32, f: wp.uint32, up: int) -> wp.uint32:
    """Spread the set bits of ``cur`` through the runs of free bits ``f`` within one word, towards the
    high bits (``up`` = 1) or the low bits."""
    while True:
        nxt = cur | ((cur >> wp.uint32(1)) & f)
        if up != 0:
            nxt = cur | ((cur << wp.uint32(1)) & f)
        if nxt == cur:
            break
        cur = nxt
    return cur


@wp.kernel
def sweep_z_kernel(free: wp.array(dtype=wp.uint32), reach: wp.array(dtype=wp.uint32), w: int,
                   changed: wp.array(dtype=wp.int32)):
    """Propagate reach along z through runs of free bits, carrying across words; one thread per row."""
    row = wp.tid()
    base = row * w
    dirty = int(0)
    for sweep in range(2):  # 0: towards +z (bits shift left), 1: towards -z
        carry = wp.uint32(0)
        for kk in range(w):
            k = kk
            if sweep == 1:
                k = w - 1 - kk
            f = free[base + k]
            old = reach[base + k]
            cur = wp.uint32(0)
            if sweep == 0:
                cur = _fill_word(old | (carry & f), f, 1)
                carry = cur >> wp.uint32(31)
            else:
                cur = _fill_word(old | ((carry << wp.uint32(31)) & f), f, 0)
                carry = cur & wp.uint32(1)
            if cur != old:
                reach[base + k] = cur
                dirty = 1
    if dirty != 0:
        wp.atomic_add(changed, 0, 1)


def set_points(layout: Layout, words: wp.array, pts: torch.Tensor, flag: torch.Tensor | None = None) -> None:
    """Set the bits of lattice points pts (M, 3) int in [0, res] (where ``flag`` (M,) is true)."""
    if pts.shape[0] == 0:
        return
    p = wp.from_torch(pts.to(torch.int32).contiguous(), dtype=wp.vec3i)
    if flag is None:
        wp.launch(set_points_kernel, dim=pts.shape[0], inputs=[p, layout.r, layout.w, words], device=words.device)
    else:
        fl = wp.from_torch(flag.to(torch.int32).contiguous())
        wp.launch(set_points_where_kernel, dim=pts.shape[0], inputs=[p, fl, layout.r, layout.w, words],
                  device=words.device)


def clear_points(layout: Layout, words: wp.array, pts: torch.Tensor) -> None:
    """Clear the bits of lattice points pts (M, 3) int in [0, res]."""
    if pts.shape[0]:
        wp.launch(clear_points_kernel, dim=pts.shape[0], device=words.device,
                  inputs=[wp.from_torch(pts.to(torch.int32).contiguous(), dtype=wp.vec3i), layout.r, layout.w, words])


def paired(layout: Layout, words: wp.array) -> wp.array:
    """The corners of the set with a lattice neighbour in the set along each axis (a new array): where
    the set is at least 2 corners thick in every direction."""
    out = layout.zeros(words.device)
    wp.launch(paired_kernel, dim=layout.num_words,
              inputs=[words, out, layout.r, layout.w, wp.uint32(layout.last_word_mask)], device=words.device)
    return out


def complement(layout: Layout, words: wp.array) -> wp.array:
    """The lattice corners not in the set (a new array)."""
    out = layout.zeros(words.device)
    wp.launch(complement_kernel, dim=layout.num_words, inputs=[words, out, layout.w, wp.uint32(layout.last_word_mask)],
              device=words.device)
    return out


def dilate(layout: Layout, words: wp.array, rad: int) -> wp.array:
    """Chebyshev dilation of a corner set by ``rad`` lattice steps (a new array)."""
    if rad <= 0:
        return words
    if rad >= 32:
        raise ValueError(f"dilation radius must be < 32 lattice steps, got {rad}")
    dev = words.device
    tmp = layout.zeros(dev)
    out = layout.zeros(dev)
    n = layout.num_words
    wp.launch(dilate_xy_kernel, dim=n, inputs=[words, tmp, layout.r, layout.w, 0, rad], device=dev)
    wp.launch(dilate_xy_kernel, dim=n, inputs=[tmp, out, layout.r, layout.w, 1, rad], device=dev)
    wp.launch(dilate_z_kernel, dim=n, inputs=[out, tmp, layout.w, rad, wp.uint32(layout.last_word_mask)], device=dev)
    return tmp


def flood_fill(layout: Layout, blocked: wp.array, max_rounds: int = 100000) -> tuple[wp.array, int]:
    """Corners reachable from the lattice boundary through 6-connected non-blocked corners.

    Returns (reach words, number of sweep rounds). Each round sweeps x, y and z both ways, so a
    path needs about one round per change of direction."""
    dev = blocked.device
    free = complement(layout, blocked)
    reach = layout.zeros(dev)
    wp.launch(seed_boundary_kernel, dim=layout.num_words, inputs=[free, reach, layout.r, layout.w], device=dev)
    return reach, _propagate(layout, free, reach, max_rounds)


def grow(layout: Layout, seed: wp.array, free: wp.array, max_rounds: int = 100000) -> tuple[wp.array, int]:
    """Corners of ``free`` reachable from ``seed`` (a subset of ``free``) through 6-connected corners of
    ``free``: (a new words array, number of sweep rounds)."""
    reach = wp.clone(seed)
    return reach, _propagate(layout, free, reach, max_rounds)


def _propagate(layout: Layout, free: wp.array, reach: wp.array, max_rounds: int) -> int:
    """Grow ``reach`` in place through ``free`` until nothing changes; returns the rounds taken."""
    dev = free.device
    r, w = layout.r, layout.w
    changed = wp.zeros(1, dtype=wp.int32, device=dev)
    for rounds in range(1, max_rounds + 1):
        changed.zero_()
        wp.launch(sweep_xy_kernel, dim=r * w, inputs=[free, reach, r, w, 0, changed], device=dev)
        wp.launch(sweep_xy_kernel, dim=r * w, inputs=[free, reach, r, w, 1, changed], device=dev)
        wp.launch(sweep_z_kernel, dim=r * r, inputs=[free, reach, w, changed], device=dev)
        if int(changed.numpy()[0]) == 0:
            return rounds
    raise RuntimeError(f"flood fill did not converge in {max_rounds} rounds; this is a bug, please report it")


@wp.kernel
def popcount_kernel(words: wp.array(dtype=wp.uint32), counts: wp.array(dtype=wp.int64)):
    i = wp.tid()
    counts[i] = wp.int64(wp.bit_count(words[i]))


@wp.kernel
def emit_points_kernel(words: wp.array(dtype=wp.uint32), offsets: wp.array(dtype=wp.int64), r: int, w: int,
                       out: wp.array(dtype=wp.vec3i)):
    i = wp.tid()
    v = words[i]
    if v == wp.uint32(0):
        return
    k = offsets[i]
    wi = i % w
    row = i // w
    for b in range(32):
        if (v >> wp.uint32(b)) & wp.uint32(1) != wp.uint32(0):
            out[k] = wp.vec3i(row // r, row % r, wi * 32 + b)
            k += wp.int64(1)


@wp.kernel
def get_points_kernel(pts: wp.array(dtype=wp.vec3i), r: int, w: int, words: wp.array(dtype=wp.uint32),
                      out: wp.array(dtype=wp.uint8)):
    i = wp.tid()
    p = pts[i]
    out[i] = wp.uint8((words[_word(p[0], p[1], p[2], r, w)] >> wp.uint32(p[2] % 32)) & wp.uint32(1))


@wp.kernel
def mark_cells_kernel(pts: wp.array(dtype=wp.vec3i), res: int, r: int, w: int, words: wp.array(dtype=wp.uint32)):
    """Set the bit of each of the (up to 8) voxels that have lattice point pts[i] as a corner."""
    i = wp.tid()
    p = pts[i]
    for k in range(8):
        x = p[0] - (k & 1)
        y = p[1] - ((k >> 1) & 1)
        z = p[2] - ((k >> 2) & 1)
        if x >= 0 and y >= 0 and z >= 0 and x < res and y < res and z < res:
            wp.atomic_or(words, _word(x, y, z, r, w), _bit(z))


def cells_around(layout: Layout, pts: torch.Tensor) -> torch.Tensor:
    """(N, 3) int64 unique voxels (in key order) having any of the lattice points pts (M, 3) as a corner."""
    words = layout.zeros(wp.device_from_torch(pts.device))
    if pts.shape[0]:
        wp.launch(mark_cells_kernel, dim=pts.shape[0], device=words.device,
                  inputs=[wp.from_torch(pts.to(torch.int32).contiguous(), dtype=wp.vec3i), layout.res, layout.r,
                          layout.w, words])
    return points_of(layout, words)


def count(layout: Layout, words: wp.array) -> int:
    """Number of corners in the set."""
    counts = wp.empty(layout.num_words, dtype=wp.int64, device=words.device)
    wp.launch(popcount_kernel, dim=layout.num_words, inputs=[words, counts], device=words.device)
    return int(wp.to_torch(counts).sum())


def points_of(layout: Layout, words: wp.array) -> torch.Tensor:
    """(M, 3) int64 lattice points of the set bits, in point-key order (on the words' device):
    a popcount, an exclusive prefix sum and a scatter, so memory stays O(words + M)."""
    dev = words.device
    counts = wp.empty(layout.num_words, dtype=wp.int64, device=dev)
    wp.launch(popcount_kernel, dim=layout.num_words, inputs=[words, counts], device=dev)
    c = wp.to_torch(counts)
    total = int(c.sum())
    offsets = torch.cumsum(c, 0) - c
    out = torch.empty((total, 3), dtype=torch.int32, device=c.device)
    if total:
        wp.launch(emit_points_kernel, dim=layout.num_words, device=dev,
                  inputs=[words, wp.from_torch(offsets), layout.r, layout.w, wp.from_torch(out, dtype=wp.vec3i)])
    return out.long()


def get_points(layout: Layout, words: wp.array, pts: torch.Tensor) -> torch.Tensor:
    """(...,) bool membership of lattice points pts (..., 3) int in [0, res]."""
    flat = pts.reshape(-1, 3).to(torch.int32).contiguous()
    out = torch.empty(flat.shape[0], dtype=torch.uint8, device=pts.device)
    if flat.shape[0]:
        wp.launch(get_points_kernel, dim=flat.shape[0], device=words.device,
                  inputs=[wp.from_torch(flat, dtype=wp.vec3i), layout.r, layout.w, words, wp.from_torch(out)])
    return out.bool().reshape(pts.shape[:-1])
