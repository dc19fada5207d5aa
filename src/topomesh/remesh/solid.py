"""The closed part of the input, for the true-surface output: inside tests and edge hits on warp BVHs.

The *solid* is the union of the input's closed, consistently oriented components
(``CleanMesh.closed``) that have some volume (mean thickness 2 V / A at least ``MIN_THICKNESS``
voxel: a doubled sheet or a sliver of a part is closed but encloses nothing, so it stays open),
each turned outward (positive signed volume). Inner shells (cavities) are turned outward too, so
the part they bound counts as solid, as the flood fill fills it anyway. Open sheets, soups and
components with unbalanced edges are not in it: the remesher keeps their envelope.

* ``inside``: a point (a lattice corner) is inside the solid when it is inside any of its
  components, each tested on its own BVH (components whose bounding box misses the point are
  skipped). When the closest point of a component lies inside a face, that face's side decides
  (exact for a closed surface that does not cross itself: the segment to the closest point crosses
  nothing); on an edge or a vertex, and near faces that cross another face of their component or
  sit on a non-manifold edge, warp's fast winding number decides. (Angle-weighted pseudo-normals
  would also settle edges and vertices, but warp's sums the normals of every face at the closest
  distance, so at a point equidistant from two opposite faces, mid-way through a slab, it cancels.)
  Testing components one by one, instead of the winding number of their union, keeps overlapping
  parts (assemblies) as cheap as single parts. A point within ``TOUCH`` of the surface counts as
  inside, so a face lying on a lattice plane puts its corners consistently inside instead of by
  round-off.
* ``edge_hits``: where a grid edge from an outside corner to an inside one first meets the solid's
  surface (a ray from the outside end), with the hit face's unit normal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import warp as wp

from topomesh.metrics.intersections import self_intersecting_faces
from topomesh.remesh.clean import CleanMesh

TOUCH = 1e-4  # grid units: a corner this close to the solid's surface counts as inside
MIN_THICKNESS = 0.1  # voxels: closed components thinner than this on average are not solid
RAY_EXTEND = 1e-3  # grid units: edge rays start this far outside the edge and end this far beyond it
NEAREST_SAMPLES = 16  # points along an edge whose ray missed the surface, to find where it comes closest
GRAZE = 0.05  # grid units: such an edge meets the surface if it comes this close to it
BARY_EDGE = wp.constant(1e-6)  # barycentric coordinate below which a closest point is on an edge or vertex
INNER_STEP = 1e-2  # grid units off a face's centre at which its outer side is tested (``build_solid``)


FACE_OUTER, FACE_INNER, FACE_WINDING = 0, 1, 2  # face classes of ``Solid.face_class``


@wp.func
def _part_side(mesh: wp.uint64, p: wp.vec3, reach: float, face_class: wp.array(dtype=wp.int32), start: int,
               touch: float) -> int:
    """1 if p is inside the component ``mesh`` (faces at ``start`` in face_class) or touches it, else 0."""
    q = wp.mesh_query_point_no_sign(mesh, p, reach)
    side = int(0)
    if q.result:
        cls = face_class[start + q.face]
        d = p - wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        if cls == FACE_INNER or wp.length(d) < touch:
            side = 1
        elif cls == FACE_WINDING or wp.min(wp.min(q.u, q.v), 1.0 - q.u - q.v) < BARY_EDGE:
            if wp.mesh_query_point_sign_winding_number(mesh, p, reach, 2.0, 0.5).sign < 0.0:
                side = 1
        elif wp.dot(d, wp.mesh_eval_face_normal(mesh, q.face)) < 0.0:
            side = 1
    return side


@wp.kernel
def inside_kernel(ids: wp.array(dtype=wp.uint64), lo: wp.array(dtype=wp.vec3), hi: wp.array(dtype=wp.vec3),
                  face_start: wp.array(dtype=wp.int32), face_class: wp.array(dtype=wp.int32),
                  reach: wp.array(dtype=float), pts: wp.array(dtype=wp.vec3), touch: float,
                  out: wp.array(dtype=wp.uint8)):
    i = wp.tid()
    p = pts[i]
    inside = int(0)
    for k in range(ids.shape[0]):
        if inside == 0:
            a = lo[k]
            b = hi[k]
            if p[0] >= a[0] and p[1] >= a[1] and p[2] >= a[2] and p[0] <= b[0] and p[1] <= b[1] and p[2] <= b[2]:
                inside = _part_side(ids[k], p, reach[k], face_class, face_start[k], touch)
    out[i] = wp.uint8(inside)


@wp.kernel
def face_side_kernel(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), tris: wp.array(dtype=wp.vec3i), step: float,
                     out: wp.array(dtype=wp.int32)):
    """1 where the point just off face f's outer side is inside the mesh (winding number >= 1/2)."""
    f = wp.tid()
    t = tris[f]
    a = pts[t[0]]
    b = pts[t[1]]
    c = pts[t[2]]
    n = wp.normalize(wp.cross(b - a, c - a))
    q = wp.mesh_query_point_sign_winding_number(mesh, (a + b + c) / 3.0 + n * step, 1.0e6, 2.0, 0.5)
    out[f] = 0
    if q.sign < 0.0:
        out[f] = 1


