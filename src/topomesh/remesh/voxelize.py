"""Surface voxelisation: every voxel that a triangle overlaps (exact triangle–box separating-axis test).

Work is split into (triangle, column) items: each triangle is projected along the axis where its
normal is largest, and for each voxel column of its 2-D bounding box only the few voxels that the
triangle's plane crosses inside the column are tested (Akenine-Möller's 13-axis test). So the
work is proportional to the surface area in voxels, not to the triangles' 3-D bounding boxes, and
nothing dense in ``res`` is allocated besides the bit-packed corner set that is written.

The result is the set of lattice corners of the overlapped voxels (all 8 corners of each), in the
``bitgrid`` layout, which the pipeline dilates into the narrow band.
"""

from __future__ import annotations

import torch
import warp as wp

from topomesh.remesh import bitgrid

_CHUNK = 1 << 24  # items per launch (launch sizes are 32-bit)


@wp.func
def _axis_test(axis: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3, h: float) -> bool:
    """True when ``axis`` separates the triangle (a, b, c) from the box [-h, h]^3."""
    p0 = wp.dot(a, axis)
    p1 = wp.dot(b, axis)
    p2 = wp.dot(c, axis)
    rad = h * (wp.abs(axis[0]) + wp.abs(axis[1]) + wp.abs(axis[2]))
    return wp.min(wp.min(p0, p1), p2) > rad or wp.max(wp.max(p0, p1), p2) < -rad


@wp.func
def tri_box_overlap(center: wp.vec3, h: float, v0: wp.vec3, v1: wp.vec3, v2: wp.vec3) -> bool:
    """Triangle (v0, v1, v2) vs the axis-aligned box of half size ``h`` around ``center``."""
    a = v0 - center
    b = v1 - center
    c = v2 - center
    for i in range(3):  # box face normals
        if wp.min(wp.min(a[i], b[i]), c[i]) > h or wp.max(wp.max(a[i], b[i]), c[i]) < -h:
            return False
    e0 = b - a
    e1 = c - b
    e2 = a - c
    n = wp.cross(e0, e1)
    if _axis_test(n, a, b, c, h):
        return False
    for i in range(3):
        u = wp.vec3(0.0)
        u[i] = 1.0
        if _axis_test(wp.cross(u, e0), a, b, c, h):
            return False
        if _axis_test(wp.cross(u, e1), a, b, c, h):
            return False
        if _axis_test(wp.cross(u, e2), a, b, c, h):
            return False
    return True


@wp.func
def _dominant_axis(n: wp.vec3) -> int:
    ax = 0
    if wp.abs(n[1]) > wp.abs(n[ax]):
        ax = 1
    if wp.abs(n[2]) > wp.abs(n[ax]):
        ax = 2
    return ax


@wp.kernel
def column_count_kernel(pts: wp.array(dtype=wp.vec3), tris: wp.array(dtype=wp.vec3i), res: int,
                        counts: wp.array(dtype=wp.int64)):
    t = wp.tid()
    f = tris[t]
    v0 = pts[f[0]]
    v1 = pts[f[1]]
    v2 = pts[f[2]]
    ax = _dominant_axis(wp.cross(v1 - v0, v2 - v0))
    u = (ax + 1) % 3
    v = (ax + 2) % 3
    u0 = wp.clamp(int(wp.floor(wp.min(wp.min(v0[u], v1[u]), v2[u]))), 0, res - 1)
    u1 = wp.clamp(int(wp.floor(wp.max(wp.max(v0[u], v1[u]), v2[u]))), 0, res - 1)
    w0 = wp.clamp(int(wp.floor(wp.min(wp.min(v0[v], v1[v]), v2[v]))), 0, res - 1)
    w1 = wp.clamp(int(wp.floor(wp.max(wp.max(v0[v], v1[v]), v2[v]))), 0, res - 1)
    counts[t] = wp.int64((u1 - u0 + 1) * (w1 - w0 + 1))


