"""Self-intersecting faces of a triangle mesh (warp BVH broad phase, exact segment-triangle tests).

Two faces intersect when an edge of one crosses the other's plane strictly between its ends at a
point strictly inside the other triangle (float64). Edges that end at a vertex the two faces
share are skipped: they can meet the other face only at that vertex. So faces that merely share a
vertex or an edge never count, and neither do exactly coplanar overlaps (a fold of 180 degrees,
which the dihedral-angle statistics show instead). Every face of an intersecting pair is counted.
"""

from __future__ import annotations

import torch
import warp as wp

from topomesh.metrics.sampling import check_mesh
from topomesh.utils.warp_setup import init_warp


@wp.func
def _segment_hits(p: wp.vec3d, q: wp.vec3d, a: wp.vec3d, b: wp.vec3d, c: wp.vec3d) -> bool:
    n = wp.cross(b - a, c - a)
    dp = wp.dot(n, p - a)
    dq = wp.dot(n, q - a)
    if not ((dp > wp.float64(0.0) and dq < wp.float64(0.0)) or (dp < wp.float64(0.0) and dq > wp.float64(0.0))):
        return False
    x = p + (q - p) * (dp / (dp - dq))
    z = wp.float64(0.0)
    return (wp.dot(n, wp.cross(b - a, x - a)) > z and wp.dot(n, wp.cross(c - b, x - b)) > z
            and wp.dot(n, wp.cross(a - c, x - c)) > z)


@wp.func
def _edges_cross(s: wp.vec3i, t: wp.vec3i, pts: wp.array(dtype=wp.vec3d)) -> bool:
    """Whether an edge of face s, not ending at a vertex of t, crosses face t."""
    a = pts[t[0]]
    b = pts[t[1]]
    c = pts[t[2]]
    for k in range(3):
        i = s[k]
        j = s[(k + 1) % 3]
        shared = i == t[0] or i == t[1] or i == t[2] or j == t[0] or j == t[1] or j == t[2]
        if not shared:
            if _segment_hits(pts[i], pts[j], a, b, c):
                return True
    return False


@wp.kernel
def self_intersect_kernel(mesh: wp.uint64, tris: wp.array(dtype=wp.vec3i), pts: wp.array(dtype=wp.vec3d),
                          pts32: wp.array(dtype=wp.vec3), groups: wp.array(dtype=wp.int32),
                          flag: wp.array(dtype=wp.int32)):
    f = wp.tid()
    s = tris[f]
    lo = wp.min(wp.min(pts32[s[0]], pts32[s[1]]), pts32[s[2]])
    hi = wp.max(wp.max(pts32[s[0]], pts32[s[1]]), pts32[s[2]])
    pad = wp.vec3(1.0e-5) * (1.0 + wp.length(hi - lo))
    query = wp.mesh_query_aabb(mesh, lo - pad, hi + pad)
    g = int(0)  # noqa: UP018, RUF046 (warp: a mutable local for mesh_query_next)
    while wp.mesh_query_next(query, g):
        if g > f and groups[g] == groups[f]:
            t = tris[g]
            if _edges_cross(s, t, pts) or _edges_cross(t, s, pts):
                flag[f] = 1
                flag[g] = 1


def self_intersecting_faces(verts: torch.Tensor, faces: torch.Tensor, groups: torch.Tensor | None = None
                            ) -> torch.Tensor:
    """(F,) bool: faces of the mesh (V, 3) / (F, 3) that cross another face (see the module docstring);
    with ``groups`` (F,) int, only crossings between faces of the same group count.

    Runs on warp on the tensors' device (CPU or CUDA)."""
    check_mesh(verts, faces)
    if groups is not None and tuple(groups.shape) != (faces.shape[0],):
        raise ValueError(f"groups must have shape ({faces.shape[0]},), got {tuple(groups.shape)}")
    if faces.shape[0] == 0:
        return torch.zeros(0, dtype=torch.bool, device=faces.device)
    init_warp()
    dev = str(verts.device)
    v64 = verts.detach().double().contiguous()
    v32 = v64.float().contiguous()
    f32 = faces.detach().to(torch.int32).contiguous()
    mesh = wp.Mesh(points=wp.from_torch(v32, dtype=wp.vec3), indices=wp.from_torch(f32.reshape(-1)))
    flag = torch.zeros(faces.shape[0], dtype=torch.int32, device=faces.device)
    grp = torch.zeros_like(flag) if groups is None else groups.to(device=faces.device, dtype=torch.int32).contiguous()
    wp.launch(self_intersect_kernel, dim=faces.shape[0], device=dev,
              inputs=[mesh.id, wp.from_torch(f32, dtype=wp.vec3i), wp.from_torch(v64, dtype=wp.vec3d),
                      wp.from_torch(v32, dtype=wp.vec3), wp.from_torch(grp), wp.from_torch(flag)])
    return flag.bool()


def self_intersection_fraction(verts: torch.Tensor, faces: torch.Tensor) -> float:
    """Fraction of the faces that cross another face (0 for an empty mesh)."""
    flag = self_intersecting_faces(verts, faces)
    return float(flag.double().mean()) if flag.numel() else 0.0