@wp.kernel
def edge_hit_kernel(mesh: wp.uint64, outer: wp.array(dtype=wp.vec3), inner: wp.array(dtype=wp.vec3), ext: float,
                    hit: wp.array(dtype=wp.uint8), out_pt: wp.array(dtype=wp.vec3), out_n: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    b = outer[i]
    a = inner[i]
    span = wp.length(a - b)
    d = (a - b) / span
    q = wp.mesh_query_ray(mesh, b - d * ext, d, span + 2.0 * ext)
    if q.result:
        t = wp.clamp(q.t - ext, 0.0, span)
        hit[i] = wp.uint8(1)
        out_pt[i] = b + d * t
        out_n[i] = q.normal
    else:
        hit[i] = wp.uint8(0)


@wp.kernel
def edge_nearest_kernel(mesh: wp.uint64, outer: wp.array(dtype=wp.vec3), inner: wp.array(dtype=wp.vec3),
                        samples: int, max_dist: float, out_pt: wp.array(dtype=wp.vec3),
                        out_n: wp.array(dtype=wp.vec3), out_d: wp.array(dtype=float)):
    """The sample of the segment outer -> inner closest to the surface, with that closest face's normal."""
    i = wp.tid()
    b = outer[i]
    a = inner[i]
    best = float(1.0e30)
    bp = a
    bn = wp.normalize(b - a)
    for k in range(samples + 1):
        p = b + (a - b) * (float(k) / float(samples))
        q = wp.mesh_query_point_no_sign(mesh, p, max_dist)
        if q.result:
            d = wp.length(p - wp.mesh_eval_position(mesh, q.face, q.u, q.v))
            if d < best:
                best = d
                bp = p
                bn = wp.mesh_eval_face_normal(mesh, q.face)
    out_pt[i] = bp
    out_n[i] = bn
    out_d[i] = best


def _wp_mesh(points: torch.Tensor, faces: torch.Tensor, winding: bool) -> tuple[wp.Mesh, tuple]:
    """A warp mesh and the tensors its arrays view (kept alive with it)."""
    pts = points.to(torch.float32).contiguous()
    idx = faces.to(torch.int32).reshape(-1).contiguous()
    m = wp.Mesh(points=wp.from_torch(pts, dtype=wp.vec3), indices=wp.from_torch(idx), support_winding_number=winding)
    return m, (pts, idx)


@dataclass
class Solid:
    """The solid of a mesh in grid units on a warp device (see the module docstring)."""

    union: wp.Mesh  # every solid face, for edge hits
    parts: list[wp.Mesh]  # one per component, for inside tests
    ids: wp.array
    lo: wp.array
    hi: wp.array
    face_start: wp.array  # (C,) int32: first face of each part in face_class
    face_class: wp.array  # (S,) int32 per part face: FACE_OUTER, FACE_INNER or FACE_WINDING
    reach: wp.array  # (C,) float: query radius per component (its bounding-box diagonal + 1)
    device: str
    num_faces: int
    keep: list = field(default_factory=list)  # tensors the warp arrays view

    def inside(self, points: torch.Tensor) -> torch.Tensor:
        """(M,) bool: points (M, 3) (grid units; lattice corners as ints) inside the solid or touching
        its surface."""
        m = points.shape[0]
        out = torch.zeros(m, dtype=torch.uint8, device=points.device)
        if m:
            wp.launch(inside_kernel, dim=m, device=self.device,
                      inputs=[self.ids, self.lo, self.hi, self.face_start, self.face_class, self.reach,
                              wp.from_torch(points.to(torch.float32).contiguous(), dtype=wp.vec3), TOUCH,
                              wp.from_torch(out)])
        return out.bool()

    def edge_hits(self, outer: torch.Tensor, inner: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """First surface point on each segment outer -> inner (K, 3) float (grid units).

        Returns hit (K,) bool, points (K, 3) and the hit faces' unit normals (K, 3), float32. Rows
        without a ray hit (a surface that only grazes the edge, e.g. lies in a plane through it, or
        touches it at an end) get the edge's point nearest the surface among ``NEAREST_SAMPLES`` + 1
        and that closest face's normal, and count as a hit when that point is within ``GRAZE`` of
        the surface."""
        k = outer.shape[0]
        hit = torch.zeros(k, dtype=torch.uint8, device=outer.device)
        pts = torch.zeros((k, 3), dtype=torch.float32, device=outer.device)
        nrm = torch.zeros((k, 3), dtype=torch.float32, device=outer.device)
        if not k:
            return hit.bool(), pts, nrm
        v3 = lambda t: wp.from_torch(t.to(torch.float32).contiguous(), dtype=wp.vec3)  # noqa: E731
        wp.launch(edge_hit_kernel, dim=k, device=self.device,
                  inputs=[self.union.id, v3(outer), v3(inner), RAY_EXTEND, wp.from_torch(hit),
                          wp.from_torch(pts, dtype=wp.vec3), wp.from_torch(nrm, dtype=wp.vec3)])
        miss = torch.nonzero(hit == 0).squeeze(1)
        if miss.numel():
            mp = torch.empty((miss.numel(), 3), dtype=torch.float32, device=outer.device)
            mn = torch.empty_like(mp)
            md = torch.empty(miss.numel(), dtype=torch.float32, device=outer.device)
            wp.launch(edge_nearest_kernel, dim=miss.numel(), device=self.device,
                      inputs=[self.union.id, v3(outer[miss]), v3(inner[miss]), NEAREST_SAMPLES, 2.0,
                              wp.from_torch(mp, dtype=wp.vec3), wp.from_torch(mn, dtype=wp.vec3), wp.from_torch(md)])
            pts[miss], nrm[miss] = mp, mn
            hit[miss] = (md < GRAZE).to(torch.uint8)
        return hit.bool(), pts, nrm


def _per_component(values: torch.Tensor, comp: torch.Tensor, n: int) -> torch.Tensor:
    return torch.zeros(n, dtype=values.dtype, device=values.device).index_add_(0, comp, values)


def solid_components(mesh: CleanMesh, grid_verts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Which faces form the solid (F,) bool, and those faces (S, 3) turned so that every component has
    a positive signed volume (grid units)."""
    comp = mesh.component
    n = int(comp.max()) + 1
    p = grid_verts.double()[mesh.faces]
    vol = _per_component((p[:, 0] * torch.linalg.cross(p[:, 1], p[:, 2], dim=1)).sum(1) / 6, comp, n)
    area = _per_component(torch.linalg.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], dim=1).norm(dim=1) / 2, comp, n)
    thick = 2 * vol.abs() >= MIN_THICKNESS * area
    keep = mesh.closed & thick[comp]
    faces = mesh.faces[keep]
    flip = (vol < 0)[comp[keep]]
    return keep, torch.where(flip[:, None], faces[:, [0, 2, 1]], faces)


def _uncertain_faces(faces: torch.Tensor, weld: torch.Tensor, crossing: torch.Tensor) -> torch.Tensor:
    """(S,) bool: faces where the pseudo-normal sign can be wrong: those crossing another face of
    their component, and those on a non-manifold (balanced) edge under the tolerance weld."""
    fw = weld[faces]
    nv = int(weld.max()) + 1
    a = fw.reshape(-1)
    b = fw[:, [1, 2, 0]].reshape(-1)
    _, inv, cnt = torch.unique(torch.minimum(a, b) * nv + torch.maximum(a, b), return_inverse=True, return_counts=True)
    return crossing | (cnt[inv] != 2).reshape(-1, 3).any(dim=1)


def build_solid(mesh: CleanMesh, grid_verts: torch.Tensor) -> Solid | None:
    """The solid of ``mesh`` with vertices in grid units grid_verts (V, 3), or None when it has none.

    Faces are classed for ``Solid.inside``: the side of an *outer* face at a closest point inside
    it is exact; an *inner* face (one that crosses nothing but lies inside its own
    component, e.g. the part of a self-overlapping lobe inside another) has the inside on both
    sides; near a face that crosses another face of its component or sits on a non-manifold edge,
    the winding number decides."""
    keep, faces = solid_components(mesh, grid_verts)
    if not bool(keep.any()):
        return None
    dev = str(grid_verts.device)
    tdev = grid_verts.device
    _, comp = torch.unique(mesh.component[keep], return_inverse=True)
    order = torch.argsort(comp, stable=True)
    faces, comp = faces[order], comp[order]
    n = int(comp.max()) + 1
    uncertain = _uncertain_faces(faces, mesh.weld, self_intersecting_faces(grid_verts.double(), faces, groups=comp))
    union, held = _wp_mesh(grid_verts, faces, False)
    keep_alive = [held]
    parts, los, his, reach, classes = [], [], [], [], []
    counts = torch.bincount(comp, minlength=n)
    start = torch.cumsum(counts, 0) - counts
    for k in range(n):
        sel = slice(int(start[k]), int(start[k] + counts[k]))
        used, local = torch.unique(faces[sel], return_inverse=True)
        pk = grid_verts[used]
        unc = uncertain[sel]
        any_unc = bool(unc.any())
        m, held = _wp_mesh(pk, local, True)
        cls = torch.full((local.shape[0],), FACE_OUTER, dtype=torch.int32, device=tdev)
        if any_unc:
            side = torch.zeros(local.shape[0], dtype=torch.int32, device=tdev)
            wp.launch(face_side_kernel, dim=local.shape[0], device=dev,
                      inputs=[m.id, wp.from_torch(held[0], dtype=wp.vec3),
                              wp.from_torch(local.to(torch.int32).contiguous(), dtype=wp.vec3i), INNER_STEP,
                              wp.from_torch(side)])
            cls = torch.where(side == 1, FACE_INNER, cls)
            cls = torch.where(unc, FACE_WINDING, cls)
        parts.append(m)
        keep_alive.append(held)
        classes.append(cls)
        lo, hi = pk.amin(0) - 2 * TOUCH, pk.amax(0) + 2 * TOUCH
        los.append(lo)
        his.append(hi)
        reach.append(float((hi - lo).norm()) + 1.0)
    return Solid(union=union, parts=parts, ids=wp.array([m.id for m in parts], dtype=wp.uint64, device=dev),
                 lo=wp.from_torch(torch.stack(los).float().contiguous(), dtype=wp.vec3),
                 hi=wp.from_torch(torch.stack(his).float().contiguous(), dtype=wp.vec3),
                 face_start=wp.from_torch(start.to(torch.int32).contiguous()),
                 face_class=wp.from_torch(torch.cat(classes).contiguous()),
                 reach=wp.from_torch(torch.tensor(reach, dtype=torch.float32, device=tdev)),
                 device=dev, num_faces=int(faces.shape[0]), keep=keep_alive)
