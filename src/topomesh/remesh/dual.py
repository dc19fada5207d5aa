"""Dual vertex placement and quad splits on the envelope {D < eps} or on the input's surface (ODC-style,
after Manifold / Occupancy-based Dual Contouring).

* Crossings: on every grid edge whose occupancy changes, the point where D = eps, found by
  Illinois regula falsi on D along the edge (warp, ``distance.edge_crossing_kernel``), with the
  unit gradient of D there as its normal. The inside end of such an edge always has D < eps (it
  is unreachable from outside only because it is blocked) and the outside end D >= eps. For the
  true-surface output, edges from a corner inside the input instead get the point where they
  meet the input's closed part, with its face normal (see ``edge_crossings``).
* QEF: each dual vertex (a DMC group of a cell) minimises sum_i (n_i . (x - p_i))^2 over the
  crossings (p_i, n_i) of its group's edges, solved as ``x = c + A^+ (b - A c)`` around the
  crossings' mean c with a truncated pseudo-inverse (eigenvalues below ``QEF_TRUNC`` of the largest
  are dropped, so flat and curved patches fall back to c along their tangent directions, and
  only real edges and corners pull the vertex off it). The result is clamped into its cell (shrunk
  by ``CELL_MARGIN``), so vertices stay inside their voxels, as the DMC record and the codec need.
* Splits: each quad is cut along the diagonal whose midpoint lies closer to the level set D = eps.
"""

from __future__ import annotations

import torch
import warp as wp

from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc import DMCTopology
from topomesh.remesh.distance import DistanceField
from topomesh.remesh.solid import Solid

QEF_TRUNC = 0.05
MIDPOINT_WEIGHT = 0.05  # QEF weight of a crossing placed at its edge's midpoint (``edge_crossings``)
SLIDE_REG = wp.constant(1e-3)  # of the largest eigenvalue: the cost of sliding along a free direction
CELL_MARGIN = 1e-3
SLIVER_AREA = 1e-3
FOLD_COS = -0.5
PLANAR_GAP = 0.05  # voxels between the two diagonals' midpoints below which a quad counts as planar


def edge_crossings(topo: DMCTopology, field: DistanceField, corner_dist, iters: int, solid: Solid | None = None,
                   input_inside=None):
    """Crossing point, normal and target level of every sign-changing grid edge.

    Args:
        topo: DMC topology of the surface voxels.  field: the distance field (grid units).
        corner_dist: callable mapping lattice corners (M, 3) int64 to known D values (M,) float.
        iters: regula falsi steps per edge.
        solid, input_inside: for the true-surface output, the input's closed part and a callable
            mapping corners (M, 3) int64 to (M,) bool "inside the input". An edge whose inside end is
            inside the input gets the point where it meets the solid's surface (from its outside end)
            and that face's normal, level 0. The others get the envelope's D = eps crossing (level
            eps) when D brackets eps, else (an edge between a kept envelope corner and a flipped one,
            both outside the input) its midpoint with the edge direction as normal (level eps / 2;
            ``MIDPOINT_WEIGHT`` in the QEF, so the real crossings of its group place the vertex).
    Returns:
        edge index (K,) into ``topo.grid`` edges, points (K, 3) and unit normals (K, 3), float32, and
        the level (K,) of D that each crossing lies on (eps for the envelope, 0 on the input).
    """
    grid = topo.grid
    ec = grid.edge_corners
    occ = topo.occ
    cross = torch.nonzero(occ[ec[:, 0]] != occ[ec[:, 1]]).squeeze(1)
    lo, hi = ec[cross, 0], ec[cross, 1]
    low_inside = occ[lo]
    inner = torch.where(low_inside, lo, hi)
    outer = torch.where(low_inside, hi, lo)
    ci, co = grid.corners[inner], grid.corners[outer]
    da, db = corner_dist(ci), corner_dist(co)
    level = torch.full((cross.shape[0],), field.eps, dtype=torch.float32, device=ci.device)
    if solid is None:
        pts, nrm = field.crossings(ci.float(), co.float(), da, db, iters)
        return cross, pts, nrm, level
    pts = (ci + co).float() / 2
    nrm = torch.nn.functional.normalize((co - ci).float(), dim=1)
    level.fill_(field.eps / 2)
    cand = torch.nonzero(input_inside(ci)).squeeze(1)
    hit, hp, hn = solid.edge_hits(co[cand].float(), ci[cand].float())
    on_input = cand[hit]
    pts[on_input], nrm[on_input], level[on_input] = hp[hit], hn[hit], 0.0
    envelope = (da < field.eps) & (db >= field.eps)
    envelope[on_input] = False
    env = torch.nonzero(envelope).squeeze(1)
    pts[env], nrm[env] = field.crossings(ci[env].float(), co[env].float(), da[env], db[env], iters)
    level[env] = field.eps
    return cross, pts, nrm, level


