"""Unsigned distance fields of a triangle mesh on a warp BVH: L2 and the paper's L∞ (eq. 4).

For a point P with closest surface point Q (``wp.mesh_query_point_no_sign``):

* ``l2``:   D(P) = |P - Q|.
* ``linf``: D∞(P) = max over the triangles T_i incident to Q of the distance from P to T_i's plane,
  where "incident" means the closest face when Q is inside it, the faces through the edge when Q
  lies on an edge, and the faces around the vertex when Q is a vertex (found from the welded
  mesh's edge/vertex → faces tables in ``prepare.CleanMesh``). The ε-envelope {D∞ < ε} is then the
  polyhedral offset of the surface: planes pushed out by ε meet in sharp edges and corners instead
  of the cylinders and spheres of the L2 offset.

Because Q lies on every incident plane, D∞ <= |P - Q|. Near an open boundary or a knife edge the
incident planes can all be nearly parallel to PQ, so D∞ alone would let the envelope run off far
beyond the surface (infinitely, in the plane of a boundary triangle). We therefore bound it:
``D = max(D∞, |P - Q| / kappa)`` with ``kappa = 2``, which keeps every corner whose edges meet at 60°
or more exactly sharp (a 90° corner of three faces needs only sqrt(3)) and keeps the envelope within
``kappa * eps`` of the surface.

Every evaluation also returns the unit gradient of D (the normal of its level set): the normal of
the maximising plane, oriented towards P, for L∞; (P - Q) / |P - Q| for L2 and where the bound
dominates. The dual-vertex QEF uses these normals.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import warp as wp

from topomesh.remesh.clean import CleanMesh

KAPPA = 2.0
FEATURE_TOL = 1e-3  # grid units: Q this close to an edge / vertex counts as lying on it
DISTANCES = {"l2": 0, "linf": 1}  # the L2 / L∞ choice, as the warp struct stores it
LINF = wp.constant(1)


@wp.struct
class Surface:
    mesh: wp.uint64
    pts: wp.array(dtype=wp.vec3)
    tris: wp.array(dtype=wp.vec3i)
    normals: wp.array(dtype=wp.vec3)
    face_edge: wp.array(dtype=wp.vec3i)
    edge_offsets: wp.array(dtype=wp.int32)
    edge_faces: wp.array(dtype=wp.int32)
    vert_offsets: wp.array(dtype=wp.int32)
    vert_faces: wp.array(dtype=wp.int32)
    distance: int  # DISTANCES[name]
    kappa: float
    max_dist: float
    tol: float


@wp.func
def _max_plane(s: Surface, p: wp.vec3, start: int, end: int, faces: wp.array(dtype=wp.int32), best: float,
               g: wp.vec3) -> wp.vec4:
    b = best
    bg = g
    for k in range(start, end):
        j = faces[k]
        n = s.normals[j]
        sd = wp.dot(p - s.pts[s.tris[j][0]], n)
        if wp.abs(sd) > b:
            b = wp.abs(sd)
            bg = n * wp.sign(sd)
    return wp.vec4(b, bg[0], bg[1], bg[2])


@wp.func
def field(s: Surface, p: wp.vec3) -> wp.vec4:
    """(D, grad D) at p; D = max_dist (L2) or max_dist / kappa (L∞) when no face is that close."""
    q = wp.mesh_query_point_no_sign(s.mesh, p, s.max_dist)
    if not q.result:
        far = s.max_dist
        if s.distance == LINF:
            far = s.max_dist / s.kappa
        return wp.vec4(far, 0.0, 0.0, 0.0)
    f = q.face
    qp = wp.mesh_eval_position(s.mesh, f, q.u, q.v)
    d = p - qp
    l2 = wp.length(d)
    g = s.normals[f]
    if l2 > 1.0e-9:
        g = d / l2
    if s.distance != LINF:
        return wp.vec4(l2, g[0], g[1], g[2])
    tri = s.tris[f]
    # feature of the closest face that holds Q: a vertex, else an edge, else its interior
    for i in range(3):
        if wp.length(qp - s.pts[tri[i]]) < s.tol:
            vi = tri[i]
            return _max_plane(s, p, s.vert_offsets[vi], s.vert_offsets[vi + 1], s.vert_faces, l2 / s.kappa, g)
    for i in range(3):
        pa = s.pts[tri[(i + 1) % 3]]
        pb = s.pts[tri[(i + 2) % 3]]
        e = pb - pa
        if wp.length(wp.cross(qp - pa, e)) < s.tol * wp.length(e):
            ei = s.face_edge[f][i]
            return _max_plane(s, p, s.edge_offsets[ei], s.edge_offsets[ei + 1], s.edge_faces, l2 / s.kappa, g)
    return wp.vec4(l2, g[0], g[1], g[2])


@wp.kernel
def corner_field_kernel(s: Surface, pts: wp.array(dtype=wp.vec3i), out: wp.array(dtype=float)):
    i = wp.tid()
    c = pts[i]
    out[i] = field(s, wp.vec3(float(c[0]), float(c[1]), float(c[2])))[0]


@wp.kernel
def point_field_kernel(s: Surface, pts: wp.array(dtype=wp.vec3), dist: wp.array(dtype=float),
                       grad: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    r = field(s, pts[i])
    dist[i] = r[0]
    grad[i] = wp.vec3(r[1], r[2], r[3])


@wp.kernel
def edge_crossing_kernel(s: Surface, pa: wp.array(dtype=wp.vec3), pb: wp.array(dtype=wp.vec3),
                         da: wp.array(dtype=float), db: wp.array(dtype=float), eps: float, iters: int,
                         out_pt: wp.array(dtype=wp.vec3), out_n: wp.array(dtype=wp.vec3)):
    """Root of D - eps on the segment a (D < eps) -> b (D >= eps), by Illinois regula falsi."""
    i = wp.tid()
    a = pa[i]
    b = pb[i]
    t0 = float(0.0)
    t1 = float(1.0)
    f0 = da[i] - eps
    f1 = wp.max(db[i] - eps, 1.0e-6)
    side = int(0)
    n = wp.vec3(0.0)
    for _it in range(iters):
        t = (t0 * f1 - t1 * f0) / (f1 - f0)
        span = t1 - t0
        t = wp.clamp(t, t0 + 0.01 * span, t1 - 0.01 * span)  # keep shrinking the bracket
        r = field(s, a + (b - a) * t)
        ft = r[0] - eps
        n = wp.vec3(r[1], r[2], r[3])
        if ft < 0.0:
            t0 = t
            f0 = ft
            if side == -1:
                f1 = f1 * 0.5
            side = -1
        else:
            t1 = t
            f1 = ft
            if side == 1:
                f0 = f0 * 0.5
            side = 1
    t = (t0 * f1 - t1 * f0) / (f1 - f0)
    out_pt[i] = a + (b - a) * t
    out_n[i] = n


@dataclass
class DistanceField:
    """A mesh in grid units on a warp device, queried for D and its gradient. (Warp arrays made
    with ``wp.from_torch`` hold their tensors, so the struct keeps its buffers alive.)"""

    surface: Surface
    mesh: wp.Mesh
    device: str
    eps: float
    distance: str  # "l2" or "linf"

    @property
    def reach(self) -> float:
        """Grid units beyond which D >= eps for sure (the band's half width)."""
        return KAPPA * self.eps if self.distance == "linf" else self.eps

    def at_corners(self, corners: torch.Tensor) -> torch.Tensor:
        """(M,) float32 D at lattice corners (M, 3) int."""
        m = corners.shape[0]
        out = torch.empty(m, dtype=torch.float32, device=corners.device)
        if m:
            wp.launch(corner_field_kernel, dim=m, device=self.device,
                      inputs=[self.surface, wp.from_torch(corners.to(torch.int32).contiguous(), dtype=wp.vec3i),
                              wp.from_torch(out)])
        return out

    def at_points(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """D (M,) and unit gradient (M, 3) at points (M, 3) float (grid units)."""
        m = points.shape[0]
        dist = torch.empty(m, dtype=torch.float32, device=points.device)
        grad = torch.empty((m, 3), dtype=torch.float32, device=points.device)
        if m:
            wp.launch(point_field_kernel, dim=m, device=self.device,
                      inputs=[self.surface, wp.from_torch(points.to(torch.float32).contiguous(), dtype=wp.vec3),
                              wp.from_torch(dist), wp.from_torch(grad, dtype=wp.vec3)])
        return dist, grad

    def crossings(self, a: torch.Tensor, b: torch.Tensor, da: torch.Tensor, db: torch.Tensor,
                  iters: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Points (M, 3) where D = eps on segments a -> b (M, 3) with D(a) = da < eps <= D(b) = db,
        and the unit gradient (M, 3) there (from the last evaluation)."""
        if iters < 1:
            raise ValueError(f"crossing refinement needs at least 1 iteration, got {iters}")
        m = a.shape[0]
        pt = torch.empty((m, 3), dtype=torch.float32, device=a.device)
        nrm = torch.empty((m, 3), dtype=torch.float32, device=a.device)
        if m:
            v3 = lambda t: wp.from_torch(t.to(torch.float32).contiguous(), dtype=wp.vec3)  # noqa: E731
            wp.launch(edge_crossing_kernel, dim=m, device=self.device,
                      inputs=[self.surface, v3(a), v3(b), wp.from_torch(da.float().contiguous()),
                              wp.from_torch(db.float().contiguous()), float(self.eps), int(iters),
                              wp.from_torch(pt, dtype=wp.vec3), wp.from_torch(nrm, dtype=wp.vec3)])
        return pt, nrm


def build_field(mesh: CleanMesh, grid_verts: torch.Tensor, distance: str, eps: float) -> DistanceField:
    """Distance field of ``mesh`` with vertices in grid units grid_verts (V, 3), on their device."""
    if distance not in DISTANCES:
        raise ValueError(f"distance must be one of {sorted(DISTANCES)}, got {distance!r}")
    dev = str(grid_verts.device)
    v32 = grid_verts.to(torch.float32).contiguous()
    f32 = mesh.faces.to(torch.int32).contiguous()
    pts = wp.from_torch(v32, dtype=wp.vec3)
    wmesh = wp.Mesh(points=pts, indices=wp.from_torch(f32.reshape(-1)))
    p = grid_verts.double()[mesh.faces]
    normals = torch.nn.functional.normalize(torch.linalg.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], dim=1), dim=1)
    i32 = lambda t: wp.from_torch(t.to(torch.int32).contiguous())  # noqa: E731
    s = Surface()
    s.mesh = wmesh.id
    s.pts = pts
    s.tris = wp.from_torch(f32, dtype=wp.vec3i)
    s.normals = wp.from_torch(normals.to(torch.float32).contiguous(), dtype=wp.vec3)
    s.face_edge = wp.from_torch(mesh.face_edge.to(torch.int32).contiguous(), dtype=wp.vec3i)
    s.edge_offsets = i32(mesh.edge_offsets)
    s.edge_faces = i32(mesh.edge_faces)
    s.vert_offsets = i32(mesh.vert_offsets)
    s.vert_faces = i32(mesh.vert_faces)
    s.distance = DISTANCES[distance]
    s.kappa = KAPPA
    # queries look one voxel beyond the envelope so that crossing brackets get real values
    reach = KAPPA * eps if distance == "linf" else eps
    s.max_dist = float(reach + 1.0)
    s.tol = FEATURE_TOL
    return DistanceField(surface=s, mesh=wmesh, device=dev, eps=float(eps), distance=distance)
