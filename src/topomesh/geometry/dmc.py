"""Dual Marching Cubes connectivity from corner occupancy alone.

``dmc_topology(grid, occ)`` gives, for a sparse grid and a boolean occupancy at its corners, the
dual vertices (one per surface patch of a cell, keyed by ``(voxel, group)``) and one quad per grid
edge with a sign change whose 4 cells are all present. Vertices are numbered in voxel-key order and
quads in grid-edge-key order, so two extractions with the same occupancy on the same voxels give
identical faces in identical order whatever the order of the input voxels (the correspondence that
the mesh-level losses rely on).

Quads are oriented so that their normal points from inside (occ = 1) to outside.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from topomesh.geometry import dmc_tables as T
from topomesh.geometry.grid import SparseGrid, device_const

_MAX_ROUNDS = 256


def _const(array, device) -> torch.Tensor:
    return device_const(array, device)


@dataclass(frozen=True)
class DMCTopology:
    """Connectivity of a DMC mesh.

    Attributes:
        grid: the sparse grid.
        occ: (C,) bool corner occupancy (True = inside).
        case: (N,) case id of each voxel.
        rule: (N,) 6-bit face-rule mask of each voxel after ambiguity resolution.
        edge_group: (N, 12) group of each local edge, -1 where the edge has no crossing.
        num_groups: (N,) number of dual vertices of each voxel.
        vert_voxel: (V,) voxel index of each dual vertex.
        vert_group: (V,) group of each dual vertex within its voxel.
        voxel_vert_offset: (N,) id of each voxel's first dual vertex.
        quads: (Q, 4) dual vertex ids, by slot around the edge, oriented outward.
        quad_edge: (Q,) index into ``grid.edge_keys`` of each quad's grid edge.
        quad_voxels: (Q, 4) voxel of each quad corner (same order as ``quads``).
        num_open_edges: sign-change edges without all 4 cells present (no quad: a hole).
    """

    grid: SparseGrid
    occ: torch.Tensor
    case: torch.Tensor
    rule: torch.Tensor
    edge_group: torch.Tensor
    num_groups: torch.Tensor
    vert_voxel: torch.Tensor
    vert_group: torch.Tensor
    voxel_vert_offset: torch.Tensor
    quads: torch.Tensor
    quad_edge: torch.Tensor
    quad_voxels: torch.Tensor
    num_open_edges: int

    @property
    def num_verts(self) -> int:
        return self.vert_voxel.shape[0]

    @property
    def vert_keys(self) -> torch.Tensor:
        """(V,) correspondence key of each vertex: ``4 * voxel_point_key + group``."""
        return self.grid.voxel_keys[self.vert_voxel] * T.MAX_GROUPS + self.vert_group

    @property
    def quad_keys(self) -> torch.Tensor:
        """(Q,) grid-edge key of each quad."""
        return self.grid.edge_keys[self.quad_edge]


def validate_occupancy(grid: SparseGrid, occ: torch.Tensor) -> None:
    if not isinstance(occ, torch.Tensor) or occ.shape != (grid.num_corners,):
        shape = tuple(occ.shape) if isinstance(occ, torch.Tensor) else type(occ).__name__
        raise ValueError(f"occupancy must have shape ({grid.num_corners},) (one per grid corner), got {shape}")
    if occ.dtype != torch.bool:
        raise ValueError(f"occupancy must be a bool tensor, got dtype {occ.dtype}")
    if occ.device != grid.device:
        raise ValueError(f"occupancy is on {occ.device} but the grid is on {grid.device}")


def cube_cases(grid: SparseGrid, occ: torch.Tensor) -> torch.Tensor:
    """(N,) case id of each voxel from corner occupancy (C,) bool."""
    bits = occ[grid.voxel_corners].long()  # (N, 8)
    return (bits << torch.arange(8, device=occ.device)).sum(dim=1)


def resolve_ambiguity(grid: SparseGrid, case: torch.Tensor) -> torch.Tensor:
    """Choose the rule of every ambiguous grid face so that no face is tunnelled in both cells.

    Starts from rule A everywhere. While some face is tunnelled in both of its cells, it switches
    each such face that is the lowest-keyed of those in both its cells (so no cell sees two switches
    in one round). A switch splits the tunnel in both cells and can only split other cycles, never
    join them, so the number of tunnels falls every round and the loop ends.

    Returns (N,) 6-bit rule mask of each voxel.
    """
    dev = case.device
    n, nf = case.shape[0], grid.face_keys.shape[0]
    tunnels_t = _const(T.TUNNELS, dev)
    shifts = torch.arange(6, device=dev)
    rule_face = torch.zeros(nf, dtype=torch.long, device=dev)
    big = torch.iinfo(torch.long).max
    rule = torch.zeros(n, dtype=torch.long, device=dev)
    for _ in range(_MAX_ROUNDS):
        rule = (rule_face[grid.voxel_faces] << shifts).sum(dim=1)  # (N,)
        tun = ((tunnels_t[case, rule][:, None] >> shifts) & 1).bool()  # (N, 6)
        count = torch.zeros(nf, dtype=torch.long, device=dev)
        count.index_add_(0, grid.voxel_faces.reshape(-1), tun.reshape(-1).long())
        double = count == 2
        if not bool(double.any()):
            return rule
        cand = double[grid.voxel_faces]  # (N, 6)
        fkey = grid.face_keys[grid.voxel_faces]
        vmin = torch.where(cand, fkey, torch.full_like(fkey, big)).amin(dim=1)  # (N,)
        fv = grid.face_voxels  # both cells exist for a doubly tunnelled face
        sel = double & (grid.face_keys == vmin[fv[:, 0].clamp(min=0)]) & (grid.face_keys == vmin[fv[:, 1].clamp(min=0)])
        rule_face = rule_face ^ sel.long()
    raise RuntimeError("DMC ambiguity resolution did not converge; this is a bug, please report it")


def dmc_topology(grid: SparseGrid, occ: torch.Tensor) -> DMCTopology:
    """DMC connectivity of ``grid`` under corner occupancy ``occ`` (C,) bool (True = inside)."""
    validate_occupancy(grid, occ)
    dev = grid.device
    case = cube_cases(grid, occ)
    rule = resolve_ambiguity(grid, case)
    edge_group = _const(T.EDGE_GROUP, dev)[case, rule]  # (N, 12)
    num_groups = _const(T.NUM_GROUPS, dev)[case, rule]  # (N,)

    # vertices in voxel-key order, groups in order within a voxel
    ng_sorted = num_groups[grid.key_order]
    start_sorted = torch.cumsum(ng_sorted, 0) - ng_sorted
    voxel_vert_offset = torch.empty_like(num_groups)
    voxel_vert_offset[grid.key_order] = start_sorted
    vert_voxel = torch.repeat_interleave(grid.key_order, ng_sorted)
    vert_group = torch.arange(vert_voxel.shape[0], device=dev) - voxel_vert_offset[vert_voxel]

    ec = grid.edge_corners
    inside_low = occ[ec[:, 0]]
    crossing = inside_low != occ[ec[:, 1]]
    complete = (grid.edge_voxels >= 0).all(dim=1)
    quad_edge = torch.nonzero(crossing & complete).squeeze(1)
    num_open = int((crossing & ~complete).sum())

    axis = grid.edge_axis[quad_edge]
    cells = grid.edge_voxels[quad_edge]  # (Q, 4)
    local = _const(T.SLOT_LOCAL_EDGE, dev)[axis]  # (Q, 4)
    quads = voxel_vert_offset[cells] + edge_group[cells, local]
    # counter-clockwise slots give a normal along +axis in a right-handed (u, v, axis) frame;
    # the outward normal points along +axis when the low end is inside
    flip = (_const(T.AXIS_HANDEDNESS, dev)[axis] < 0) ^ ~inside_low[quad_edge]
    rev = _const([0, 3, 2, 1], dev)
    quads = torch.where(flip[:, None], quads[:, rev], quads)
    cells = torch.where(flip[:, None], cells[:, rev], cells)
    return DMCTopology(
        grid=grid,
        occ=occ,
        case=case,
        rule=rule,
        edge_group=edge_group,
        num_groups=num_groups,
        vert_voxel=vert_voxel,
        vert_group=vert_group,
        voxel_vert_offset=voxel_vert_offset,
        quads=quads,
        quad_edge=quad_edge,
        quad_voxels=cells,
        num_open_edges=num_open,
    )


def quad_split_from_gamma(topo: DMCTopology, gamma: torch.Tensor) -> torch.Tensor:
    """(Q,) True where a quad splits along its corner-0/corner-2 diagonal, from per-voxel split
    weights gamma (N,) > 0: the diagonal whose two cells have the larger weight product (FlexiCubes)."""
    g = gamma[topo.quad_voxels]  # (Q, 4)
    return g[:, 0] * g[:, 2] >= g[:, 1] * g[:, 3]


def quad_split_from_bits(topo: DMCTopology, split_bits: torch.Tensor) -> torch.Tensor:
    """(Q,) split choice from stored bits: split_bits (N, 3) bool, bit ``a`` of voxel ``p`` holds the
    choice for the quad of the edge along axis ``a`` starting at p's corner 0 (True = the diagonal
    through the cells of slots 0 and 2 in key-order slot numbering)."""
    grid = topo.grid
    axis = grid.edge_axis[topo.quad_edge]
    owner = grid.edge_voxels[topo.quad_edge, 0]  # slot-0 cell: corner 0 is the edge's start
    return split_bits[owner, axis].bool()


def split_bits_from_quads(topo: DMCTopology, split_02: torch.Tensor) -> torch.Tensor:
    """Inverse of ``quad_split_from_bits``: (N, 3) bool per-voxel bits from a (Q,) choice."""
    grid = topo.grid
    bits = torch.zeros((grid.num_voxels, 3), dtype=torch.bool, device=grid.device)
    axis = grid.edge_axis[topo.quad_edge]
    bits[grid.edge_voxels[topo.quad_edge, 0], axis] = split_02.bool()
    return bits


def triangulate(quads: torch.Tensor, split_02: torch.Tensor) -> torch.Tensor:
    """Two triangles per quad. quads: (Q, 4); split_02: (Q,) bool, True for the 0-2 diagonal
    (in the slot order of the unflipped quad, which orientation flips preserve). Returns (2Q, 3):
    triangles 2q and 2q+1 come from quad q."""
    d02 = quads[:, _const(T.QUAD_TRIS_02, quads.device)]  # (Q, 2, 3)
    d13 = quads[:, _const(T.QUAD_TRIS_13, quads.device)]
    return torch.where(split_02[:, None, None], d02, d13).reshape(-1, 3)


def triangulate_fan(quads: torch.Tensor, first_center: int) -> torch.Tensor:
    """Four triangles per quad around a centre vertex; centre of quad q has id first_center + q.
    Returns (4Q, 3): triangles 4q..4q+3 come from quad q."""
    q = quads.shape[0]
    c = torch.arange(first_center, first_center + q, device=quads.device)[:, None].expand(q, 4)
    nxt = quads[:, _const([1, 2, 3, 0], quads.device)]
    return torch.stack((quads, nxt, c), dim=-1).reshape(-1, 3)
