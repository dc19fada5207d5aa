"""Sparse batches: no padding to res^3. A batch is the concatenation of every item's encoder points
with a batch index, plus the list of GT records and evaluation samples."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import torch

from topomesh.geometry.dmc_grid import DMCGrid


class PaddedIndex(int):
    """A data set index that a DDP sampler repeats only so that every rank gets the same number of
    items; the data set marks its sample ``padding`` (an ``int`` everywhere else, pickles to workers)."""

    def __reduce__(self):
        return PaddedIndex, (int(self),)


@dataclass
class MeshSample:
    """One item.

    Attributes:
        id: the item id (manifest).  res: grid resolution of the GT.
        points: (P, 3) encoder points in [-1, 1] (the grid cube [0, res]^3 mapped to [-1, 1]^3).
        normals: (P, 3) their unit normals.
        gt: the GT ``DMCGrid`` (grid units, world transform in ``origin`` / ``voxel_size``).
        eval_points: (E, 3) surface samples of the GT in [-1, 1] (evaluation).  eval_normals: (E, 3).
        padding: a repeat that only evens out the ranks' counts under DDP (``PaddedIndex``); evaluation
            leaves it out of the metrics.
    """

    id: str
    res: int
    points: torch.Tensor
    normals: torch.Tensor
    gt: DMCGrid
    eval_points: torch.Tensor
    eval_normals: torch.Tensor
    padding: bool = False


@dataclass
class MeshBatch:
    """A collated batch of B items (see ``MeshSample``).

    Attributes:
        points: (P, 3) all items' encoder points.  normals: (P, 3).  batch: (P,) int64 item of each point.
        gts: B GT records.  ids: B ids.  res: the common resolution.
        eval_points, eval_normals: B tensors (E_b, 3).
        padding: B flags (``MeshSample.padding``); empty means none.
    """

    points: torch.Tensor
    normals: torch.Tensor
    batch: torch.Tensor
    gts: list[DMCGrid]
    ids: list[str]
    res: int
    eval_points: list[torch.Tensor] = field(default_factory=list)
    eval_normals: list[torch.Tensor] = field(default_factory=list)
    padding: list[bool] = field(default_factory=list)

    def is_padding(self, b: int) -> bool:
        return bool(self.padding) and self.padding[b]

    def __len__(self) -> int:
        return len(self.gts)

    def without_padding(self) -> MeshBatch:
        """The batch of its real items, in order (itself when none is a DDP padding repeat; empty
        when all are), so that evaluation scores and weighs exactly the items this rank owns."""
        if not any(self.padding):
            return self
        keep = [b for b in range(len(self)) if not self.padding[b]]
        new_index = torch.full((len(self),), -1, dtype=torch.long, device=self.batch.device)
        new_index[keep] = torch.arange(len(keep), device=self.batch.device)
        point_item = new_index[self.batch]
        mask = point_item >= 0

        def pick(items: list) -> list:
            return [items[b] for b in keep] if items else []

        return MeshBatch(self.points[mask], self.normals[mask], point_item[mask], pick(self.gts), pick(self.ids),
                         self.res, pick(self.eval_points), pick(self.eval_normals), [False] * len(keep))

    def _map(self, fn) -> MeshBatch:
        """The batch with ``fn`` applied to every tensor (the GT records' included)."""
        gts = [replace(g, coords=fn(g.coords), corner_occ=fn(g.corner_occ), verts=fn(g.verts),
                       split_bits=fn(g.split_bits)) for g in self.gts]
        return MeshBatch(fn(self.points), fn(self.normals), fn(self.batch), gts, list(self.ids), self.res,
                         [fn(t) for t in self.eval_points], [fn(t) for t in self.eval_normals], list(self.padding))

    def to(self, device, non_blocking: bool = False) -> MeshBatch:
        """The batch on ``device`` (Lightning calls this to move batches; ``non_blocking`` copies from
        pinned memory overlap the GPU's work)."""
        return self._map(lambda t: t.to(device, non_blocking=non_blocking))

    def pin_memory(self) -> MeshBatch:
        """The batch in pinned host memory (a DataLoader with ``pin_memory=True`` calls this in its
        pinning thread), so that ``to(cuda, non_blocking=True)`` does not wait."""
        return self._map(lambda t: t.pin_memory())


def collate_meshes(samples: Sequence[MeshSample]) -> MeshBatch:
    """Concatenate the items' points with a batch index (no padding)."""
    if not samples:
        raise ValueError("cannot collate an empty batch")
    ress = {s.res for s in samples}
    if len(ress) != 1:
        raise ValueError(f"a batch must have one resolution, got {sorted(ress)}")
    batch = torch.cat([torch.full((s.points.shape[0],), b, dtype=torch.long) for b, s in enumerate(samples)])
    return MeshBatch(points=torch.cat([s.points for s in samples]), normals=torch.cat([s.normals for s in samples]),
                     batch=batch, gts=[s.gt for s in samples], ids=[s.id for s in samples], res=ress.pop(),
                     eval_points=[s.eval_points for s in samples], eval_normals=[s.eval_normals for s in samples],
                     padding=[s.padding for s in samples])
