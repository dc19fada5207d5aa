"""Topo-Remesh (paper §3.3): any triangle mesh -> a watertight, sharp-edged DMC mesh.

Stages (each a pure function of its inputs; heavy ones are warp kernels on the caller's device):

1. prepare     check, weld duplicate vertices, drop degenerate faces, build edge/vertex -> face
               tables, mark the closed components (``clean``).
2. normalise   fit the mesh into ``[pad, res - pad]^3`` grid units (``normalize``; off the lattice
               by a fraction of a voxel for the true surface).
3. bvh         warp BVH of the mesh (``distance.build_field``).
4. voxelise    corners of every voxel a triangle overlaps, exact SAT (``voxelize``).
5. band        those corners dilated to every corner that can lie in the envelope; their list.
6. distance    D (``linf`` or ``l2``) at the band corners; corners with D < eps are *blocked*.
7. flood fill  corners reachable from the lattice boundary through non-blocked corners are
               outside; everything else is inside (the envelope, and whatever it encloses: internal
               parts and the insides of soups and open shells) (``bitgrid.flood_fill``).
8. true surface  (``surface="true"``, the default, and an input with a closed part) blocked corners
               outside the closed part, where it is thick and the gap is wide, move outside, regrown
               from the flood fill's outside (``solid``, ``true_surface``; its laps: ``solid``, the
               closed part's structures, then ``true_surface``, the classification and regrowth).
9. cells       surface voxels: the voxels around blocked corners whose corners disagree.
10. crossings  D = eps on each sign-changing edge by regula falsi, with normals; on the input's
               surface (ray hits) for edges from a corner inside it (``dual``).
11. qef        one vertex per DMC group, QEF-placed and clamped (true surface: slid) into its cell.
12. split      the diagonal of each quad whose midpoint fits the level set better (``dual``).

The result is a ``DMCGrid`` (coords, corner occupancy, vertex table, split bits and the world
transform back to the input's coordinates); ``result.dmc.to_mesh(world=True)`` gives the mesh.
The occupancy is closed by construction (only one outside region, grid boundary outside), and the
DMC core turns a closed occupancy into a watertight, edge-manifold, outward-oriented mesh with no
internal shells.

Memory: two or three bit-packed corner sets of ``(res + 1)^3`` bits (139 MB each at 1024; up to
five at a time in the true-surface stage) and per-band-corner arrays; no dense float grid. The peak
is about 1 KiB per band corner on the CPU (the band grows as surface area x res^2: fandisk has 2.6 M
corners at 512^3; a 100-triangle soup that fills its box, 83 M at 1024^3), so on the CPU ``remesh``
refuses, with ``RemeshMemoryError``, a band that would not fit in the free memory (``check_memory``).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import torch
import warp as wp
from tqdm import tqdm

from topomesh.geometry.dmc import dmc_topology, split_bits_from_quads
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.grid import SparseGrid, point_keys
from topomesh.remesh import bitgrid, dual, normalize, voxelize
from topomesh.remesh.clean import clean_mesh, submesh
from topomesh.remesh.distance import DISTANCES, KAPPA, build_field
from topomesh.remesh.solid import build_solid
from topomesh.remesh.true_surface import true_occupancy
from topomesh.utils.memory import available_memory
from topomesh.utils.warp_setup import init_warp

DEFAULT_SURFACE = "true"  # the envelope is kept wherever the input is open or thin (remesh.true_surface)
DEFAULT_EPS = 0.75  # voxels: > 0.5 so that no sheet slips between lattice corners; small for fidelity
MIN_RES, MAX_RES = 8, 2048
_CORNER_OFFSETS = ((0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0), (0, 0, 1), (1, 0, 1), (0, 1, 1), (1, 1, 1))


@dataclass(frozen=True)
class RemeshResult:
    """Output of ``remesh``.

    Attributes:
        dmc: the DMC record (grid units; ``origin`` / ``voxel_size`` map it to input coordinates).
        timings: seconds per stage, in order (see the module docstring), plus ``total``.
        stats: counts (band corners, blocked corners, surface voxels, flood-fill rounds, ...).
    """

    dmc: DMCGrid
    timings: dict[str, float]
    stats: dict[str, int] = field(default_factory=dict)


SURFACES = ("true", "envelope")


def surface_name(surface) -> str:
    """``surface`` as one of ``SURFACES``; YAML and Hydra read an unquoted ``true`` as the boolean, which
    means "true" here. ValueError for anything else."""
    if surface is True:
        return "true"
    if not isinstance(surface, str) or surface not in SURFACES:
        raise ValueError(f"surface must be one of {list(SURFACES)}, got {surface!r}")
    return surface


def check_params(res, distance: str, eps: float, crossing_iters: int = 4, surface: str = DEFAULT_SURFACE) -> None:
    surface_name(surface)
    if not isinstance(crossing_iters, int) or crossing_iters < 1:
        raise ValueError(f"crossing_iters must be an integer >= 1, got {crossing_iters!r}")
    if not isinstance(res, int) or isinstance(res, bool) or not MIN_RES <= res <= MAX_RES:
        raise ValueError(f"res must be an integer in [{MIN_RES}, {MAX_RES}], got {res!r}")
    if distance not in DISTANCES:
        raise ValueError(f"distance must be one of {sorted(DISTANCES)}, got {distance!r}")
    if not isinstance(eps, (int, float)) or not 0.5 < float(eps) <= 8.0:
        raise ValueError(f"eps must be in (0.5, 8] voxels (at 0.5 or less thin sheets can slip between grid "
                         f"corners), got {eps!r}")


class _Clock:
    def __init__(self, device: str, verbose: bool):
        self.device, self.verbose = device, verbose
        self.times: dict[str, float] = {}
        self.t = time.perf_counter()

    def lap(self, name: str) -> None:
        wp.synchronize_device(self.device)
        if torch.device(self.device).type == "cuda":
            torch.cuda.synchronize(self.device)
        now = time.perf_counter()
        self.times[name] = now - self.t
        self.t = now
        if self.verbose:
            tqdm.write(f"[remesh] {name:<11s} {self.times[name]:8.3f} s")


def _surface_voxels(blocked_pts: torch.Tensor, reach, layout: bitgrid.Layout, res: int):
    """Voxels around blocked corners whose 8 corners are not all equal: (N, 3) coords, (N, 8) occ."""
    off = torch.tensor(_CORNER_OFFSETS, dtype=torch.long, device=blocked_pts.device)
    coords = bitgrid.cells_around(layout, blocked_pts)
    occ = ~bitgrid.get_points(layout, reach, coords[:, None, :] + off[None])  # (N, 8) True = inside
    surf = occ.any(dim=1) & ~occ.all(dim=1)
    return coords[surf], occ[surf]


# Peak host memory per band corner on the CPU, the largest measured (soup.stl at 256 and 512³,
# fandisk.obj at 512³: 0.55-1.0 KiB with the process's own half GB). The band is known before the heavy
# stages, so a job that cannot fit stops with a clear error instead of being killed by the kernel.
PEAK_BYTES_PER_BAND_CORNER = 1024
MEMORY_CHECK_ENV = "TOPOMESH_REMESH_MEMORY_CHECK"  # "0" skips the check


class RemeshMemoryError(MemoryError):
    """The remesh would need more host memory than is available (checked before the heavy stages)."""


def check_memory(num_corners: int, res: int, device, available: int | None = None) -> None:
    """RemeshMemoryError if ``num_corners`` band corners need more than ``available`` bytes (default:
    ``utils.memory.available_memory()``). CPU only: on CUDA torch raises its own out-of-memory error."""
    if torch.device(device).type != "cpu" or os.environ.get(MEMORY_CHECK_ENV, "1") == "0":
        return
    avail = available_memory() if available is None else available
    need = num_corners * PEAK_BYTES_PER_BAND_CORNER
    if avail is not None and need > avail:
        raise RemeshMemoryError(
            f"remeshing at res {res} needs about {need / 2**30:.1f} GiB of memory ({num_corners:,} band corners), "
            f"but {avail / 2**30:.1f} GiB is available: use a lower res, a CUDA device or a larger machine "
            f"({MEMORY_CHECK_ENV}=0 skips this check)")


def remesh(verts, faces, res: int = 256, distance: str = "linf", eps: float = DEFAULT_EPS,
           device: str | torch.device = "cpu", verbose: bool = False, crossing_iters: int = 4,
           surface: str = DEFAULT_SURFACE) -> RemeshResult:
    """Remesh an arbitrary triangle mesh into a watertight DMC mesh (see the module docstring).

    Args:
        verts: (V, 3) float, numpy or torch.  faces: (F, 3) int, numpy or torch.
        res: grid resolution (voxels per side of the cube that holds the padded bounding box).
        distance: ``"linf"`` (sharp, paper eq. 4) or ``"l2"`` (rounded; the ablation).
        eps: envelope half-thickness in voxels (the surface is dilated by this much).
        device: where everything runs ("cpu", "cuda", "cuda:1", ...).
        verbose: print each stage's time.
        crossing_iters: regula falsi steps per crossing edge.
        surface: ``"true"``: where the input is closed (``remesh.solid``), the output lies on the
            input's surface (``remesh.true_surface``); open parts and parts thinner than about a voxel
            keep the envelope. ``"envelope"``: the whole output is the boundary of the eps-envelope.
    Raises:
        MeshInputError (a ValueError) for unusable input; ValueError for bad parameters;
        RemeshMemoryError (a MemoryError) on the CPU when the band would not fit in the free memory.
    """
    check_params(res, distance, eps, crossing_iters, surface)
    surface = surface_name(surface)
    tdev = torch.device(device)
    if tdev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} requested but CUDA is not available")
    if tdev.type not in ("cpu", "cuda"):
        raise ValueError(f"device must be cpu or cuda[:N], got {device!r}")
    init_warp()  # idempotent; warp needs it before the first device call
    if tdev.type == "cuda":
        # warp launches on torch's current stream, so torch and warp stages stay ordered
        with wp.ScopedStream(wp.stream_from_torch(tdev)):
            return _remesh(verts, faces, res, distance, float(eps), str(tdev), verbose, crossing_iters, surface)
    return _remesh(verts, faces, res, distance, float(eps), str(tdev), verbose, crossing_iters, surface)


def _remesh(verts, faces, res: int, distance: str, eps: float, dev: str, verbose: bool,
            crossing_iters: int, surface: str) -> RemeshResult:
    clock = _Clock(dev, verbose)
    mesh = clean_mesh(verts, faces, dev)
    clock.lap("prepare")

    reach = KAPPA * eps if distance == "linf" else eps
    # the true surface is placed off the lattice (faces on lattice planes put corners on the surface);
    # inputs with nothing closed get the envelope, in the envelope's frame
    true_surface = surface == "true" and bool(mesh.closed.any())
    frame = normalize.fit_frame(mesh.verts, res, normalize.padding_voxels(reach), offset=true_surface)
    gverts = frame.to_grid(mesh.verts)
    clock.lap("normalise")
    dfield = build_field(mesh, gverts, distance, eps)
    clock.lap("bvh")

    layout = bitgrid.Layout(res)
    surf_words, items = voxelize.voxelize_surface(gverts, mesh.faces, res)
    clock.lap("voxelise")
    # a corner with D < eps is closer than `reach` to a point of an overlapped voxel
    band_words = bitgrid.dilate(layout, surf_words, int(math.ceil(reach)) - 1)
    del surf_words
    band = bitgrid.points_of(layout, band_words)  # (M, 3), in point-key order
    del band_words
    clock.lap("band")
    check_memory(int(band.shape[0]), res, dev)

    band_d = dfield.at_corners(band)
    is_blocked = band_d < eps
    blocked = layout.zeros(dev)
    bitgrid.set_points(layout, blocked, band, is_blocked)
    clock.lap("distance")
    reach_words, rounds = bitgrid.flood_fill(layout, blocked)
    del blocked
    clock.lap("flood_fill")

    solid = build_solid(mesh, gverts) if true_surface else None
    open_field = None
    if solid is not None and not bool(mesh.closed.all()):
        open_mesh = submesh(mesh, ~mesh.closed)
        open_field = build_field(open_mesh, frame.to_grid(open_mesh.verts), distance, eps)
    clock.lap("solid")
    true_stats: dict[str, int] = {}
    inside_words = None
    if solid is not None:
        occ_true = true_occupancy(layout, band[is_blocked], reach_words, solid, open_field, eps)
        reach_words, inside_words, true_stats = occ_true.reach, occ_true.inside, occ_true.stats
    clock.lap("true_surface")

    coords, corner_occ = _surface_voxels(band[is_blocked], reach_words, layout, res)
    del reach_words
    grid = SparseGrid.from_coords(coords, res, validate=False)
    occ = torch.zeros(grid.num_corners, dtype=torch.bool, device=grid.device)
    occ[grid.voxel_corners.reshape(-1)] = corner_occ.reshape(-1)
    topo = dmc_topology(grid, occ)
    if topo.num_open_edges:
        raise RuntimeError(f"{topo.num_open_edges} crossing edges lack a cell; this is a bug, please report it")
    clock.lap("cells")

    band_keys = point_keys(band, res)
    far = float(dfield.surface.max_dist / (KAPPA if distance == "linf" else 1.0))

    def corner_dist(c: torch.Tensor) -> torch.Tensor:
        k = point_keys(c, res)
        pos = torch.searchsorted(band_keys, k).clamp(max=band_keys.numel() - 1)
        return torch.where(band_keys[pos] == k, band_d[pos], torch.full_like(band_d[pos], far))

    input_inside = None if inside_words is None else (lambda c: bitgrid.get_points(layout, inside_words, c))
    edge_idx, pts, nrm, level = dual.edge_crossings(topo, dfield, corner_dist, crossing_iters, solid, input_inside)
    clock.lap("crossings")
    weight = None if solid is None else dual.crossing_weights(level, eps)
    vverts = dual.qef_vertices(topo, edge_idx, pts, nrm, slide=solid is not None, weight=weight)
    clock.lap("qef")
    vert_level = None if solid is None else dual.vertex_levels(topo, edge_idx, level)
    split = dual.choose_splits(topo, vverts, dfield, vert_level)
    clock.lap("split")

    dmc = DMCGrid(res=res, coords=coords, corner_occ=corner_occ, verts=dual.vertex_table(topo, vverts),
                  split_bits=split_bits_from_quads(topo, split), origin=frame.origin, voxel_size=frame.voxel_size)
    times = dict(clock.times)
    times["total"] = sum(times.values())
    stats = {"faces_in": int(mesh.faces.shape[0]), "faces_dropped": mesh.num_dropped, "sat_items": items,
             "band_corners": int(band.shape[0]), "blocked_corners": int(is_blocked.sum()),
             "flood_rounds": rounds, "surface_voxels": int(coords.shape[0]), "dual_verts": topo.num_verts,
             "quads": int(topo.quads.shape[0]), **true_stats}
    if solid is not None:
        stats.update(solid_faces=solid.num_faces, crossings_on_input=int((level == 0).sum()),
                     crossings_envelope=int((level == eps).sum()),
                     crossings_midpoint=int(((level > 0) & (level < eps)).sum()))
    return RemeshResult(dmc=dmc, timings=times, stats=stats)


@dataclass(frozen=True)
class Remesher:
    """Configured remesher (the ``_target_`` of ``conf/remesher/*.yaml``); calls ``remesh``."""

    res: int = 256
    distance: str = "linf"
    eps: float = DEFAULT_EPS
    device: str = "cpu"
    crossing_iters: int = 4
    surface: str = DEFAULT_SURFACE

    def __post_init__(self):
        check_params(self.res, self.distance, self.eps, self.crossing_iters, self.surface)
        object.__setattr__(self, "surface", surface_name(self.surface))  # frozen: normalise a YAML boolean

    def __call__(self, verts, faces, verbose: bool = False) -> RemeshResult:
        return remesh(verts, faces, res=self.res, distance=self.distance, eps=self.eps, device=self.device,
                      verbose=verbose, crossing_iters=self.crossing_iters, surface=self.surface)
