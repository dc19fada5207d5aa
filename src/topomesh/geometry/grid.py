"""Sparse voxel grid: unique corners, edges and faces shared between voxels, and their adjacency.

Voxel ``(x, y, z)`` of a grid at resolution ``res`` spans ``[x, x+1] x [y, y+1] x [z, z+1]`` in grid
units; its corners are integer points in ``[0, res]^3``. Corners, edges and faces are identified by
linear keys over the ``(res + 1)^3`` lattice, so two grids at the same resolution agree on them:

    point key  = (x * (res + 1) + y) * (res + 1) + z
    edge key   = 3 * point_key(start corner) + axis
    face key   = 3 * point_key(low corner) + normal axis

Everything is computed with sort/unique/searchsorted on the device of ``coords``; nothing is dense
in ``res``. The numbering of the 8 corners, 12 edges and 6 faces of a voxel is in ``dmc_tables``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from topomesh.geometry import dmc_tables as T

MAX_RES = 2**20  # keys of (res + 1)^3 * 3 must fit in int64


_DEVICE_CONSTS: dict = {}


def _freeze(x):
    return tuple(_freeze(v) for v in x) if isinstance(x, (list, tuple)) else int(x)


def device_const(array, device: torch.device | str) -> torch.Tensor:
    """A constant int64 table (a module-level array, a view of one, or a literal list) on ``device``,
    copied there once and cached: every copy from the host to a GPU waits for the GPU's queue, so
    per-call copies of the lookup tables would stall it. The tensor is shared: never modify it."""
    device = torch.device(device)
    if isinstance(array, np.ndarray):  # keyed by its memory, which the cache entry keeps alive
        ai = array.__array_interface__
        key = (ai["data"][0], array.shape, array.strides, array.dtype.str, device)
    else:
        key = (_freeze(array), device)
    hit = _DEVICE_CONSTS.get(key)
    if hit is None:
        if len(_DEVICE_CONSTS) > 4096:  # only constants belong here; never let misuse grow it without bound
            _DEVICE_CONSTS.clear()
        hit = _DEVICE_CONSTS[key] = (array, torch.as_tensor(np.asarray(array), dtype=torch.long).to(device))
    return hit[1]


def _const(array, device: torch.device) -> torch.Tensor:
    return device_const(array, device)


def point_keys(points: torch.Tensor, res: int) -> torch.Tensor:
    """Linear keys of lattice points. points: (..., 3) integer in [0, res]. Returns (...,) int64."""
    r = res + 1
    p = points.long()
    return (p[..., 0] * r + p[..., 1]) * r + p[..., 2]


def keys_to_points(keys: torch.Tensor, res: int) -> torch.Tensor:
    """Inverse of ``point_keys``. keys: (...,) int64. Returns (..., 3) int64."""
    r = res + 1
    return torch.stack((keys // (r * r), (keys // r) % r, keys % r), dim=-1)


def validate_coords(coords: torch.Tensor, res: int) -> None:
    """Raise ValueError unless coords is an (N, 3) integer tensor of unique voxels in [0, res)."""
    if not isinstance(res, int) or res < 1 or res > MAX_RES:
        raise ValueError(f"res must be an integer in [1, {MAX_RES}], got {res!r}")
    if not isinstance(coords, torch.Tensor):
        raise ValueError(f"coords must be a torch.Tensor, got {type(coords).__name__}")
    if coords.dim() != 2 or coords.shape[1] != 3:
        raise ValueError(f"coords must have shape (N, 3), got {tuple(coords.shape)}")
    if coords.dtype.is_floating_point or coords.dtype == torch.bool or coords.is_complex():
        raise ValueError(f"coords must be an integer tensor, got dtype {coords.dtype}")
    if coords.numel() == 0:
        return
    lo, hi = int(coords.min()), int(coords.max())
    if lo < 0 or hi >= res:
        raise ValueError(f"coords must lie in [0, {res}) for res={res}, got values in [{lo}, {hi}]")
    keys = torch.sort(point_keys(coords, res)).values
    dup = int((keys[1:] == keys[:-1]).sum())
    if dup:
        raise ValueError(f"coords contain {dup} duplicate voxel(s); voxels must be unique")


@dataclass(frozen=True)
class SparseGrid:
    """Topology of a set of voxels at one resolution.

    Attributes:
        res: grid resolution (voxels per axis).
        coords: (N, 3) int64 voxel coordinates, in the caller's order (per-voxel tensors such as
            FlexiCubes weights follow this order).
        voxel_keys: (N,) point key of each voxel's corner 0.
        voxel_rank: (N,) rank of each voxel in key order (a canonical order independent of input).
        key_order: (N,) voxel indices in key order (the inverse permutation of ``voxel_rank``).
        corners: (C, 3) int64 unique corner lattice points, sorted by key.
        voxel_corners: (N, 8) index into ``corners`` of each voxel's corners.
        edge_keys: (E,) sorted unique edge keys.
        edge_corners: (E, 2) corner indices (low end first).
        edge_axis: (E,) axis of each edge.
        voxel_edges: (N, 12) index into edges of each voxel's 12 edges.
        edge_voxels: (E, 4) voxel index of the 4 cells around each edge by slot (see
            ``dmc_tables.EDGE_SLOT_OFFSETS``), -1 where that cell is absent.
        face_keys: (F,) sorted unique face keys.
        voxel_faces: (N, 6) index into faces of each voxel's 6 faces.
        face_voxels: (F, 2) voxel on the low / high side of each face, -1 where absent.
    """

    res: int
    coords: torch.Tensor
    voxel_keys: torch.Tensor
    voxel_rank: torch.Tensor
    key_order: torch.Tensor
    corners: torch.Tensor
    voxel_corners: torch.Tensor
    edge_keys: torch.Tensor
    edge_corners: torch.Tensor
    edge_axis: torch.Tensor
    voxel_edges: torch.Tensor
    edge_voxels: torch.Tensor
    face_keys: torch.Tensor
    voxel_faces: torch.Tensor
    face_voxels: torch.Tensor

    @property
    def device(self) -> torch.device:
        return self.coords.device

    @property
    def num_voxels(self) -> int:
        return self.coords.shape[0]

    @property
    def num_corners(self) -> int:
        return self.corners.shape[0]

    @staticmethod
    def from_coords(coords: torch.Tensor, res: int, validate: bool = True) -> SparseGrid:
        """Build the grid of voxels ``coords`` (N, 3) at resolution ``res``."""
        if validate:
            validate_coords(coords, res)
        return _build(coords.long(), res)

    @staticmethod
    def dense(res: int, device: torch.device | str = "cpu") -> SparseGrid:
        """All res^3 voxels (the dense-grid path, as TRELLIS calls FlexiCubes)."""
        if not isinstance(res, int) or res < 1 or res > MAX_RES:
            raise ValueError(f"res must be an integer in [1, {MAX_RES}], got {res!r}")
        return _build_dense(res, torch.device(device))

    def lookup(self, coords: torch.Tensor) -> torch.Tensor:
        """Index of each voxel of ``coords`` (..., 3) in this grid, -1 where absent or outside."""
        return _lookup(self.voxel_keys[self.key_order], self.key_order, coords, self.res)

    def neighbours(self, offset: tuple[int, int, int]) -> torch.Tensor:
        """(N,) index of the voxel at ``coords + offset`` for every voxel, -1 where absent."""
        off = torch.tensor(offset, dtype=torch.long, device=self.device)
        return self.lookup(self.coords + off)


def _lookup(sorted_keys, perm, coords: torch.Tensor, res: int) -> torch.Tensor:
    inside = ((coords >= 0) & (coords < res)).all(dim=-1)
    q = point_keys(coords.clamp(0, res - 1), res)
    if sorted_keys.numel() == 0:
        return torch.full(q.shape, -1, dtype=torch.long, device=q.device)
    pos = torch.searchsorted(sorted_keys, q.reshape(-1)).clamp(max=sorted_keys.numel() - 1)
    found = (sorted_keys[pos] == q.reshape(-1)).reshape(q.shape) & inside
    idx = perm[pos].reshape(q.shape)
    return torch.where(found, idx, torch.full_like(idx, -1))


# slot of the voxel around each of its local edges: (i, j) = (bu, bv) of the local edge
_LOCAL_SLOT = np.empty(12, dtype=np.int64)
for _a in range(3):
    for _s in range(4):
        _LOCAL_SLOT[T.SLOT_LOCAL_EDGE[_a, _s]] = _s


def _compact(ids: torch.Tensor, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Renumber ids in [0, size) densely in increasing order: (new ids like ``ids``, used ids sorted)."""
    used = torch.zeros(size, dtype=torch.bool, device=ids.device)
    used[ids.reshape(-1)] = True
    rank = torch.cumsum(used, 0) - 1
    return rank[ids], torch.nonzero(used).squeeze(1)


