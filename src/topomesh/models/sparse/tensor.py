"""A batched sparse voxel tensor: integer coordinates with a batch index and one feature row per voxel.

Voxels are identified by a linear key over ``(batch, x, y, z)``::

    key = ((b * res + x) * res + y) * res + z

Lookups (neighbours for convolution, parents and children for resampling) sort the keys once and
use ``torch.searchsorted``; the results are cached on the tensor and shared by every tensor that
``replace`` derives from it (same coordinates, new features), so a stack of convolutions at one
resolution computes its neighbour table once.
"""

from __future__ import annotations

import torch


def voxel_keys(coords: torch.Tensor, res: int) -> torch.Tensor:
    """(...,) int64 keys of batched voxel coordinates (..., 4) = (b, x, y, z) in [0, res)."""
    c = coords.long()
    return ((c[..., 0] * res + c[..., 1]) * res + c[..., 2]) * res + c[..., 3]


def validate_voxel_coords(coords: torch.Tensor, res: int) -> None:
    """ValueError unless coords is an (N, 4) integer tensor of unique voxels (b >= 0, xyz in [0, res))."""
    if not isinstance(res, int) or res < 1:
        raise ValueError(f"res must be a positive integer, got {res!r}")
    if not isinstance(coords, torch.Tensor) or coords.dim() != 2 or coords.shape[1] != 4:
        shape = tuple(coords.shape) if isinstance(coords, torch.Tensor) else type(coords).__name__
        raise ValueError(f"coords must be an (N, 4) tensor of (batch, x, y, z), got {shape}")
    if coords.dtype.is_floating_point or coords.dtype == torch.bool:
        raise ValueError(f"coords must be an integer tensor, got dtype {coords.dtype}")
    if coords.numel() == 0:
        return
    if int(coords[:, 0].min()) < 0:
        raise ValueError("batch indices (coords[:, 0]) must be >= 0")
    lo, hi = int(coords[:, 1:].min()), int(coords[:, 1:].max())
    if lo < 0 or hi >= res:
        raise ValueError(f"voxel coordinates must lie in [0, {res}), got values in [{lo}, {hi}]")
    keys = voxel_keys(coords, res)
    dup = keys.numel() - torch.unique(keys).numel()
    if dup:
        raise ValueError(f"coords contain {dup} duplicate voxel(s)")


def index_counts(index: torch.Tensor, size: int, dtype: torch.dtype = torch.long) -> torch.Tensor:
    """(size,) occurrences of each value in [0, size) of ``index`` (M,): ``torch.bincount(index,
    minlength=size)`` without its waits on a GPU (CUDA's bincount reads the smallest and largest index
    back to the host)."""
    out = torch.zeros(size, dtype=dtype, device=index.device)
    return out.index_add_(0, index, torch.ones(index.shape, dtype=dtype, device=index.device))


def kernel_offsets(kernel_size: int, device: torch.device) -> torch.Tensor:
    """(K^3, 3) offsets of a cubic kernel, ordered like a ``conv3d`` weight's (kx, ky, kz) axes."""
    if kernel_size % 2 != 1:
        raise ValueError(f"kernel_size must be odd, got {kernel_size}")
    r = torch.arange(kernel_size, device=device) - kernel_size // 2
    return torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(-1, 3)