@wp.kernel
def column_voxelize_kernel(pts: wp.array(dtype=wp.vec3), tris: wp.array(dtype=wp.vec3i),
                           offsets: wp.array(dtype=wp.int64), num_tris: int, start: wp.int64, res: int,
                           r: int, w: int, words: wp.array(dtype=wp.uint32)):
    item = start + wp.int64(wp.tid())
    # triangle owning this item: last t with offsets[t] <= item
    lo = int(0)
    hi = num_tris - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if offsets[mid] <= item:
            lo = mid
        else:
            hi = mid - 1
    t = lo
    local = int(item - offsets[t])
    f = tris[t]
    v0 = pts[f[0]]
    v1 = pts[f[1]]
    v2 = pts[f[2]]
    n = wp.cross(v1 - v0, v2 - v0)
    ax = _dominant_axis(n)
    u = (ax + 1) % 3
    v = (ax + 2) % 3
    u0 = wp.clamp(int(wp.floor(wp.min(wp.min(v0[u], v1[u]), v2[u]))), 0, res - 1)
    u1 = wp.clamp(int(wp.floor(wp.max(wp.max(v0[u], v1[u]), v2[u]))), 0, res - 1)
    w0 = wp.clamp(int(wp.floor(wp.min(wp.min(v0[v], v1[v]), v2[v]))), 0, res - 1)
    nu = u1 - u0 + 1
    iu = u0 + local % nu
    iv = w0 + local // nu
    # the plane's extent along ax over the column square, within the triangle's own extent
    d = wp.dot(n, v0)
    zmin = float(1.0e30)
    zmax = float(-1.0e30)
    for cu in range(2):
        for cv in range(2):
            pu = float(iu + cu)
            pv = float(iv + cv)
            z = (d - n[u] * pu - n[v] * pv) / n[ax]
            zmin = wp.min(zmin, z)
            zmax = wp.max(zmax, z)
    lo_t = wp.min(wp.min(v0[ax], v1[ax]), v2[ax])
    hi_t = wp.max(wp.max(v0[ax], v1[ax]), v2[ax])
    zmin = wp.max(zmin, lo_t)
    zmax = wp.min(zmax, hi_t)
    # a triangle in a plane normal to ax has lo_t = hi_t, and round-off in the plane's z can put
    # zmin above zmax by an ulp, which would test no voxel at all: keep the range ordered (either
    # voxel then holds the plane within the SAT test's margin)
    zlo = wp.min(zmin, zmax)
    zhi = wp.max(zmin, zmax)
    k0 = wp.clamp(int(wp.floor(zlo)), 0, res - 1)
    k1 = wp.clamp(int(wp.floor(zhi)), 0, res - 1)
    h = float(0.5 + 1.0e-4)  # slightly conservative against round-off
    for k in range(k0, k1 + 1):
        cell = wp.vec3i(0)
        cell[ax] = k
        cell[u] = iu
        cell[v] = iv
        c = wp.vec3(float(cell[0]) + 0.5, float(cell[1]) + 0.5, float(cell[2]) + 0.5)
        if tri_box_overlap(c, h, v0, v1, v2):
            for dx in range(2):
                for dy in range(2):
                    x = cell[0] + dx
                    y = cell[1] + dy
                    wi = (x * r + y) * w
                    z0 = cell[2]
                    wp.atomic_or(words, wi + z0 // 32, wp.uint32(1) << wp.uint32(z0 % 32))
                    z1 = z0 + 1
                    wp.atomic_or(words, wi + z1 // 32, wp.uint32(1) << wp.uint32(z1 % 32))


def voxelize_surface(verts: torch.Tensor, faces: torch.Tensor, res: int) -> tuple[wp.array, int]:
    """Corner set of the voxels overlapped by the triangles.

    Args:
        verts: (V, 3) float grid-unit positions (all inside [0, res]).  faces: (F, 3) int.
        res: grid resolution.
    Returns:
        (words in the ``bitgrid.Layout(res)`` layout, number of (triangle, column) items tested).
    """
    dev = str(verts.device)
    layout = bitgrid.Layout(res)
    words = layout.zeros(dev)
    pts = wp.from_torch(verts.to(torch.float32).contiguous(), dtype=wp.vec3)
    tris = wp.from_torch(faces.to(torch.int32).contiguous(), dtype=wp.vec3i)
    nt = faces.shape[0]
    counts = wp.zeros(nt, dtype=wp.int64, device=dev)
    wp.launch(column_count_kernel, dim=nt, inputs=[pts, tris, res, counts], device=dev)
    counts_t = wp.to_torch(counts)
    offsets_t = torch.zeros(nt + 1, dtype=torch.int64, device=verts.device)
    offsets_t[1:] = torch.cumsum(counts_t, 0)
    total = int(offsets_t[-1])
    offsets = wp.from_torch(offsets_t)
    for start in range(0, total, _CHUNK):
        n = min(_CHUNK, total - start)
        wp.launch(column_voxelize_kernel, dim=n,
                  inputs=[pts, tris, offsets, nt, wp.int64(start), res, layout.r, layout.w, words], device=dev)
    return words, total
