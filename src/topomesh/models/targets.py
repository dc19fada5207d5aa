"""Ground-truth targets seen from a predicted sparse grid: key matching between grids, GT corner
occupancy at predicted corners and the GT voxel set at every decoder level.

Grids at the same resolution agree on lattice keys (``geometry.grid.point_keys``), so a predicted
corner or voxel is found in the GT by ``searchsorted`` on the GT's sorted keys.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.grid import SparseGrid, keys_to_points, point_keys
from topomesh.models.sparse.tensor import voxel_keys


def match_keys(query: torch.Tensor, ref: torch.Tensor, ref_sorted: bool = False) -> torch.Tensor:
    """(M,) index into ``ref`` (K,) of each key of ``query`` (M,), -1 where absent. ``ref`` must be
    unique (it need not be sorted; ``ref_sorted`` says that it is, which saves the sort)."""
    if ref.numel() == 0 or query.numel() == 0:
        return torch.full(query.shape, -1, dtype=torch.long, device=query.device)
    if ref_sorted:
        sref, order = ref, None
    else:
        sref, order = torch.sort(ref)
    pos = torch.searchsorted(sref, query).clamp(max=sref.numel() - 1)
    found = sref[pos] == query
    return torch.where(found, pos if order is None else order[pos], torch.full_like(pos, -1))


def on_device(gt: DMCGrid, device: torch.device) -> DMCGrid:
    """``gt`` itself when it is on ``device`` (keeping the grid and mesh it has built), else a copy there."""
    return gt if gt.device == torch.device(device) else gt.to(device)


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
    gt = on_device(gt, grid.device)
    ggrid, gocc = gt.sparse_grid(), gt.grid_occupancy()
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


def _check_levels(gts: Sequence[DMCGrid], resolutions: Sequence[int]) -> int:
    """The common res of ``gts``; ValueError unless every level res divides it by a power of two."""
    if not gts:
        raise ValueError("gts is empty")
    ress = {g.res for g in gts}
    if len(ress) != 1:
        raise ValueError(f"the GTs of a batch must share one res, got {sorted(ress)}")
    top = ress.pop()
    for res in resolutions:
        if top % res or (top // res) & (top // res - 1):
            raise ValueError(f"res {res} is not the GT res {top} divided by a power of two")
    return top


def decode_voxel_keys(keys: torch.Tensor, res: int) -> torch.Tensor:
    """(M, 4) ``(b, x, y, z)`` of ``sparse.tensor.voxel_keys`` keys (M,)."""
    return torch.stack((keys // res**3, (keys // res**2) % res, (keys // res) % res, keys % res), dim=1)


def _gt_fine_keys(gts: Sequence[DMCGrid], band: int) -> torch.Tensor:
    """Sorted unique voxel keys (b, x, y, z) at the GTs' res of all GT voxels widened by ``band``.

    Neighbours outside the grid are clamped into it rather than dropped: a clamped offset is another
    offset of the same radius, so the set after ``unique`` is the same and nothing waits on a mask."""
    res, dev = gts[0].res, gts[0].device
    xyz = torch.cat([g.coords.to(dev) for g in gts]).long()
    # batch indices by fills (a tensor of counts would be a host-to-device copy, which waits for a GPU)
    b = torch.cat([torch.full((g.num_voxels,), i, dtype=torch.long, device=dev) for i, g in enumerate(gts)])
    if band > 0:
        r = torch.arange(-band, band + 1, device=dev)
        off = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(-1, 3)
        xyz = (xyz[:, None, :] + off[None]).clamp(0, res - 1).reshape(-1, 3)
        b = b.repeat_interleave(off.shape[0], output_size=xyz.shape[0])
    return torch.unique(voxel_keys(torch.cat((b[:, None], xyz), dim=1), res))


def _coarsen(fine_keys: torch.Tensor, fine_res: int, res: int) -> torch.Tensor:
    """Sorted unique keys at ``res`` of the parents of voxels with sorted unique keys at ``fine_res``."""
    if res == fine_res:
        return fine_keys
    c = decode_voxel_keys(fine_keys, fine_res)
    f = fine_res // res
    return torch.unique(voxel_keys(torch.cat((c[:, :1], c[:, 1:] // f), dim=1), res))


def gt_voxel_keys(gts: Sequence[DMCGrid], res: int, band: int = 0) -> torch.Tensor:
    """Sorted unique ``sparse.tensor.voxel_keys`` (M,) of ``gt_voxel_coords``."""
    top = _check_levels(gts, [res])
    return _coarsen(_gt_fine_keys(gts, band), top, res)


def gt_voxel_coords(gts: Sequence[DMCGrid], res: int, band: int = 0) -> torch.Tensor:
    """(M, 4) GT voxels ``(batch, x, y, z)`` of a batch of GT grids, downsampled to ``res`` (a GT voxel
    at the finest level marks its ancestors at coarser ones), in key order. ``band`` > 0 first widens
    the GT surface voxels by that many voxels at the GT resolution (the narrow band of GT-guided
    pruning). One pass over the whole batch."""
    return decode_voxel_keys(gt_voxel_keys(gts, res, band), res)


def gt_voxel_key_pyramid(gts: Sequence[DMCGrid], resolutions: Sequence[int], band: int = 0) -> list[torch.Tensor]:
    """``gt_voxel_keys`` at each of ``resolutions``, the widening done once."""
    top = _check_levels(gts, resolutions)
    fine = _gt_fine_keys(gts, band)
    return [_coarsen(fine, top, r) for r in resolutions]


def gt_voxel_pyramid(gts: Sequence[DMCGrid], resolutions: Sequence[int], band: int = 0) -> list[torch.Tensor]:
    """GT voxel sets (see ``gt_voxel_coords``) at each of ``resolutions``."""
    keys = gt_voxel_key_pyramid(gts, resolutions, band)
    return [decode_voxel_keys(k, r) for k, r in zip(keys, resolutions, strict=True)]
