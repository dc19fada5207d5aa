"""Closing a decoded mesh's holes: a closed input comes back unchanged, a grid with cells removed
comes back watertight and keeps the vertices of every voxel whose case did not change."""

from __future__ import annotations

import pytest
import torch

from tests.helpers import assert_valid_mesh
from topomesh.geometry import SparseGrid, flexicubes, shapes
from topomesh.pretrained.closing import RELAX_ROUNDS, RULES, close_decoded

RES = 16


def _decoded(sdf, device, drop: float = 0.0, seed: int = 0):
    """A band grid of ``sdf`` at RES with a fraction ``drop`` of its voxels removed (the decoder's
    pruning mistakes), its corner occupancy and inference mesh."""
    coords = shapes.band_coords(sdf, RES).to(device)
    if drop:
        g = torch.Generator().manual_seed(seed)
        coords = coords[(torch.rand(coords.shape[0], generator=g) >= drop).to(device)]
    grid = SparseGrid.from_coords(coords, RES)
    s = shapes.sample_corners(grid, sdf)
    occ = s < 0
    return grid, occ, flexicubes(grid, occ=occ, u=s.abs())


def _rows(verts: torch.Tensor) -> set[tuple[float, ...]]:
    return {tuple(round(float(x), 5) for x in v) for v in verts.cpu()}


def test_a_closed_mesh_comes_back_unchanged(device):
    grid, occ, mesh = _decoded(shapes.torus, device)
    assert mesh.topology.num_open_edges == 0
    record, added = close_decoded(grid, occ, mesh)
    assert added == 0
    closed = record.to_mesh()
    assert closed.faces.shape == mesh.faces.shape
    assert _rows(closed.verts) == _rows(mesh.verts)
    assert {tuple(sorted(_rows(closed.verts[f]))) for f in closed.faces} == \
        {tuple(sorted(_rows(mesh.verts[f]))) for f in mesh.faces}  # the same triangles


@pytest.mark.parametrize("rule", RULES)
def test_removed_cells_are_closed_watertight_keeping_the_decoded_vertices(device, rule):
    for sdf, seed in ((shapes.torus, 0), (shapes.box, 1), (shapes.two_spheres, 2)):
        grid, occ, mesh = _decoded(sdf, device, drop=0.15, seed=seed)
        assert mesh.topology.num_open_edges > 0  # holes
        record, added = close_decoded(grid, occ, mesh, rule=rule)
        assert added > 0 and record.device.type == device.type
        closed = record.to_mesh()
        assert_valid_mesh(closed.verts, closed.faces, watertight=True)
        # every decoded vertex stays where the decoder put it (here no voxel's case or rule changes)
        assert _rows(mesh.verts[torch.unique(mesh.faces)]) <= _rows(closed.verts)
        # the removed cells had all their corners predicted: closing puts back the surface cells among
        # them, so the mesh has the triangles of the grid before the removal
        assert closed.faces.shape == _decoded(sdf, device)[2].faces.shape