def _build(coords: torch.Tensor, res: int) -> SparseGrid:
    dev = coords.device
    n = coords.shape[0]
    voxel_keys = point_keys(coords, res)
    key_order = torch.argsort(voxel_keys)
    voxel_rank = torch.empty_like(voxel_keys)
    voxel_rank[key_order] = torch.arange(n, device=dev)

    corner_pts = coords[:, None, :] + _const(T.CUBE_CORNERS, dev)[None]  # (N, 8, 3)
    corner_keys, voxel_corners = torch.unique(point_keys(corner_pts, res), return_inverse=True)
    corners = keys_to_points(corner_keys, res)

    # edges are (start corner, axis) pairs: mark the used ones in a (C * 3) table and number them
    # by a prefix sum, which keeps key order (corners are sorted by key) without another sort
    start = voxel_corners[:, _const(T.EDGE_CORNERS[:, 0], dev)]  # (N, 12)
    voxel_edges, used = _compact(start * 3 + _const(T.EDGE_AXIS, dev)[None], corner_keys.numel() * 3)
    edge_keys = corner_keys[used // 3] * 3 + used % 3
    e = edge_keys.numel()
    edge_axis = used % 3
    edge_corners = torch.empty((e, 2), dtype=torch.long, device=dev)
    edge_corners[voxel_edges.reshape(-1)] = voxel_corners[:, _const(T.EDGE_CORNERS, dev)].reshape(-1, 2)

    edge_voxels = torch.full((e * 4,), -1, dtype=torch.long, device=dev)
    flat = voxel_edges * 4 + _const(_LOCAL_SLOT, dev)[None]
    edge_voxels[flat.reshape(-1)] = torch.arange(n, device=dev).repeat_interleave(12)
    edge_voxels = edge_voxels.reshape(e, 4)

    low = voxel_corners[:, _const(T.FACE_CORNERS[:, 0], dev)]  # (N, 6) low corner of each face
    voxel_faces, fused = _compact(low * 3 + _const(T.FACE_AXIS, dev)[None], corner_keys.numel() * 3)
    face_keys = corner_keys[fused // 3] * 3 + fused % 3
    face_voxels = torch.full((face_keys.numel() * 2,), -1, dtype=torch.long, device=dev)
    # a voxel lies on the high side of its low face (side 0) and the low side of its high face
    side_slot = 1 - _const(T.FACE_SIDE, dev)
    face_voxels[(voxel_faces * 2 + side_slot[None]).reshape(-1)] = torch.arange(n, device=dev).repeat_interleave(6)
    face_voxels = face_voxels.reshape(-1, 2)

    return SparseGrid(
        res=res,
        coords=coords,
        voxel_keys=voxel_keys,
        voxel_rank=voxel_rank,
        key_order=key_order,
        corners=corners,
        voxel_corners=voxel_corners,
        edge_keys=edge_keys,
        edge_corners=edge_corners,
        edge_axis=edge_axis,
        voxel_edges=voxel_edges,
        edge_voxels=edge_voxels,
        face_keys=face_keys,
        voxel_faces=voxel_faces,
        face_voxels=face_voxels,
    )


def _dense_points(shape: tuple[int, int, int], device) -> torch.Tensor:
    axes = [torch.arange(n, device=device) for n in shape]
    return torch.stack(torch.meshgrid(*axes, indexing="ij"), dim=-1).reshape(-1, 3)


def _build_dense(res: int, device: torch.device) -> SparseGrid:
    """All res^3 voxels, with every index computed arithmetically (no sort or unique): corner ids
    are point keys, voxel ids are C-order indices. Equals ``_build`` of the same coords."""
    r = res + 1
    coords = _dense_points((res, res, res), device)
    n = coords.shape[0]
    voxel_keys = point_keys(coords, res)
    order = torch.arange(n, device=device)
    corners = _dense_points((r, r, r), device)
    voxel_corners = point_keys(coords[:, None, :] + _const(T.CUBE_CORNERS, device)[None], res)

    def vidx(p: torch.Tensor) -> torch.Tensor:  # voxel index of cell coords, -1 outside
        ok = ((p >= 0) & (p < res)).all(dim=-1)
        return torch.where(ok, (p[..., 0] * res + p[..., 1]) * res + p[..., 2], torch.full_like(p[..., 0], -1))

    # edges along axis a start at points with p[a] < res; keys 3 * point_key + a, sorted
    starts, axes = [], []
    for a in range(3):
        shape = [r, r, r]
        shape[a] = res
        starts.append(_dense_points(tuple(shape), device))
        axes.append(torch.full((starts[-1].shape[0],), a, dtype=torch.long, device=device))
    start, axis = torch.cat(starts), torch.cat(axes)
    edge_keys, perm = torch.sort(point_keys(start, res) * 3 + axis)
    start, axis = start[perm], axis[perm]
    unit = torch.eye(3, dtype=torch.long, device=device)
    edge_corners = torch.stack((point_keys(start, res), point_keys(start + unit[axis], res)), dim=1)
    local_start = voxel_corners[:, _const(T.EDGE_CORNERS[:, 0], device)]
    voxel_edges = torch.searchsorted(edge_keys, local_start * 3 + _const(T.EDGE_AXIS, device)[None])
    uv = _const(T.EDGE_OTHER_AXES, device)[axis]  # (E, 2)
    slot_cells = []
    for i, j in T.EDGE_SLOT_OFFSETS.tolist():
        cell = start.clone()
        cell.scatter_add_(1, uv, torch.tensor([-i, -j], device=device).expand(start.shape[0], 2))
        slot_cells.append(vidx(cell))
    edge_voxels = torch.stack(slot_cells, dim=1)

    fstarts = []
    for a in range(3):
        shape = [res, res, res]
        shape[a] = r
        fstarts.append((_dense_points(tuple(shape), device), a))
    flow = torch.cat([p for p, _ in fstarts])
    faxis = torch.cat([torch.full((p.shape[0],), a, dtype=torch.long, device=device) for p, a in fstarts])
    face_keys, perm = torch.sort(point_keys(flow, res) * 3 + faxis)
    flow, faxis = flow[perm], faxis[perm]
    low_local = voxel_corners[:, _const(T.FACE_CORNERS[:, 0], device)]
    voxel_faces = torch.searchsorted(face_keys, low_local * 3 + _const(T.FACE_AXIS, device)[None])
    face_voxels = torch.stack((vidx(flow - unit[faxis]), vidx(flow)), dim=1)
    return SparseGrid(res=res, coords=coords, voxel_keys=voxel_keys, voxel_rank=order, key_order=order,
                      corners=corners, voxel_corners=voxel_corners, edge_keys=edge_keys, edge_corners=edge_corners,
                      edge_axis=axis, voxel_edges=voxel_edges, edge_voxels=edge_voxels, face_keys=face_keys,
                      voxel_faces=voxel_faces, face_voxels=face_voxels)
