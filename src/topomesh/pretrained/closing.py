"""Closing the holes of a decoded mesh: the decoder prunes voxels by its own heads at inference, and
where it drops a cell of a sign-changing grid edge, DMC has no quad there (``num_open_edges``).

``close_decoded`` first gives every lattice corner an occupancy: the decoder's at the corners it
predicted, and for the others a vote of six rays along +-x, +-y and +-z: each ray votes for the side
of the first predicted corner it meets (a ray that meets none votes outside), and the corner is inside
with at least ``min_votes`` inside votes. A deep interior corner sees the band's inner layer in every
direction, a far outside corner sees the outer layer or nothing, and a corner in a hole of the band
sees the rim around it. Corners on the lattice boundary are outside: their outward edges can have no
cells. It then adds the missing cells of every crossing edge until none lacks a cell. A closed
occupancy on every cell of every crossing edge is what makes DMC watertight. Voxels whose case and
ambiguity rule are unchanged keep the decoder's vertices and quad splits; the added ones (and any whose
case or rule changed) get FlexiCubes' default placement (edge midpoints, equal weights), then a few
rounds of smoothing towards their neighbours (``relax_placed``), so that a patch spans the decoded
rim around it instead of sitting up to half a voxel off it. Tensors stay on the input's device.

The earlier rule (``rule="flood"``, the remesher's: outside if reachable from the lattice boundary
through corners not predicted inside) leaks through every hole of the band and wherever the decoder
marked the band's inner layer outside, and the cells it then adds line the solid with inner walls: on
the shared meshes at 128^3 its closed output had 1.55 times the ground truth's area on average (up to
2), most of the excess deep inside; the vote's has 1.03 (``scripts/bench/closing.py``).
"""

from __future__ import annotations

import torch
import warp as wp

from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc import DMCTopology, split_bits_from_quads
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.flexicubes import DMCMesh, flexicubes
from topomesh.geometry.grid import SparseGrid, point_keys
from topomesh.remesh import bitgrid
from topomesh.utils.warp_setup import init_warp

MAX_ROUNDS = 64
MIN_VOTES = 3  # of the 6 rays, ties inside (4 scored 0.006 F1 lower on the shared meshes at 128^3)
RELAX_ROUNDS = 4  # smoothing rounds for the vertices closing placed (more changed nothing on the shared meshes at 64^3)
RULES = ("vote", "flood")


class LatticeOccupancy:
    """Occupancy of every lattice corner from a decoded grid's corner occupancy (module docstring).

    Args:
        grid: the decoded grid (C corners).  occ: (C,) bool its corner occupancy.
        rule: how the corners the decoder did not predict are decided: "vote" (six rays) or "flood"
            (outside if reachable from the lattice boundary through corners not predicted inside: the
            earlier rule, kept as the baseline of ``scripts/bench/closing.py``).
        min_votes: "vote": of the six rays, how many must first meet an inside corner for inside.
    """

    def __init__(self, grid: SparseGrid, occ: torch.Tensor, rule: str = "vote", min_votes: int = MIN_VOTES):
        if rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
        _check_whole("min_votes", min_votes, 1, 6)
        res = self.res = grid.res
        self.rule, self.min_votes = rule, int(min_votes)
        self.keys = point_keys(grid.corners, res)  # ascending: corners are sorted by key
        self.occ = occ & ~_on_boundary(grid.corners, res)
        if rule == "flood":
            init_warp()
            self.layout = bitgrid.Layout(res)
            with _warp_stream(grid.device):
                blocked = self.layout.zeros(str(grid.device))
                bitgrid.set_points(self.layout, blocked, grid.corners[self.occ])
                self.reach, _ = bitgrid.flood_fill(self.layout, blocked)
            return
        # per axis: the corners sorted along the lattice lines parallel to it, with their occupancy
        self.lines = []
        for axis in range(3):
            k = _line_keys(grid.corners, res, axis)
            order = torch.argsort(k)
            self.lines.append((k[order], self.occ[order]))

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """(M,) bool occupancy of lattice points (M, 3) in [0, res]."""
        n = self.keys.numel()
        if n == 0:
            return torch.zeros(points.shape[0], dtype=torch.bool, device=points.device)
        k = point_keys(points, self.res)
        pos = torch.searchsorted(self.keys, k).clamp(max=n - 1)
        known = self.keys[pos] == k
        if self.rule == "flood":
            with _warp_stream(points.device):
                unknown = ~bitgrid.get_points(self.layout, self.reach, points)
        else:
            unknown = self._vote(points)
        return torch.where(known, self.occ[pos], unknown)

    def _vote(self, points: torch.Tensor) -> torch.Tensor:
        """(M,) the six-ray vote at lattice points (M, 3) (corners on the lattice boundary: outside)."""
        n, r = self.keys.numel(), self.res + 1
        votes = torch.zeros(points.shape[0], dtype=torch.long, device=points.device)
        for axis, (keys, occ) in enumerate(self.lines):
            q = _line_keys(points, self.res, axis)
            at = torch.searchsorted(keys, q)  # the first predicted corner after q on its line, if any
            for i, valid in ((at.clamp(max=n - 1), at < n), ((at - 1).clamp(min=0), at > 0)):  # forward, backward
                hit = valid & (keys[i] // r == q // r)
                votes += (hit & occ[i]).long()
        return (votes >= self.min_votes) & ~_on_boundary(points, self.res)


def _check_whole(name: str, value, lo: int, hi: int | None = None) -> None:
    """ValueError unless ``value`` is a whole number in [lo, hi] (no upper bound when ``hi`` is None)."""
    if isinstance(value, bool) or int(value) != value or value < lo or (hi is not None and value > hi):
        span = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name} must be a whole number {span}, got {value!r}")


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