class SparseVoxelTensor:
    """Features on a set of voxels of a batch of grids at resolution ``res``.

    Attributes:
        coords: (N, 4) int64 ``(batch, x, y, z)``, unique, xyz in [0, res).
        feats: (N, C) float features, row i belongs to voxel i.
        res: grid resolution (voxels per axis).
        batch_size: number of grids (at least 1 + the largest batch index).
    """

    def __init__(self, coords: torch.Tensor, feats: torch.Tensor, res: int, batch_size: int | None = None,
                 *, validate: bool = True, _cache: dict | None = None):
        if validate:
            validate_voxel_coords(coords, res)
            if not isinstance(feats, torch.Tensor) or feats.dim() != 2 or feats.shape[0] != coords.shape[0]:
                shape = tuple(feats.shape) if isinstance(feats, torch.Tensor) else type(feats).__name__
                raise ValueError(f"feats must have shape ({coords.shape[0]}, C), got {shape}")
            if feats.device != coords.device:
                raise ValueError(f"feats are on {feats.device} but coords on {coords.device}")
        self.coords = coords.long()
        self.feats = feats
        self.res = res
        if batch_size is None or validate:  # reading the largest index syncs with the device: skip when told
            top = int(coords[:, 0].max()) + 1 if coords.shape[0] else 0
            if batch_size is not None and batch_size < top:
                raise ValueError(f"batch_size {batch_size} is smaller than the largest batch index + 1 ({top})")
            batch_size = max(top, 1) if batch_size is None else batch_size
        self.batch_size = batch_size
        self._cache = {} if _cache is None else _cache

    # --- basic properties -------------------------------------------------------------------------
    @property
    def num_voxels(self) -> int:
        return self.coords.shape[0]

    @property
    def channels(self) -> int:
        return self.feats.shape[1]

    @property
    def device(self) -> torch.device:
        return self.coords.device

    @property
    def batch(self) -> torch.Tensor:
        """(N,) batch index of each voxel."""
        return self.coords[:, 0]

    def replace(self, feats: torch.Tensor) -> SparseVoxelTensor:
        """Same voxels (and shared lookup cache), new features (N, C')."""
        if feats.dim() != 2 or feats.shape[0] != self.num_voxels:
            raise ValueError(f"feats must have shape ({self.num_voxels}, C), got {tuple(feats.shape)}")
        return SparseVoxelTensor(self.coords, feats, self.res, self.batch_size, validate=False, _cache=self._cache)

    def __repr__(self) -> str:
        return f"SparseVoxelTensor(N={self.num_voxels}, C={self.channels}, res={self.res}, B={self.batch_size})"

    # --- lookups ----------------------------------------------------------------------------------
    def _sorted(self) -> tuple[torch.Tensor, torch.Tensor]:
        if "sorted" not in self._cache:
            keys = voxel_keys(self.coords, self.res)
            order = torch.argsort(keys)
            self._cache["sorted"] = (keys[order], order)
        return self._cache["sorted"]

    def lookup(self, coords: torch.Tensor) -> torch.Tensor:
        """Row of each voxel (..., 4) in this tensor, -1 where absent or outside the grid."""
        skeys, order = self._sorted()
        xyz = coords[..., 1:]
        inside = ((xyz >= 0) & (xyz < self.res)).all(dim=-1) & (coords[..., 0] >= 0)
        q = voxel_keys(torch.cat((coords[..., :1], xyz.clamp(0, self.res - 1)), dim=-1), self.res)
        if skeys.numel() == 0:
            return torch.full(q.shape, -1, dtype=torch.long, device=q.device)
        pos = torch.searchsorted(skeys, q.reshape(-1)).clamp(max=skeys.numel() - 1)
        found = (skeys[pos] == q.reshape(-1)).reshape(q.shape) & inside
        idx = order[pos].reshape(q.shape)
        return torch.where(found, idx, torch.full_like(idx, -1))

    def neighbour_index(self, kernel_size: int = 3) -> torch.Tensor:
        """(N, K^3) row of the voxel at each kernel offset (``kernel_offsets`` order), -1 where absent."""
        key = ("nbr", kernel_size)
        if key not in self._cache:
            off = kernel_offsets(kernel_size, self.device)  # (K^3, 3)
            off4 = torch.cat((torch.zeros_like(off[:, :1]), off), dim=1)  # the batch index stays
            self._cache[key] = self.lookup(self.coords[:, None, :] + off4[None])  # (N, K^3)
        return self._cache[key]

    def neighbour_gather_index(self, kernel_size: int = 3) -> torch.Tensor:
        """(N, K^3) ``neighbour_index`` with N in place of -1: rows into the features with one zero
        row appended (what the gather-GEMM convolution reads)."""
        key = ("gather", kernel_size)
        if key not in self._cache:
            nbr = self.neighbour_index(kernel_size)
            self._cache[key] = torch.where(nbr >= 0, nbr, torch.full_like(nbr, self.num_voxels))
        return self._cache[key]

    def neighbour_pairs(self, kernel_size: int = 3) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """For each kernel offset k, ``(dst, src)``: (M_k,) rows whose neighbour at offset k exists and
        (M_k,) that neighbour's row (only the pairs that exist: a gather/scatter over them has no
        padding row whose gradient every absent neighbour would pile onto)."""
        key = ("pairs", kernel_size)
        if key not in self._cache:
            nbr = self.neighbour_index(kernel_size)
            valid = nbr >= 0  # (N, K^3)
            kr = valid.t().nonzero()  # (M, 2) (offset, row), grouped by offset
            src = nbr[kr[:, 1], kr[:, 0]]
            sizes = valid.sum(dim=0).tolist()  # one sync per voxel set, cached with the lookup
            self._cache[key] = list(zip(kr[:, 1].split(sizes), src.split(sizes), strict=True))
        return self._cache[key]

    def batch_counts(self) -> torch.Tensor:
        """(B,) number of voxels of each grid."""
        return index_counts(self.batch, self.batch_size)

    def select(self, mask: torch.Tensor) -> SparseVoxelTensor:
        """The voxels where ``mask`` (N,) bool is True (a fresh cache: the voxel set changes)."""
        rows = torch.nonzero(mask).squeeze(1)  # one wait on the device for both gathers
        return SparseVoxelTensor(self.coords.index_select(0, rows), self.feats.index_select(0, rows), self.res,
                                 self.batch_size, validate=False)

    @staticmethod
    def from_dense(dense: torch.Tensor) -> SparseVoxelTensor:
        """All voxels of a dense (B, C, R, R, R) volume (used by tests against ``conv3d``)."""
        b, c, r = dense.shape[0], dense.shape[1], dense.shape[2]
        if dense.dim() != 5 or not (dense.shape[2] == dense.shape[3] == dense.shape[4]):
            raise ValueError(f"dense must have shape (B, C, R, R, R), got {tuple(dense.shape)}")
        ar = torch.arange(r, device=dense.device)
        bb = torch.arange(b, device=dense.device)
        coords = torch.stack(torch.meshgrid(bb, ar, ar, ar, indexing="ij"), dim=-1).reshape(-1, 4)
        feats = dense.permute(0, 2, 3, 4, 1).reshape(-1, c)
        return SparseVoxelTensor(coords, feats, r, b, validate=False)

    def to_dense(self) -> torch.Tensor:
        """(B, C, R, R, R) volume with zeros at absent voxels."""
        r, c = self.res, self.channels
        out = self.feats.new_zeros((self.batch_size, r, r, r, c))
        b, x, y, z = self.coords.unbind(dim=1)
        out[b, x, y, z] = self.feats
        return out.permute(0, 4, 1, 2, 3)
