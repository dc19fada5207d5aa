"""Closing the holes of a decoded mesh: the decoder prunes voxels by its own heads at inference, and
where it drops a cell of a sign-changing grid edge, DMC has no quad there (``num_open_edges``).

``close_decoded`` first gives every lattice corner an occupancy: the decoder's at the corners it
predicted, and for the others the remesher's rule: outside if reachable from the lattice boundary
through corners that are not inside (``remesh.bitgrid.flood_fill``), else inside (the interior that
the decoder's band of voxels encloses). Here "inside" is the predicted inside corners and the corners
nearer to one of them than to any predicted outside corner (in 6-connected steps, at most ``radius``
of them; a tie counts as outside, so a patched hole does not bulge). Without that margin the flood
leaks through every hole of the band into the solid's interior, and the cells added there become a
second, inner wall: on a 128^3 plate 8 voxels thick it doubled the area, and the inner wall showed
through the outer one. Inside corners on the lattice boundary are set outside first: their outward
edges can have no cells. It then adds the missing cells of every crossing edge until none lacks a
cell. A closed occupancy on every cell of every crossing edge is what makes DMC watertight. Voxels
whose case and ambiguity rule are unchanged keep the decoder's vertices and quad splits; the added
ones (and any whose case or rule changed) get FlexiCubes' default placement (edge midpoints, equal
weights). Tensors stay on the input's device.
"""

from __future__ import annotations

import torch
import warp as wp

from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc import split_bits_from_quads
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.flexicubes import DMCMesh, flexicubes
from topomesh.geometry.grid import SparseGrid, point_keys
from topomesh.remesh import bitgrid
from topomesh.utils.warp_setup import init_warp

MAX_ROUNDS = 64
RADIUS = 16  # lattice steps: holes up to about twice as wide close without a leak (2 left some at 128^3)


class LatticeOccupancy:
    """Occupancy of every lattice corner from a decoded grid's corner occupancy (module docstring)."""

    def __init__(self, grid: SparseGrid, occ: torch.Tensor, radius: int = RADIUS):
        if isinstance(radius, bool) or int(radius) != radius or radius < 0:
            raise ValueError(f"radius must be a whole number of lattice steps >= 0, got {radius!r}")
        res = self.res = grid.res
        self.keys = point_keys(grid.corners, res)  # ascending: corners are sorted by key
        boundary = ((grid.corners == 0) | (grid.corners == res)).any(dim=1)
        self.occ = occ & ~boundary
        init_warp()
        layout = self.layout = bitgrid.Layout(res)
        dev = str(grid.device)
        with _warp_stream(grid.device):
            inside, outside = layout.zeros(dev), layout.zeros(dev)
            bitgrid.set_points(layout, inside, grid.corners[self.occ])
            bitgrid.set_points(layout, outside, grid.corners[~self.occ])
            blocked = inside
            for _ in range(radius):  # one step: corners the inside reaches now and the outside does not
                inside, outside = bitgrid.dilate6(layout, inside), bitgrid.dilate6(layout, outside)
                blocked = bitgrid.union(layout, blocked, bitgrid.minus(layout, inside, outside))
            bitgrid.clear_boundary(layout, blocked)
            self.reach, _ = bitgrid.flood_fill(layout, blocked)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(M,) bool occupancy of lattice points (M, 3) in [0, res]."""
        k = point_keys(points, self.res)
        pos = torch.searchsorted(self.keys, k).clamp(max=self.keys.numel() - 1)
        known = self.keys[pos] == k
        with _warp_stream(points.device):
            enclosed = ~bitgrid.get_points(self.layout, self.reach, points)
        return torch.where(known, self.occ[pos], enclosed)


class _warp_stream:
    """Warp launches on torch's current CUDA stream (as the remesher does); nothing on the CPU."""

    def __init__(self, device: torch.device):
        self.scope = wp.ScopedStream(wp.stream_from_torch(device)) if device.type == "cuda" else None

    def __enter__(self):
        if self.scope is not None:
            self.scope.__enter__()

    def __exit__(self, *exc):
        if self.scope is not None:
            self.scope.__exit__(*exc)


