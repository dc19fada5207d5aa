"""DMC records to test the codec on: FlexiCubes surfaces of analytic shapes, and random occupancy
(every corner case, up to 4 dual vertices a voxel, random split bits)."""

from __future__ import annotations

import numpy as np
import torch

from topomesh.geometry import shapes
from topomesh.geometry.dmc import dmc_topology
from topomesh.geometry.dmc_grid import DMCGrid, dmc_grid_from_mesh
from topomesh.geometry.flexicubes import flexicubes
from topomesh.geometry.grid import SparseGrid


def shape_grid(name: str, res: int = 24, origin=(-1.0, -1.0, -1.0)) -> DMCGrid:
    g = SparseGrid.dense(res)
    mesh = flexicubes(g, shapes.sample_corners(g, shapes.SHAPES[name]))
    return dmc_grid_from_mesh(mesh, origin=origin, voxel_size=2.0 / res)


def random_grid(seed: int, res: int = 6, all_split_bits: bool = False) -> DMCGrid:
    """Random corner occupancy on a dense grid, vertices uniform inside their cells."""
    gen = torch.Generator().manual_seed(seed)
    g = SparseGrid.dense(res)
    occ = torch.rand(g.num_corners, generator=gen) < 0.5
    topo = dmc_topology(g, occ)
    keep = topo.num_groups > 0
    n = int(keep.sum())
    verts = torch.zeros((g.num_voxels, 4, 3))
    used = torch.arange(4)[None, :] < topo.num_groups[:, None]
    cell = g.coords[:, None, :].float() + torch.rand((g.num_voxels, 4, 3), generator=gen)
    verts[used] = cell[used]
    split = torch.rand((g.num_voxels, 3), generator=gen) < 0.5
    if not all_split_bits:
        occ8 = occ[g.voxel_corners]
        split &= occ8[:, [1, 2, 4]] != occ8[:, [0]]
    grid = DMCGrid(res, g.coords[keep], occ[g.voxel_corners][keep], verts[keep], split[keep], (0.5, -2.0, 3.0), 0.25)
    assert grid.num_voxels == n
    return grid


def used_rows(grid: DMCGrid) -> torch.Tensor:
    """(N, 4) bool: the rows that hold a dual vertex."""
    ng = grid.topology().num_groups
    return torch.arange(4)[None, :] < ng[:, None]


def offsets_out_of_cell(grid: DMCGrid, fraction: float = 0.1, seed: int = 0) -> DMCGrid:
    """Move some used vertices outside their cells (as FlexiCubes with deformation can)."""
    rng = np.random.default_rng(seed)
    verts = grid.verts.clone()
    rows = used_rows(grid)
    pick = torch.from_numpy(rng.random(rows.shape) < fraction) & rows
    verts[pick] += torch.tensor([1.3, -0.2, 0.05])
    return DMCGrid(grid.res, grid.coords, grid.corner_occ, verts, grid.split_bits, grid.origin, grid.voxel_size)


def shuffled(grid: DMCGrid, seed: int = 0) -> DMCGrid:
    """The same voxels in a random order."""
    perm = torch.randperm(grid.num_voxels, generator=torch.Generator().manual_seed(seed))
    return DMCGrid(grid.res, grid.coords[perm], grid.corner_occ[perm], grid.verts[perm], grid.split_bits[perm],
                   grid.origin, grid.voxel_size)


def disagreeing_corners(grid: DMCGrid) -> DMCGrid:
    """Five voxels whose corner 7 disagrees with their neighbours' (stored with FLAG_RAW_OCCUPANCY)."""
    occ = grid.corner_occ.clone()
    occ[:5, 7] = ~occ[:5, 7]
    return DMCGrid(grid.res, grid.coords, occ, grid.verts, grid.split_bits, grid.origin, grid.voxel_size)


def one_voxel() -> DMCGrid:
    g = random_grid(2, res=3)
    return DMCGrid(g.res, g.coords[:1], g.corner_occ[:1], g.verts[:1], g.split_bits[:1], g.origin, g.voxel_size)


# grids that take every path of the engines: voxel order, resolutions, split bits, exceptions, flags
GRIDS = {
    "torus": lambda: shape_grid("torus"),
    "two_spheres_shuffled": lambda: shuffled(shape_grid("two_spheres", res=20)),
    "box_res_not_power_of_two": lambda: shape_grid("box", res=13),
    "random": lambda: random_grid(0),
    "random_all_split_bits": lambda: shuffled(random_grid(1, res=7, all_split_bits=True), 1),
    "outside_cell": lambda: offsets_out_of_cell(shape_grid("torus", res=16)),
    "disagreeing_corners": lambda: disagreeing_corners(shape_grid("torus", res=12)),
    "one_voxel": one_voxel,
}
