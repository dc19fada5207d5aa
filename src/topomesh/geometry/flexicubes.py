"""FlexiCubes vertex placement on a sparse DMC grid (Shen et al., SIGGRAPH 2023), in pure torch.

All positions are in grid units: corner ``(i, j, k)`` of the lattice sits at ``(i, j, k) + delta``.
``to_unit_cube`` maps them to ``[-1, 1]^3``.

Signed field convention: ``s < 0`` inside, as in FlexiCubes. The decoupled form of the TopoMesh
paper builds it from a hard occupancy ``o`` (topology) and a non-negative magnitude ``u``
(geometry): ``s = (1 - 2 o) * (u + eps)``, so the sign comes from ``o`` alone and gradients reach
only ``u``; ``eps`` keeps the zero crossing defined where ``u`` is 0 at both ends.

Vertex of group g of a voxel (FlexiCubes eq. 2-3)::

    p_e = (x_a * s_b * alpha_b - x_b * s_a * alpha_a) / (s_b * alpha_b - s_a * alpha_a)
    v   = sum_{e in g} beta_e * p_e / sum_{e in g} beta_e

with corner weights alpha (N, 8) and edge weights beta (N, 12) of the voxel, both > 0 (apply
``normalize_weights`` to raw network outputs). The FlexiCubes regulariser L_dev (eq. 8) is the mean
absolute deviation of the distances |p_e - v| over the group.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc import (
    DMCTopology,
    dmc_topology,
    quad_split_from_bits,
    quad_split_from_gamma,
    triangulate,
    triangulate_fan,
)
from topomesh.geometry.grid import SparseGrid, device_const

DECOUPLED_EPS = 1e-6


def _check(name: str, t: torch.Tensor | None, shape: tuple[int, ...], grid: SparseGrid) -> None:
    if t is None:
        return
    if not isinstance(t, torch.Tensor) or tuple(t.shape) != shape:
        got = tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
        raise ValueError(f"{name} must have shape {shape}, got {got}")
    if t.device != grid.device:
        raise ValueError(f"{name} is on {t.device} but the grid is on {grid.device}")


def _check_finite(**tensors: torch.Tensor | None) -> None:
    """ValueError naming the first floating tensor with a NaN or infinity; one read from the device
    for all of them (each read waits for a GPU to finish its queue)."""
    named = [(k, t) for k, t in tensors.items() if t is not None and t.dtype.is_floating_point]
    if not named:
        return
    ok = torch.stack([torch.isfinite(t).all() for _, t in named]).tolist()
    for (name, _), good in zip(named, ok, strict=True):
        if not good:
            raise ValueError(f"{name} contains NaN or infinite values")


def normalize_weights(alpha_raw, beta_raw, gamma_raw, weight_scale: float = 0.99):
    """FlexiCubes' activations: alpha, beta = 1 + 0.99 tanh(raw) in (0.01, 1.99), gamma =
    0.99 sigmoid(raw) + 0.005 in (0, 1)."""
    alpha = torch.tanh(alpha_raw) * weight_scale + 1
    beta = torch.tanh(beta_raw) * weight_scale + 1
    gamma = torch.sigmoid(gamma_raw) * weight_scale + (1 - weight_scale) / 2
    return alpha, beta, gamma


def decoupled_field(occ: torch.Tensor, u: torch.Tensor, eps: float = DECOUPLED_EPS) -> torch.Tensor:
    """Signed field from occupancy (C,) bool and magnitude u (C,) >= 0: ``(1 - 2 o) (u + eps)``."""
    return (1 - 2 * occ.to(u.dtype)) * (u.clamp(min=0) + eps)


def corner_positions(grid: SparseGrid, delta: torch.Tensor | None, dtype=torch.float32) -> torch.Tensor:
    """(C, 3) positions of the grid corners in grid units, deformed by delta (C, 3)."""
    x = grid.corners.to(dtype)
    return x if delta is None else x + delta.to(dtype)


@dataclass(frozen=True)
class EdgeCrossings:
    """Zero crossings of the surface on the voxels' local edges, one row per (voxel, edge) pair
    whose edge has a sign change.

    Attributes:
        voxel: (M,) voxel index.  local_edge: (M,) local edge id.  vert: (M,) dual vertex id.
        points: (M, 3) crossing positions.
    """

    voxel: torch.Tensor
    local_edge: torch.Tensor
    vert: torch.Tensor
    points: torch.Tensor


def edge_crossings(topo: DMCTopology, s: torch.Tensor, alpha: torch.Tensor | None = None,
                   delta: torch.Tensor | None = None) -> EdgeCrossings:
    """FlexiCubes zero crossings p_e of every (voxel, crossing edge). s: (C,), alpha: (N, 8)."""
    grid = topo.grid
    dev = grid.device
    voxel, local = torch.nonzero(topo.edge_group >= 0, as_tuple=True)
    vert = topo.voxel_vert_offset[voxel] + topo.edge_group[voxel, local]
    ec = device_const(T.EDGE_CORNERS, dev)[local]  # (M, 2) local corner ids
    ca, cb = grid.voxel_corners[voxel, ec[:, 0]], grid.voxel_corners[voxel, ec[:, 1]]
    x = corner_positions(grid, delta, s.dtype)
    sa, sb = s[ca], s[cb]
    if alpha is not None:
        sa = sa * alpha[voxel, ec[:, 0]]
        sb = sb * alpha[voxel, ec[:, 1]]
    denom = sb - sa  # never 0: the signs differ on a crossing edge
    points = (x[ca] * sb[:, None] - x[cb] * sa[:, None]) / denom[:, None]
    return EdgeCrossings(voxel=voxel, local_edge=local, vert=vert, points=points)


def flexicubes_vertices(topo: DMCTopology, s: torch.Tensor, alpha=None, beta=None, delta=None):
    """Dual vertices (V, 3) and the per-vertex regulariser L_dev (V,)."""
    cr = edge_crossings(topo, s, alpha, delta)
    w = torch.ones_like(cr.points[:, 0]) if beta is None else beta[cr.voxel, cr.local_edge].to(s.dtype)
    nv = topo.num_verts
    wsum = torch.zeros(nv, dtype=s.dtype, device=s.device).index_add(0, cr.vert, w)
    verts = torch.zeros((nv, 3), dtype=s.dtype, device=s.device).index_add(0, cr.vert, cr.points * w[:, None])
    verts = verts / wsum[:, None]
    dist = (cr.points - verts[cr.vert]).norm(dim=1)
    cnt = torch.zeros(nv, dtype=s.dtype, device=s.device).index_add(0, cr.vert, torch.ones_like(dist))
    mean = torch.zeros(nv, dtype=s.dtype, device=s.device).index_add(0, cr.vert, dist) / cnt
    dev = torch.zeros(nv, dtype=s.dtype, device=s.device).index_add(0, cr.vert, (dist - mean[cr.vert]).abs())
    return verts, dev / cnt


def vertices_from_table(topo: DMCTopology, table: torch.Tensor) -> torch.Tensor:
    """Vertices given directly per (voxel, group): table (N, 4, 3) -> (V, 3)."""
    return table[topo.vert_voxel, topo.vert_group]


@dataclass(frozen=True)
class DMCMesh:
    """A triangle mesh extracted from a DMC grid, with its correspondence keys.

    Attributes:
        verts: (V', 3) positions in grid units; the first V are dual vertices, then (training
            triangulation only) one centre per quad.
        faces: (T, 3) int64 triangles, outward oriented; 2 (inference) or 4 (training) per quad.
        topology: the DMCTopology (vertex keys ``topology.vert_keys``, quad keys ``quad_keys``).
        split_02: (Q,) chosen quad diagonals (inference), or None for the 4-triangle split.
        reg_dev: (V,) FlexiCubes L_dev per dual vertex (zeros when vertices were given directly).
    """

    verts: torch.Tensor
    faces: torch.Tensor
    topology: DMCTopology
    split_02: torch.Tensor | None
    reg_dev: torch.Tensor

    @property
    def face_quad(self) -> torch.Tensor:
        """(T,) the quad each triangle comes from."""
        per = 2 if self.split_02 is not None else 4
        return torch.arange(self.faces.shape[0], device=self.faces.device) // per


def quad_centers(verts: torch.Tensor, quads: torch.Tensor, gamma_q: torch.Tensor | None) -> torch.Tensor:
    """(Q, 3) quad centres for the 4-triangle split: the gamma-weighted mean of the two diagonal
    midpoints, as FlexiCubes does in training; gamma_q (Q, 4) per quad corner, or None (mean)."""
    v = verts[quads]  # (Q, 4, 3)
    if gamma_q is None:
        return v.mean(dim=1)
    w02 = (gamma_q[:, 0] * gamma_q[:, 2])[:, None]
    w13 = (gamma_q[:, 1] * gamma_q[:, 3])[:, None]
    return (w02 * (v[:, 0] + v[:, 2]) / 2 + w13 * (v[:, 1] + v[:, 3]) / 2) / (w02 + w13)


def assemble_mesh(topo: DMCTopology, verts: torch.Tensor, reg_dev: torch.Tensor, *, training: bool,
                  gamma: torch.Tensor | None = None, split_bits: torch.Tensor | None = None) -> DMCMesh:
    """Triangulate ``topo`` with dual vertices ``verts`` (V, 3). Inference: 2 triangles per quad,
    split by ``split_bits`` (N, 3) if given, else by ``gamma`` (N,), else along the shorter diagonal.
    Training: 4 triangles around a (gamma-weighted) centre."""
    quads = topo.quads
    if training:
        gq = None if gamma is None else gamma[topo.quad_voxels]
        centers = quad_centers(verts, quads, gq)
        faces = triangulate_fan(quads, verts.shape[0])
        return DMCMesh(torch.cat((verts, centers)), faces, topo, None, reg_dev)
    if split_bits is not None:
        split = quad_split_from_bits(topo, split_bits)
    elif gamma is not None:
        split = quad_split_from_gamma(topo, gamma)
    else:
        v = verts[quads]
        split = (v[:, 0] - v[:, 2]).norm(dim=1) <= (v[:, 1] - v[:, 3]).norm(dim=1)
    return DMCMesh(verts, triangulate(quads, split), topo, split, reg_dev)


def flexicubes(grid: SparseGrid, s: torch.Tensor | None = None, *, occ: torch.Tensor | None = None,
               u: torch.Tensor | None = None, alpha: torch.Tensor | None = None,
               beta: torch.Tensor | None = None, gamma: torch.Tensor | None = None,
               delta: torch.Tensor | None = None, training: bool = False,
               split_bits: torch.Tensor | None = None) -> DMCMesh:
    """Extract a mesh from a sparse grid with FlexiCubes vertex placement.

    Coupled: pass ``s`` (C,) (topology = ``s < 0``). Decoupled: pass ``occ`` (C,) bool and ``u``
    (C,) >= 0 (topology = ``occ``). ``occ`` together with ``s`` uses ``occ`` for the topology (teacher
    forcing) and ``s`` for the vertices.

    Args:
        grid: the sparse grid (N voxels, C corners).
        alpha: (N, 8) > 0 corner weights;  beta: (N, 12) > 0 edge weights;  gamma: (N,) > 0 split
            weights;  delta: (C, 3) corner deformation in grid units. Defaults: 1, 1, 1, 0.
        training: 4 triangles per quad (differentiable centre) instead of 2.
        split_bits: (N, 3) bool stored quad splits (inference), overrides gamma.
    """
    s_given = s is not None
    if s is None:
        if occ is None or u is None:
            raise ValueError("pass either s (coupled) or both occ and u (decoupled)")
        _check("u", u, (grid.num_corners,), grid)
        s = decoupled_field(occ, u)
    _check("s", s, (grid.num_corners,), grid)
    if not s.dtype.is_floating_point:
        raise ValueError(f"s must be a floating tensor, got {s.dtype}")
    _check("alpha", alpha, (grid.num_voxels, 8), grid)
    _check("beta", beta, (grid.num_voxels, 12), grid)
    _check("gamma", gamma, (grid.num_voxels,), grid)
    _check("delta", delta, (grid.num_corners, 3), grid)
    _check("split_bits", split_bits, (grid.num_voxels, 3), grid)
    _check_finite(s=s if s_given else None, u=u, alpha=alpha, beta=beta, gamma=gamma, delta=delta)
    topo_occ = s < 0 if occ is None else occ
    if occ is not None and u is None and bool(((s < 0) != occ).any()):
        # teacher forcing with a coupled field: place vertices with the forced signs
        s = torch.where(occ, -s.abs(), s.abs()) + torch.where(occ, -DECOUPLED_EPS, DECOUPLED_EPS)
    topo = dmc_topology(grid, topo_occ)
    verts, reg = flexicubes_vertices(topo, s, alpha, beta, delta)
    return assemble_mesh(topo, verts, reg, training=training, gamma=gamma, split_bits=split_bits)


def mesh_from_vertex_table(grid: SparseGrid, occ: torch.Tensor, table: torch.Tensor, *,
                           split_bits: torch.Tensor | None = None, training: bool = False) -> DMCMesh:
    """Mesh from occupancy (C,) bool and vertices stored per (voxel, group), table (N, 4, 3) in
    grid units (what the remesher writes and the codec stores)."""
    _check("vertex table", table, (grid.num_voxels, T.MAX_GROUPS, 3), grid)
    _check("split_bits", split_bits, (grid.num_voxels, 3), grid)
    _check_finite(**{"vertex table": table})
    topo = dmc_topology(grid, occ)
    verts = vertices_from_table(topo, table)
    reg = torch.zeros(topo.num_verts, dtype=verts.dtype, device=verts.device)
    return assemble_mesh(topo, verts, reg, training=training, split_bits=split_bits)


def to_unit_cube(verts: torch.Tensor, res: int) -> torch.Tensor:
    """Grid units [0, res] -> [-1, 1]."""
    return verts * (2.0 / res) - 1.0