def _edge_cells(low: torch.Tensor, axis: torch.Tensor) -> torch.Tensor:
    """(4K, 3) the 4 cells around each edge from corner ``low`` (K, 3) along ``axis`` (K,)."""
    eye = torch.eye(3, dtype=torch.long, device=low.device)
    u, v = eye[(axis + 1) % 3], eye[(axis + 2) % 3]  # (K, 3) the two other axes
    off = torch.as_tensor(T.EDGE_SLOT_OFFSETS, device=low.device)  # (4, 2)
    cells = low[:, None] - off[None, :, :1] * u[:, None] - off[None, :, 1:] * v[:, None]  # (K, 4, 3)
    return cells.reshape(-1, 3)


def _vertex_table(mesh: DMCMesh) -> torch.Tensor:
    """(N, 4, 3) the mesh's dual vertices per (voxel, group) of its grid."""
    topo = mesh.topology
    table = torch.zeros((topo.grid.num_voxels, T.MAX_GROUPS, 3), dtype=mesh.verts.dtype, device=mesh.verts.device)
    table[topo.vert_voxel, topo.vert_group] = mesh.verts[: topo.num_verts]
    return table


def close_decoded(grid: SparseGrid, occ: torch.Tensor, mesh: DMCMesh, radius: int = RADIUS) -> tuple[DMCGrid, int]:
    """A watertight DMC record of a decoded shape (module docstring).

    Args:
        grid: the decoded sparse grid (N voxels, C corners).  occ: (C,) bool its corner occupancy.
        mesh: its inference mesh (2 triangles per quad) in grid units.
        radius: how far (lattice steps) a corner the decoder did not predict takes the side of its
            nearest predicted corner before the flood fill decides; 0: the flood fill alone.
    Returns:
        (record, added): the closed ``DMCGrid`` in grid units (origin 0, voxel size 1) and the number
        of voxels added.
    """
    if mesh.split_02 is None:
        raise ValueError("close_decoded needs an inference mesh (2 triangles per quad)")
    res = grid.res
    if grid.num_voxels == 0:  # nothing decoded: an empty record
        dev = grid.device
        return DMCGrid(res=res, coords=grid.coords, corner_occ=torch.zeros((0, 8), dtype=torch.bool, device=dev),
                       verts=torch.zeros((0, T.MAX_GROUPS, 3), device=dev),
                       split_bits=torch.zeros((0, 3), dtype=torch.bool, device=dev)), 0
    lattice = LatticeOccupancy(grid, occ, radius)
    coords = grid.coords
    for _ in range(MAX_ROUNDS):
        g = SparseGrid.from_coords(coords, res, validate=False)
        o = lattice(g.corners)
        ec = g.edge_corners
        open_edge = (o[ec[:, 0]] != o[ec[:, 1]]) & (g.edge_voxels < 0).any(dim=1)
        if not bool(open_edge.any()):
            break
        cells = _edge_cells(g.corners[ec[open_edge, 0]], g.edge_axis[open_edge])
        cells = cells[((cells >= 0) & (cells < res)).all(dim=1)]
        new = cells[g.lookup(cells) < 0]
        coords = torch.cat((coords, torch.unique(new, dim=0)))
    else:
        raise RuntimeError(f"closing did not converge in {MAX_ROUNDS} rounds; this is a bug, please report it")
    added = coords.shape[0] - grid.num_voxels
    default = flexicubes(g, occ=o, u=torch.ones(g.num_corners, dtype=mesh.verts.dtype, device=g.device))
    topo = default.topology
    table = _vertex_table(default)
    bits = split_bits_from_quads(topo, default.split_02)
    # the decoder's vertices and splits where a voxel's groups are the same as in the decoded topology
    src = mesh.topology
    first = torch.arange(grid.num_voxels, device=g.device)  # the decoded voxels lead ``coords``
    same = (topo.case[first] == src.case) & (topo.rule[first] == src.rule) & (topo.num_groups[first] == src.num_groups)
    keep_src = first[same]
    table[keep_src] = _vertex_table(mesh)[same]
    bits[keep_src] = split_bits_from_quads(src, mesh.split_02)[same]
    surface = topo.num_groups > 0
    return DMCGrid(res=res, coords=g.coords[surface], corner_occ=o[g.voxel_corners][surface], verts=table[surface],
                   split_bits=bits[surface]), added
