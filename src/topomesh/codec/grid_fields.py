"""The checks every engine runs on a ``DMCGrid`` before encoding it: field types, shapes and dtypes,
and the normalisation (origin, voxel size). CodecError says which field is wrong."""

from __future__ import annotations

import numpy as np
import torch

from topomesh.codec.errors import CodecError
from topomesh.geometry import dmc_tables as T
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.grid import MAX_RES


def _checked(t: torch.Tensor, name: str, shape: tuple[int, ...], kind: str) -> torch.Tensor:
    """``t`` (half precision widened to float32) once its type, shape and dtype kind are right; CodecError otherwise."""
    if not isinstance(t, torch.Tensor):
        raise CodecError(f"grid.{name} must be a torch.Tensor, got {type(t).__name__}")
    if tuple(t.shape) != shape:
        raise CodecError(f"grid.{name} must have shape {shape}, got {tuple(t.shape)}")
    ok = {"bool": t.dtype == torch.bool, "float": t.dtype.is_floating_point,
          "int": not t.dtype.is_floating_point and not t.is_complex() and t.dtype != torch.bool}[kind]
    if not ok:
        raise CodecError(f"grid.{name} must be a {kind} tensor, got dtype {t.dtype}")
    if kind == "float" and t.dtype not in (torch.float32, torch.float64):
        t = t.float()  # half precision has no numpy twin for bfloat16
    return t.detach()


def check_normalisation(origin, voxel_size) -> tuple[tuple[float, float, float], float]:
    """(origin as 3 floats, voxel_size as a float), or CodecError unless finite with voxel_size > 0."""
    try:
        o = tuple(float(x) for x in origin)
        vs = float(voxel_size)
    except (TypeError, ValueError) as e:
        raise CodecError(f"origin must be 3 numbers and voxel_size a number: {e}") from e
    if len(o) != 3 or not np.isfinite((*o, vs)).all() or not vs > 0:
        raise CodecError(f"origin must be 3 finite numbers and voxel_size finite > 0, got {o}, {vs}")
    return o, vs


def grid_tensors(grid: DMCGrid) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Check a grid's fields and return them on the grid's device: coords (N, 3) int64, corner_occ
    (N, 8) bool, verts (N, 4, 3) float32 or float64, split_bits (N, 3) bool (coordinates not yet
    checked against ``res``)."""
    res = grid.res
    if not isinstance(res, int | np.integer) or not 1 <= res <= MAX_RES:
        raise CodecError(f"grid.res must be an integer in [1, {MAX_RES}], got {res!r}")
    coords = grid.coords
    if not isinstance(coords, torch.Tensor) or coords.dim() != 2:
        raise CodecError(f"grid.coords must be an (N, 3) tensor, got {getattr(coords, 'shape', type(coords))}")
    n = coords.shape[0]
    coords = _checked(coords, "coords", (n, 3), "int").long()
    occ = _checked(grid.corner_occ, "corner_occ", (n, 8), "bool")
    verts = _checked(grid.verts, "verts", (n, T.MAX_GROUPS, 3), "float")
    split = _checked(grid.split_bits, "split_bits", (n, 3), "bool")
    return coords, occ, verts, split


def grid_arrays(grid: DMCGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``grid_tensors`` as CPU numpy arrays."""
    return tuple(t.cpu().numpy() for t in grid_tensors(grid))