def test_relaxing_the_placed_vertices_brings_a_patch_onto_a_face(device):
    """A flat face 0.16 voxel above a lattice plane with a patch of its cells gone: FlexiCubes' default
    placement puts the vertices closing adds at the crossing edges' midpoints, 0.34 voxel off the face;
    relaxing them towards their neighbours brings them onto it, keeps every vertex in its own cell and
    the decoder's vertices where they were, and leaves the mesh watertight."""
    res = 24

    def sdf(p):
        return shapes.box(p, half=(0.7, 0.7, 0.43))  # the top face at z = 17.16 voxels

    full = shapes.band_coords(sdf, res).to(device)
    top = full[:, 2] >= 16
    hole = top & ((full[:, :2] - res / 2).abs() < 2).all(dim=1)
    grid = SparseGrid.from_coords(full[~hole], res)
    s = shapes.sample_corners(grid, sdf)
    mesh = flexicubes(grid, occ=s < 0, u=s.abs())
    assert mesh.topology.num_open_edges > 0
    decoded = _rows(mesh.verts[torch.unique(mesh.faces)])
    off = {}
    for relax in (0, RELAX_ROUNDS):
        record = close_decoded(grid, s < 0, mesh, relax=relax)[0]
        closed = record.to_mesh()
        assert_valid_mesh(closed.verts, closed.faces, watertight=True)
        assert decoded <= _rows(closed.verts)
        used = torch.arange(4, device=device)[None, :] < record.topology().num_groups[:, None]  # (N, 4)
        lo = record.coords[:, None, :].expand(-1, 4, -1)[used].to(record.verts.dtype)
        v = record.verts[used]
        assert bool(((v >= lo - 1e-6) & (v <= lo + 1 + 1e-6)).all())  # inside its own cell
        placed = torch.tensor([r not in decoded for r in (tuple(round(float(x), 5) for x in q) for q in v.cpu())],
                              device=device)
        off[relax] = float(sdf(shapes.grid_to_world(v[placed], res)).abs().mean() * res / 2)  # voxels
    assert off[0] > 0.3 and off[RELAX_ROUNDS] < 0.5 * off[0], off
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="relax"):
            close_decoded(grid, s < 0, mesh, relax=bad)


def _area_volume(verts: torch.Tensor, faces: torch.Tensor) -> tuple[float, float]:
    a, b, c = (verts[faces[:, i]].double() for i in range(3))
    area = 0.5 * torch.linalg.cross(b - a, c - a).norm(dim=1).sum()
    return float(area), float((a * torch.linalg.cross(b, c)).sum() / 6.0)


def test_a_hole_in_a_thin_band_is_patched_without_flooding_the_interior(device):
    """The decoder's band is one voxel thick over a solid 10 voxels thick, and a patch of it is gone.
    A flood fill from the lattice boundary enters the solid through the hole and lines the whole band
    with an inner wall (1.7 times the area, a hollow shell); the ray vote patches just the hole."""
    res = 24

    def sdf(p):
        return shapes.box(p, half=(0.7, 0.7, 0.45))

    full = shapes.band_coords(sdf, res, width=0.0).to(device)
    hole = (full[:, 2] >= full[:, 2].max() - 1) & ((full[:, :2] - res / 2).abs() < 4).all(dim=1)
    want = None
    for coords in (full, full[~hole]):
        grid = SparseGrid.from_coords(coords, res)
        s = shapes.sample_corners(grid, sdf)
        mesh = flexicubes(grid, occ=s < 0, u=s.abs())
        closed = close_decoded(grid, s < 0, mesh)[0].to_mesh()
        assert_valid_mesh(closed.verts, closed.faces, watertight=True)
        if want is None:
            want = _area_volume(closed.verts, closed.faces)
            continue
        assert mesh.topology.num_open_edges > 0
        area, volume = _area_volume(closed.verts, closed.faces)
        assert abs(area / want[0] - 1) < 0.01 and abs(volume / want[1] - 1) < 0.01
        flooded = close_decoded(grid, s < 0, mesh, rule="flood")[0].to_mesh()
        assert_valid_mesh(flooded.verts, flooded.faces, watertight=True)
        area, volume = _area_volume(flooded.verts, flooded.faces)
        assert area > 1.5 * want[0] and volume < 0.5 * want[1]  # the hollow shell of the earlier rule
    for bad in (0, 7, 2.5, True):
        with pytest.raises(ValueError, match="min_votes"):
            close_decoded(grid, s < 0, mesh, min_votes=bad)
    with pytest.raises(ValueError, match="rule"):
        close_decoded(grid, s < 0, mesh, rule="nearest")


def test_nothing_decoded_gives_an_empty_record(device):
    grid = SparseGrid.from_coords(torch.zeros((0, 3), dtype=torch.long, device=device), RES)
    occ = torch.zeros(0, dtype=torch.bool, device=device)
    mesh = flexicubes(grid, occ=occ, u=torch.zeros(0, device=device))
    record, added = close_decoded(grid, occ, mesh)
    assert added == 0 and record.num_voxels == 0 and record.to_mesh().faces.shape[0] == 0
