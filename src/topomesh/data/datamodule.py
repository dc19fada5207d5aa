"""``MeshDataModule``: a data source, remeshed at ``res`` with the configured remesher, split into
train / val / test and served as sparse batches (``collate.MeshBatch``).

    dm = MeshDataModule(ProceduralSource(8), res=32, remesher=Remesher(distance="linf"), cache_dir="cache")
    dm.setup("fit"); batch = next(iter(dm.train_dataloader()))

``set_resolution(res)`` switches every split to the same items at another resolution (preparing them
on first use), the hook of a progressive-resolution curriculum. Splits are deterministic: items are
sorted by id; with ``holdout`` the last ``num_test`` items are the test set and the ``num_val``
before them the validation set, without it (overfitting checks) val and test are the first items of
the training set (``num_test=null``: every item is tested, as an evaluation of a folder wants); records
that carry their own ``split`` (``corpus.CorpusSource``) keep it. The
training order is reshuffled every epoch from ``(seed, epoch)``, and the training loader's
checkpointed state skips the batches already trained on, so a run resumed from any step (mid-epoch
included) sees the same batches as an uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader, DistributedSampler

from topomesh.data import manifest as mf
from topomesh.data.collate import MeshBatch, PaddedIndex, collate_meshes
from topomesh.data.corpus import split_by_field
from topomesh.data.datasets import POINT_MODES, MeshDataset
from topomesh.data.prepare_types import PrepareSettings, samples_at
from topomesh.data.sources import DataSource, DataSourceError
from topomesh.utils.resolution import check_resolution


def check_res(res) -> int:
    return check_resolution(res, "data.res")


class EpochShuffleSampler(DistributedSampler):
    """A permutation of the data set's indices drawn from ``(seed, epoch)`` (its current length, so a
    resolution switch that changes the item count is followed); Lightning calls ``set_epoch``.

    Under DDP (``num_replicas`` > 1) every rank draws the same global permutation and takes every
    ``num_replicas``-th item from position ``rank``, so the ranks' slices are disjoint and, after ``b``
    batches of ``B`` items on each rank, the items consumed are exactly the first ``b * B * num_replicas``
    of the permutation: a resume (:meth:`resume`) skips that prefix, on any number of ranks. When the
    remaining items do not divide evenly, the first ones are repeated so that every rank gets the same
    count (DDP needs equal steps per rank); with ``mark_padding`` (evaluation) the repeats come as
    ``PaddedIndex``, so the metrics count every item once. A ``DistributedSampler`` subclass, so Lightning
    does not wrap it.
    """

    def __init__(self, data, seed: int = 0, shuffle: bool = True, num_replicas: int = 1, rank: int = 0,
                 mark_padding: bool = False):
        if num_replicas < 1 or not 0 <= rank < num_replicas:
            raise ValueError(f"sampler rank {rank} out of range for {num_replicas} replicas")
        # explicit replicas / rank: the base class never queries torch.distributed
        super().__init__(data, num_replicas=num_replicas, rank=rank, shuffle=shuffle, seed=seed)
        self.data = data
        self.mark_padding = mark_padding
        self._resume: tuple[int, int] | None = None  # (epoch, global items to skip) of a mid-epoch restart

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def resume(self, epoch: int, skip: int) -> None:
        """Make the next pass over ``epoch`` start after the first ``skip`` items of its global order."""
        self._resume = (epoch, skip) if skip > 0 else None

    def _skip(self) -> int:
        return self._resume[1] if self._resume is not None and self._resume[0] == self.epoch else 0

    def __len__(self) -> int:
        # a full epoch on this rank (Lightning counts a resumed epoch's batches from the restored progress)
        return -(-len(self.data) // self.num_replicas)

    def __iter__(self) -> Iterator[int]:
        n = len(self.data)
        if self.shuffle:
            g = torch.Generator().manual_seed(self.seed * 100_003 + self.epoch)
            order = torch.randperm(n, generator=g).tolist()
        else:
            order = list(range(n))
        order = order[self._skip():]
        self._resume = None
        w = self.num_replicas
        if w > 1 and order:
            pad = -len(order) % w
            extra = (order * (pad // len(order) + 1))[:pad]
            order = order + ([PaddedIndex(i) for i in extra] if self.mark_padding else extra)
            order = order[self.rank::w]
        return iter(order)


class ResumableLoader(DataLoader):
    """A DataLoader over an ``EpochShuffleSampler`` that Lightning can checkpoint mid-epoch: its state is
    (epoch, batches trained on in that epoch per rank, world size), read from ``progress``; restoring it
    skips the global items those batches consumed, so a run resumed from any step sees the same batches as
    an uninterrupted one (on the same number of ranks; on another, the remaining items of the epoch)."""

    def __init__(self, *args, progress: Callable[[], int] | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self._progress = progress

    def state_dict(self) -> dict:
        done = int(self._progress()) if self._progress is not None else 0
        return {"epoch": int(self.sampler.epoch), "batches": done,
                "world_size": int(getattr(self.sampler, "num_replicas", 1))}

    def load_state_dict(self, state: dict) -> None:
        items = int(state.get("batches", 0)) * int(self.batch_size or 1) * int(state.get("world_size", 1))
        self.sampler.resume(int(state.get("epoch", 0)), items)


class MeshDataModule(L.LightningDataModule):
    """Args:
        source: a ``sources.DataSource``.
        res: GT / encoder resolution (a power of two).
        limit: use at most the first ``limit`` items (by id) of the source; None: all.
        remesher: a ``topomesh.remesh.pipeline.Remesher``: every setting of it but its resolution (which
            is ``res``) reaches the remesh and the cache key (``PrepareSettings.from_remesher``); None:
            the default Remesher.
        cache_dir: where sources put generated meshes and prepared folders.
        batch_size, num_workers: of the loaders (val / test use ``eval_batch_size``).
        pin_memory: the loaders hand out batches in page-locked memory (``MeshBatch.pin_memory``), so
            the copies to a GPU run asynchronously; workers stay alive between epochs when there are any.
        points, num_points: encoder input, see ``datasets.MeshDataset``.
        samples: dense surface samples stored per prepared item.  eval_points: of them, per item in batches.
        samples_res: None, or the resolution ``samples`` is meant for: at a finer grid the count grows as
            (res / samples_res)^2, the same samples per surface voxel (``prepare_types.samples_at``).
        num_val, num_test, holdout: the splits (module docstring).  repeat: training items per epoch
            = repeat x training set.  seed: shuffling, subsampling and sample seed.
        prepare_workers: remeshing processes (0: in this process).
    """

    def __init__(self, source: DataSource, res: int = 64, limit: int | None = None, remesher=None,
                 cache_dir: str = "cache", batch_size: int = 2, eval_batch_size: int = 1, num_workers: int = 0,
                 pin_memory: bool = False,
                 points: str = "vertices", num_points: int | None = None, samples: int = 16384,
                 samples_res: int | None = None,
                 eval_points: int = 4096, num_val: int = 2, num_test: int | None = 2, holdout: bool = True,
                 repeat: int = 1,
                 seed: int = 0, prepare_workers: int = 0, progress: bool = True):
        super().__init__()
        if not isinstance(source, DataSource):
            raise DataSourceError(f"data.source must be a DataSource, got {type(source).__name__}")
        if points not in POINT_MODES:
            raise ValueError(f"data.points must be one of {POINT_MODES}, got {points!r}")
        for name, v in (("batch_size", batch_size), ("eval_batch_size", eval_batch_size), ("repeat", repeat)):
            if v < 1:
                raise ValueError(f"data.{name} must be >= 1, got {v}")
        if limit is not None and limit < 1:
            raise ValueError(f"data.limit must be >= 1 or null, got {limit}")
        if num_val < 0 or (num_test is not None and num_test < 0):
            raise ValueError("data.num_val and data.num_test must be >= 0 (num_test: or null, every item)")
        if num_test is None and holdout:
            raise ValueError("data.num_test=null (every item in the test set) needs data.holdout=false")
        self.samples_res = None if samples_res is None else check_resolution(samples_res, "data.samples_res")
        self.source, self.res, self.limit, self.remesher = source, check_res(res), limit, remesher
        self.cache_dir = Path(cache_dir)
        self.batch_size, self.eval_batch_size, self.num_workers = batch_size, eval_batch_size, num_workers
        self.pin_memory = bool(pin_memory)
        self.points, self.num_points, self.samples, self.eval_points = points, num_points, samples, eval_points
        self.num_val, self.num_test, self.holdout, self.repeat = num_val, num_test, holdout, repeat
        self.seed, self.prepare_workers, self.progress = seed, prepare_workers, progress
        self.splits: dict[str, MeshDataset] = {}
        self.roots: dict[int, Path] = {}

    # -- preparation -------------------------------------------------------------------------------

    def settings(self, res: int | None = None) -> PrepareSettings:
        res = self.res if res is None else res
        samples = samples_at(self.samples, res, self.samples_res)
        return PrepareSettings.from_remesher(self.remesher, res=res, samples=samples, seed=self.seed)

    def prepared_root(self, res: int | None = None) -> Path:
        """The prepared folder at ``res`` (default: the current resolution), prepared if needed."""
        res = self.res if res is None else check_res(res)
        if res not in self.roots:
            self.roots[res] = self.source.prepared_root(self.settings(res), self.cache_dir,
                                                        workers=self.prepare_workers, progress=self.progress)
        return self.roots[res]

    def prepare_data(self) -> None:
        self.prepared_root()

    def split_records(self, records: list[dict]) -> dict[str, list[dict]]:
        n = len(records)
        if n == 0:
            raise DataSourceError(f"{self.source.describe()}: no usable item (every mesh failed to prepare?)")
        if any("split" in r for r in records):  # a corpus: each record's own (hash) split
            parts = split_by_field(records)
            if not parts["train"]:
                raise DataSourceError(f"{self.source.describe()}: no item in the training split")
            return {k: v or parts["train"][:1] for k, v in parts.items()}
        if not self.holdout:
            test = records if self.num_test is None else records[: max(1, self.num_test)]
            return {"train": records, "val": records[: max(1, self.num_val)], "test": test}
        if n <= self.num_val + self.num_test:
            raise DataSourceError(f"{self.source.describe()}: {n} items cannot hold out num_val={self.num_val} and "
                                  f"num_test={self.num_test} and still train; lower them or set data.holdout=false")
        test = records[n - self.num_test:] if self.num_test else []
        val = records[n - self.num_test - self.num_val: n - self.num_test]
        return {"train": records[: n - self.num_test - self.num_val], "val": val or records[:1],
                "test": test or records[:1]}

    def _records(self, res: int) -> tuple[Path, dict[str, list[dict]]]:
        root = self.prepared_root(res)
        records = mf.read_manifest(root)
        return root, self.split_records(records if self.limit is None else records[: self.limit])

    def setup(self, stage: str | None = None) -> None:
        root, parts = self._records(self.res)
        if stage == "fit" and parts["train"] and all(r.get("eval_only") for r in parts["train"]):
            raise DataSourceError(f"{self.source.describe()} is for evaluation only (data.source.test_split="
                                  f"{getattr(self.source, 'test_split', '?')!r}, prepare_splits="
                                  f"{getattr(self.source, 'prepare_splits', None)!r}): its training loader would "
                                  "serve held-out items; train on the corpus without them")
        for name, recs in parts.items():
            if name in self.splits:
                self.splits[name].set_records(root, recs)
            else:
                self.splits[name] = MeshDataset(root, recs, self.points, self.num_points, self.eval_points,
                                                repeat=self.repeat if name == "train" else 1, seed=self.seed)

    def set_resolution(self, res: int) -> None:
        """Serve every split at ``res`` from now on (prepared on first use). Loaders already built on
        these data sets pick up the new items at their next epoch."""
        self.res = check_res(res)
        if self.splits:
            self._prepare_in_turn(self.res)
            self.setup()

    def _prepare_in_turn(self, res: int) -> None:
        """Under DDP, local rank 0 prepares a resolution not prepared yet while the other ranks wait, so
        one process writes each cache folder (every rank switches at the same step: the barriers pair)."""
        trainer = getattr(self, "trainer", None)
        if res in self.roots or trainer is None or trainer.world_size == 1:
            return
        if trainer.local_rank != 0:
            trainer.strategy.barrier("topomesh-prepare")
        self.prepared_root(res)
        if trainer.local_rank == 0:
            trainer.strategy.barrier("topomesh-prepare")

    def train_batch(self, ids) -> MeshBatch:
        """The training items ``ids`` (B,) collated at the current resolution (a batch fetched before a
        resolution switch, reloaded)."""
        ds = self._split("train")
        index = {str(r["id"]): i for i, r in enumerate(ds.records)}
        missing = [i for i in ids if i not in index]
        if missing:
            raise KeyError(f"not training items at res {self.res}: {missing}")
        return collate_meshes([ds[index[i]] for i in ids])

    # -- loaders -----------------------------------------------------------------------------------

    def _split(self, name: str) -> MeshDataset:
        if name not in self.splits:
            self.setup()
        return self.splits[name]

    def _world(self) -> tuple[int, int]:
        """(number of ranks, this rank) of the attached trainer; (1, 0) outside one."""
        trainer = getattr(self, "trainer", None)
        if trainer is None:
            return 1, 0
        return int(trainer.world_size), int(trainer.global_rank)

    def _sampler(self, ds: MeshDataset, shuffle: bool, mark_padding: bool = False) -> EpochShuffleSampler:
        world, rank = self._world()
        return EpochShuffleSampler(ds, self.seed, shuffle, num_replicas=world, rank=rank, mark_padding=mark_padding)

    def _loader(self, ds: MeshDataset, batch_size: int, shuffle: bool) -> DataLoader:
        """An evaluation loader: DDP padding repeats are marked, so the metrics count every item once."""
        return DataLoader(ds, batch_size=batch_size, sampler=self._sampler(ds, shuffle, mark_padding=True),
                          num_workers=self.num_workers, collate_fn=collate_meshes,
                          pin_memory=self.pin_memory, persistent_workers=False)

    def _batches_done(self) -> int:
        """Training batches processed so far in the current epoch (0 outside a fit)."""
        trainer = getattr(self, "trainer", None)
        if trainer is None:
            return 0
        return trainer.fit_loop.epoch_loop.batch_progress.current.processed

    def train_dataloader(self) -> DataLoader:
        ds = self._split("train")
        return ResumableLoader(ds, batch_size=self.batch_size, sampler=self._sampler(ds, True),
                               num_workers=self.num_workers, collate_fn=collate_meshes, progress=self._batches_done,
                               pin_memory=self.pin_memory, persistent_workers=self.num_workers > 0)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self._split("val"), self.eval_batch_size, False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self._split("test"), self.eval_batch_size, False)
