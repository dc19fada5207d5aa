"""Ground-truth targets seen from a predicted sparse grid: key matching between grids, GT corner
occupancy at predicted corners and the GT voxel set at every decoder level.

Grids at the same resolution agree on lattice keys (``geometry.grid.point_keys``), so a predicted
corner or voxel is found in the GT by ``searchsorted`` on the GT's sorted keys.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from topomesh.geometry.dmc_grid import DMCGrid, corner_occupancy
from topomesh.geometry.grid import SparseGrid, keys_to_points, point_keys


def match_keys(query: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """(M,) index into ``ref`` (K,) of each key of ``query`` (M,), -1 where absent. ``ref`` must be
    unique (it need not be sorted)."""
    if ref.numel() == 0 or query.numel() == 0:
        return torch.full(query.shape, -1, dtype=torch.long, device=query.device)
    sref, order = torch.sort(ref)
    pos = torch.searchsorted(sref, query).clamp(max=sref.numel() - 1)
    found = sref[pos] == query
    return torch.where(found, order[pos], torch.full_like(pos, -1))


def _check_res(gt: DMCGrid, res: int, what: str) -> None:
    if gt.res != res:
        raise ValueError(f"{what}: the GT grid has res {gt.res} but the prediction has res {res}")


def gt_corner_occupancy(grid: SparseGrid, gt: DMCGrid) -> tuple[torch.Tensor, torch.Tensor]:
    """GT occupancy at the corners of ``grid``.

    Returns:
        occ: (C,) bool, False (outside) where the corner is not a corner of a GT voxel.
        known: (C,) bool, True where the corner is a GT corner.
    """
    _check_res(gt, grid.res, "gt_corner_occupancy")
    ggrid = gt.to(grid.device).sparse_grid()
    gocc = corner_occupancy(ggrid, gt.corner_occ.to(grid.device))
    idx = match_keys(point_keys(grid.corners, grid.res), point_keys(ggrid.corners, ggrid.res))
    known = idx >= 0
    occ = torch.where(known, gocc[idx.clamp(min=0)], torch.zeros_like(known))
    return occ, known


def unique_coords(coords: torch.Tensor, res: int) -> torch.Tensor:
    """(M, 3) sorted unique rows of voxels (N, 3) in [0, res): ``torch.unique(coords, dim=0)`` through
    int64 lattice keys, which is a 1-D sort instead of a row-wise one (that one is several times slower)."""
    return keys_to_points(torch.unique(point_keys(coords, res)), res)


def dilate_coords(coords: torch.Tensor, res: int, radius: int) -> torch.Tensor:
    """(M, 3) unique voxels within Chebyshev distance ``radius`` of voxels (N, 3), clipped to [0, res)."""
    if radius <= 0:
        return unique_coords(coords, res)
    r = torch.arange(-radius, radius + 1, device=coords.device)
    off = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(-1, 3)
    c = (coords[:, None, :] + off[None]).reshape(-1, 3)
    return unique_coords(c[((c >= 0) & (c < res)).all(dim=1)], res)


def gt_voxel_coords(gts: Sequence[DMCGrid], res: int, band: int = 0) -> torch.Tensor:
    """(M, 4) GT voxels ``(batch, x, y, z)`` of a batch of GT grids, downsampled to ``res`` (a GT voxel
    at the finest level marks its ancestors at coarser ones). ``band`` > 0 first widens the GT
    surface voxels by that many voxels at the GT resolution (the narrow band of GT-guided pruning)."""
    out = []
    for b, gt in enumerate(gts):
        if gt.res % res or (gt.res // res) & (gt.res // res - 1):
            raise ValueError(f"res {res} is not the GT res {gt.res} divided by a power of two")
        fine = dilate_coords(gt.coords.long(), gt.res, band)
        c = unique_coords(fine // (gt.res // res), res)
        out.append(torch.cat((torch.full_like(c[:, :1], b), c), dim=1))
    if not out:
        raise ValueError("gts is empty")
    return torch.cat(out)


def gt_voxel_pyramid(gts: Sequence[DMCGrid], resolutions: Sequence[int], band: int = 0) -> list[torch.Tensor]:
    """GT voxel sets (see ``gt_voxel_coords``) at each of ``resolutions``."""
    return [gt_voxel_coords(gts, r, band) for r in resolutions]
