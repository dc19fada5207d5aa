"""Map-style data set over the items of a prepared folder.

Each item gives the encoder input, the GT ``DMCGrid`` and evaluation samples (``collate.MeshSample``).
Encoder points are either the vertices of the remeshed GT mesh with their area-weighted normals
(``points="vertices"``, the paper's input) or the prepared dense surface samples with their face
normals (``points="samples"``), optionally subsampled to ``num_points`` by a fixed per-item seed.
Everything is in the grid frame mapped to [-1, 1]^3 (``to_unit_cube``), so the world transform of
each item (``origin``, ``voxel_size``) never reaches the network.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from topomesh.data.collate import MeshSample, PaddedIndex
from topomesh.geometry.dmc_grid import DMCGrid
from topomesh.geometry.flexicubes import to_unit_cube

POINT_MODES = ("vertices", "samples")


def vertex_normals(verts: torch.Tensor, faces: torch.Tensor) -> torch.Tensor:
    """(V, 3) area-weighted unit vertex normals of a triangle mesh."""
    fn = torch.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]], dim=1)
    vn = torch.zeros_like(verts).index_add(0, faces.reshape(-1), fn.repeat_interleave(3, dim=0))
    return torch.nn.functional.normalize(vn, dim=1)


def world_to_unit(points: np.ndarray, gt: DMCGrid) -> torch.Tensor:
    """World points (P, 3) of an item -> its grid frame in [-1, 1]^3."""
    o = np.asarray(gt.origin, dtype=np.float64)
    g = (np.asarray(points, dtype=np.float64) - o) / gt.voxel_size
    return to_unit_cube(torch.from_numpy(g).float(), gt.res).clamp(-1.0, 1.0)


def _item_seed(item_id: str, seed: int) -> int:
    return int.from_bytes(hashlib.sha256(f"{seed}:{item_id}".encode()).digest()[:8], "little") % (2**63)


class MeshDataset(Dataset):
    """Items of a prepared folder (records as ``manifest.read_manifest`` returns them).

    Args:
        root: the prepared folder.  records: its manifest records to use.
        points: "vertices" or "samples" (see the module docstring).
        num_points: subsample the encoder points to at most this many (None: all).
        eval_points: evaluation samples per item (from the prepared samples).
        repeat: the items are listed this many times per epoch (more steps per epoch on tiny sets).
        seed: seed of the subsampling.
        cache: keep decoded items in memory.
    """

    def __init__(self, root, records: list[dict], points: str = "vertices", num_points: int | None = None,
                 eval_points: int = 4096, repeat: int = 1, seed: int = 0, cache: bool = True):
        if points not in POINT_MODES:
            raise ValueError(f"data.points must be one of {POINT_MODES}, got {points!r}")
        if repeat < 1:
            raise ValueError(f"repeat must be >= 1, got {repeat}")
        self.points, self.num_points, self.eval_points = points, num_points, eval_points
        self.repeat, self.seed, self.cache = repeat, seed, cache
        self.set_records(root, records)

    def set_records(self, root, records: list[dict]) -> None:
        """Switch to other items (e.g. the same shapes at another resolution); DataLoaders built on
        this data set see them at their next iteration."""
        self.root, self.records = Path(root), list(records)
        # one memo per item set, kept across switches (replayed resolutions come back every few steps)
        memos = self.__dict__.setdefault("_memos", {})
        self._memo: dict[int, MeshSample] = memos.setdefault((str(self.root), tuple(str(r["id"]) for r in records)), {})

    def __len__(self) -> int:
        return len(self.records) * self.repeat

    def load(self, i: int) -> MeshSample:
        from topomesh import codec

        rec = self.records[i]
        gt = codec.decode((self.root / rec["dmc"]).read_bytes())
        with np.load(self.root / rec["samples"]) as z:
            spts, snrm = z["points"], z["normals"]
        gen = np.random.default_rng(_item_seed(rec["id"], self.seed))
        if self.points == "vertices":
            mesh = gt.to_mesh()
            pts = to_unit_cube(mesh.verts.float(), gt.res)
            nrm = vertex_normals(mesh.verts.float(), mesh.faces)
        else:
            pts, nrm = world_to_unit(spts, gt), torch.from_numpy(np.asarray(snrm, dtype=np.float32))
        if self.num_points is not None and pts.shape[0] > self.num_points:
            sel = torch.from_numpy(np.sort(gen.choice(pts.shape[0], self.num_points, replace=False)))
            pts, nrm = pts[sel], nrm[sel]
        ne = min(self.eval_points, spts.shape[0])
        return MeshSample(id=str(rec["id"]), res=gt.res, points=pts.contiguous(), normals=nrm.contiguous(), gt=gt,
                          eval_points=world_to_unit(spts[:ne], gt),
                          eval_normals=torch.from_numpy(np.asarray(snrm[:ne], dtype=np.float32)))

    def __getitem__(self, idx: int) -> MeshSample:
        if not 0 <= idx < len(self):
            raise IndexError(idx)
        i = idx % len(self.records)
        if not self.cache:
            sample = self.load(i)
        else:
            if i not in self._memo:
                self._memo[i] = self.load(i)
            sample = self._memo[i]
        return replace(sample, padding=True) if isinstance(idx, PaddedIndex) else sample