def _on_boundary(points: torch.Tensor, res: int) -> torch.Tensor:
    """(M,) lattice points (M, 3) on the lattice boundary: their outward edges can have no cells."""
    return ((points == 0) | (points == res)).any(dim=1)


def _line_keys(points: torch.Tensor, res: int, axis: int) -> torch.Tensor:
    """(M,) keys that order lattice points (M, 3) along the lines parallel to ``axis``: the points of
    one line share ``key // (res + 1)`` and follow each other by their coordinate along ``axis``."""
    r = res + 1
    a, b = (axis + 1) % 3, (axis + 2) % 3
    return (points[:, a].long() * r + points[:, b].long()) * r + points[:, axis].long()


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


def relax_placed(table: torch.Tensor, topo: DMCTopology, fixed: torch.Tensor, rounds: int) -> torch.Tensor:
    """Smooth the dual vertices that closing placed, the decoder's staying where they are.

    FlexiCubes' default placement (edge midpoints) leaves the vertices of the added cells in a
    staircase about the grid's planes. Each round moves every vertex of a voxel not ``fixed`` to the
    mean of its neighbours along the quads' edges, kept inside its own cell (the record's rule), so a
    patch spans its rim of decoded vertices instead. Like any Laplacian smoothing it flattens a curved
    patch a little (about 0.04 voxel on a sphere of radius 5 voxels); Taubin's shrink-free variant
    scored 0.003 ANC lower on the shared meshes at 64^3.

    Args:
        table: (N, 4, 3) dual vertices per (voxel, group) of ``topo``'s grid.  topo: the closed topology.
        fixed: (N,) bool voxels whose vertices stay.  rounds: smoothing rounds (0: ``table`` as it is).
    Returns:
        (N, 4, 3) the table with the free vertices moved.
    """
    vv, vg = topo.vert_voxel, topo.vert_group
    free = ~fixed[vv]
    if rounds == 0 or not bool(free.any()) or topo.quads.shape[0] == 0:
        return table
    pos = table[vv, vg]
    q = topo.quads
    a, b = q.reshape(-1), q.roll(-1, dims=1).reshape(-1)  # each quad's 4 edges, both directions below
    src, dst = torch.cat((a, b)), torch.cat((b, a))
    deg = torch.zeros(pos.shape[0], dtype=pos.dtype, device=pos.device)
    deg.index_add_(0, src, torch.ones(src.shape[0], dtype=pos.dtype, device=pos.device))
    move = (free & (deg > 0))[:, None]
    lo = topo.grid.coords[vv].to(pos.dtype)
    for _ in range(rounds):
        mean = torch.zeros_like(pos).index_add_(0, src, pos[dst]) / deg.clamp(min=1)[:, None]
        pos = torch.where(move, torch.minimum(torch.maximum(mean, lo), lo + 1), pos)
    out = table.clone()
    out[vv[free], vg[free]] = pos[free]
    return out


def close_decoded(grid: SparseGrid, occ: torch.Tensor, mesh: DMCMesh, rule: str = "vote",
                  min_votes: int = MIN_VOTES, relax: int = RELAX_ROUNDS) -> tuple[DMCGrid, int]:
    """A watertight DMC record of a decoded shape (module docstring).

    Args:
        grid: the decoded sparse grid (N voxels, C corners).  occ: (C,) bool its corner occupancy.
        mesh: its inference mesh (2 triangles per quad) in grid units.
        rule, min_votes: see ``LatticeOccupancy``.
        relax: rounds of ``relax_placed`` for the vertices that closing placed (0: FlexiCubes' default
            placement as it is).
    Returns:
        (record, added): the closed ``DMCGrid`` in grid units (origin 0, voxel size 1) and the number
        of voxels added.
    """
    if mesh.split_02 is None:
        raise ValueError("close_decoded needs an inference mesh (2 triangles per quad)")
    _check_whole("relax", relax, 0)
    res = grid.res
    if grid.num_voxels == 0:  # nothing decoded: an empty record
        dev = grid.device
        return DMCGrid(res=res, coords=grid.coords, corner_occ=torch.zeros((0, 8), dtype=torch.bool, device=dev),
                       verts=torch.zeros((0, T.MAX_GROUPS, 3), device=dev),
                       split_bits=torch.zeros((0, 3), dtype=torch.bool, device=dev)), 0
    lattice = LatticeOccupancy(grid, occ, rule, min_votes)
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
    fixed = torch.zeros(g.num_voxels, dtype=torch.bool, device=g.device)
    fixed[keep_src] = True
    table = relax_placed(table, topo, fixed, int(relax))
    surface = topo.num_groups > 0
    return DMCGrid(res=res, coords=g.coords[surface], corner_occ=o[g.voxel_corners][surface], verts=table[surface],
                   split_bits=bits[surface]), added