def _group_rows(topo: DMCTopology, edge_idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """For each (voxel, local edge) of a DMC group: its dual vertex (G,) and its crossing's row (G,)."""
    grid = topo.grid
    row_of_edge = torch.full((grid.edge_keys.shape[0],), -1, dtype=torch.long, device=grid.device)
    row_of_edge[edge_idx] = torch.arange(edge_idx.shape[0], device=grid.device)
    voxel, local = torch.nonzero(topo.edge_group >= 0, as_tuple=True)
    vert = topo.voxel_vert_offset[voxel] + topo.edge_group[voxel, local]
    row = row_of_edge[grid.voxel_edges[voxel, local]]
    if bool((row < 0).any()):
        raise RuntimeError("a DMC crossing edge has no crossing point; this is a bug, please report it")
    return vert, row


def crossing_weights(level: torch.Tensor, eps: float) -> torch.Tensor:
    """(K,) QEF weights: ``MIDPOINT_WEIGHT`` for midpoint crossings (level strictly between 0 and eps), else 1."""
    mid = (level > 0) & (level < eps)
    return torch.where(mid, torch.full_like(level, MIDPOINT_WEIGHT), torch.ones_like(level))


def vertex_levels(topo: DMCTopology, edge_idx: torch.Tensor, level: torch.Tensor) -> torch.Tensor:
    """(V,) float32 mean level of the crossings of each dual vertex's group."""
    vert, row = _group_rows(topo, edge_idx)
    nv = topo.num_verts
    cnt = torch.zeros(nv, dtype=torch.float32, device=level.device).index_add_(0, vert, torch.ones_like(level[row]))
    tot = torch.zeros(nv, dtype=torch.float32, device=level.device).index_add_(0, vert, level[row])
    return tot / cnt.clamp(min=1)


def qef_vertices(topo: DMCTopology, edge_idx: torch.Tensor, pts: torch.Tensor, nrm: torch.Tensor,
                 slide: bool = False, weight: torch.Tensor | None = None) -> torch.Tensor:
    """(V, 3) float32 dual vertices (grid units) from the edge crossings (see module docstring);
    ``slide``: a QEF optimum outside its cell moves to the best point inside it rather than being
    clamped (``qef_kernel``); ``weight`` (K,): each crossing's weight in the mass point and the QEF
    (default 1)."""
    grid = topo.grid
    dev = grid.device
    vert, row = _group_rows(topo, edge_idx)
    p = pts[row].double()
    n = nrm[row].double()
    wt = torch.ones_like(p[:, 0]) if weight is None else weight[row].double()
    nv = topo.num_verts
    cnt = torch.zeros(nv, dtype=torch.float64, device=dev).index_add_(0, vert, wt)
    c = torch.zeros((nv, 3), dtype=torch.float64, device=dev).index_add_(0, vert, p * wt[:, None]) / cnt[:, None]
    rel = p - c[vert]  # around the mass point, so float32 in the solve loses nothing
    nw = n * wt[:, None]
    a = torch.zeros((nv, 3, 3), dtype=torch.float64, device=dev).index_add_(0, vert, nw[:, :, None] * n[:, None, :])
    b = torch.zeros((nv, 3), dtype=torch.float64, device=dev).index_add_(0, vert, nw * (n * rel).sum(1, keepdim=True))
    lo = grid.coords[topo.vert_voxel].float()
    out = torch.empty((nv, 3), dtype=torch.float32, device=dev)
    if nv:
        f32 = lambda t, dt: wp.from_torch(t.float().contiguous(), dtype=dt)  # noqa: E731
        wp.launch(qef_kernel, dim=nv, device=str(dev),
                  inputs=[f32(a, wp.mat33), f32(b, wp.vec3), f32(c - lo.double(), wp.vec3), f32(lo, wp.vec3),
                          float(QEF_TRUNC), float(CELL_MARGIN), int(slide), wp.from_torch(out, dtype=wp.vec3)])
    return out


@wp.func
def _box_qef(m: wp.mat33, x0: wp.vec3, lo: float, hi: float) -> wp.vec3:
    """argmin over the box [lo, hi]^3 of (x - x0)^T m (x - x0), m positive definite: the best of the
    26 solutions with some coordinates fixed at a bound and the others free (the constrained optimum
    is one of them), among those that are feasible."""
    best = wp.vec3(wp.clamp(x0[0], lo, hi), wp.clamp(x0[1], lo, hi), wp.clamp(x0[2], lo, hi))
    dbest = best - x0
    ebest = wp.dot(dbest, m * dbest)
    for pat in range(1, 27):
        code = wp.vec3i(pat % 3, (pat // 3) % 3, pat // 9)  # per axis: 0 free, 1 at lo, 2 at hi
        a = wp.mat33(0.0)
        r = wp.vec3(0.0)
        for i in range(3):
            if code[i] == 0:  # row i of m (x - x0) = 0
                for j in range(3):
                    a[i, j] = m[i, j]
                r[i] = wp.dot(wp.vec3(m[i, 0], m[i, 1], m[i, 2]), x0)
            else:
                a[i, i] = 1.0
                r[i] = lo
                if code[i] == 2:
                    r[i] = hi
        x = wp.inverse(a) * r
        ok = bool(True)
        for i in range(3):
            if code[i] == 0 and (x[i] < lo - 1.0e-6 or x[i] > hi + 1.0e-6):
                ok = False
        if ok:
            x = wp.vec3(wp.clamp(x[0], lo, hi), wp.clamp(x[1], lo, hi), wp.clamp(x[2], lo, hi))
            dx = x - x0
            e = wp.dot(dx, m * dx)
            if e < ebest:
                ebest = e
                best = x
    return best


@wp.kernel
def qef_kernel(ata: wp.array(dtype=wp.mat33), atb: wp.array(dtype=wp.vec3), mass: wp.array(dtype=wp.vec3),
               lo: wp.array(dtype=wp.vec3), trunc: float, margin: float, slide: int, out: wp.array(dtype=wp.vec3)):
    """x = c + A^+ b with eigenvalues below trunc * max dropped, then into the cell (cell-local): by
    clamping, or (``slide``) by the box-constrained minimum of the truncated QEF plus ``SLIDE_REG`` *
    max |x - x0|^2, which moves a vertex along its feature line (a free direction) into the cell."""
    i = wp.tid()
    q, d = wp.eig3(ata[i])
    dmax = wp.max(wp.max(d[0], d[1]), d[2])
    b = atb[i]
    x = mass[i]
    m = wp.mat33(0.0)
    for k in range(3):
        col = wp.vec3(q[0, k], q[1, k], q[2, k])
        if d[k] > trunc * dmax and d[k] > 1.0e-12:
            x = x + col * (wp.dot(col, b) / d[k])
            m = m + wp.outer(col, col) * d[k]
    lim = 1.0 - margin
    inside = x[0] >= margin and x[1] >= margin and x[2] >= margin and x[0] <= lim and x[1] <= lim and x[2] <= lim
    if slide != 0 and not inside:
        reg = wp.max(SLIDE_REG * dmax, 1.0e-12)
        x = _box_qef(m + wp.mat33(reg, 0.0, 0.0, 0.0, reg, 0.0, 0.0, 0.0, reg), x, margin, lim)
    x = wp.vec3(wp.clamp(x[0], margin, lim), wp.clamp(x[1], margin, lim), wp.clamp(x[2], margin, lim))
    out[i] = lo[i] + x


def _split_shape(v: torch.Tensor, tris) -> tuple[torch.Tensor, torch.Tensor]:
    """Smaller triangle area (Q,) and cosine between the two triangles' normals (Q,) of a split."""
    t = v[:, torch.as_tensor(tris, device=v.device)]  # (Q, 2, 3, 3)
    n = torch.linalg.cross(t[:, :, 1] - t[:, :, 0], t[:, :, 2] - t[:, :, 0], dim=-1)  # (Q, 2, 3)
    length = n.norm(dim=-1)
    cos = (n[:, 0] * n[:, 1]).sum(-1) / (length[:, 0] * length[:, 1]).clamp(min=1e-20)
    return length.amin(dim=1) / 2, cos


def choose_splits(topo: DMCTopology, verts: torch.Tensor, field: DistanceField,
                  vert_level: torch.Tensor | None = None) -> torch.Tensor:
    """(Q,) True where quad q is cut along its 0-2 diagonal (see ``dmc.triangulate``).

    The level set is D = eps (the envelope), or, given ``vert_level`` (V,) (``vertex_levels``), D = the
    mean level of the quad's 4 vertices (0 on the input's surface). The diagonal whose midpoint is
    closer to the level set wins (for nearly planar quads, whose
    diagonal midpoints are within ``PLANAR_GAP``, the one with the larger smaller triangle),
    unless it folds the quad over (its two triangles' normals more than 120° apart) or leaves a sliver (a triangle under
    ``SLIVER_AREA`` voxel^2, e.g. three vertices on one straight feature line) and the other
    diagonal does better on that count."""
    v = verts[topo.quads]  # (Q, 4, 3)
    (a02, c02), (a13, c13) = _split_shape(v, T.QUAD_TRIS_02), _split_shape(v, T.QUAD_TRIS_13)
    m02, m13 = (v[:, 0] + v[:, 2]) / 2, (v[:, 1] + v[:, 3]) / 2
    # nearly planar quads: both cuts give the same surface, keep the better-shaped one, no query
    split = a02 >= a13
    bent = torch.nonzero((m02 - m13).norm(dim=1) > PLANAR_GAP).squeeze(1)
    d, _ = field.at_points(torch.cat((m02[bent], m13[bent])))
    target = field.eps if vert_level is None else vert_level[topo.quads[bent]].mean(dim=1).repeat(2)
    err = (d - target).abs().reshape(2, -1)
    split[bent] = err[0] <= err[1]
    split = torch.where((c02 < FOLD_COS) & (c13 > c02), torch.zeros_like(split), split)
    split = torch.where((c13 < FOLD_COS) & (c02 > c13), torch.ones_like(split), split)
    split = torch.where((a02 < SLIVER_AREA) & (a13 > a02), torch.zeros_like(split), split)
    split = torch.where((a13 < SLIVER_AREA) & (a02 > a13), torch.ones_like(split), split)
    return split


def vertex_table(topo: DMCTopology, verts: torch.Tensor) -> torch.Tensor:
    """(N, 4, 3) per (voxel, group) table of the dual vertices (V, 3); unused rows 0."""
    table = torch.zeros((topo.grid.num_voxels, T.MAX_GROUPS, 3), dtype=verts.dtype, device=verts.device)
    table[topo.vert_voxel, topo.vert_group] = verts
    return table
