"""``LatentDataModule``: the latents of a mesh data module's items, encoded once by a Topo-VAE.

    dm = LatentDataModule(MeshDataModule(source, res=64, points="samples", ...), vae=None)   # shipped VAE
    dm.prepare_data(); dm.setup("fit")
    kwargs = dm.model_kwargs()     # classes, latent statistics, resolutions, the VAE's identity
    batch = next(iter(dm.train_dataloader()))                                 # LatentBatch

The mesh data module supplies the items, their preparation (remesh cache) and their splits (a
corpus' hash splits, or the held-out tail); this module encodes every item of every split into the
latent cache (``latent_cache``; resumable, keyed by the VAE and the data settings) and serves them.
The VAE should meet the items as it met its training shapes, so the mesh data module's encoder
input settings (``points``, ``num_points``, ``seed``) should be the VAE's (``info.data``).

Classes are the labels of the training split, procedural families first in
``data.procedural.FAMILIES`` order, then the others sorted; items without a label train the
unconditional model only. ``set_resolution`` serves the same items encoded from another grid
resolution (the progressive curriculum), so its hook is the same as ``MeshDataModule``'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader, Dataset

from topomesh.data import manifest as mf
from topomesh.data.datamodule import EpochShuffleSampler, MeshDataModule, ResumableLoader
from topomesh.data.procedural import FAMILIES
from topomesh.data.sources import DataSourceError
from topomesh.generation.image_cond import depth_images
from topomesh.generation.latent_cache import (
    EncodeSettings,
    cache_identity,
    encode_items,
    latent_cache_dir,
    read_item,
    vae_identity,
)
from topomesh.utils.resolution import check_resolution

SPLITS = ("train", "val", "test")


@dataclass
class LatentBatch:
    """A batch of latents.

    Attributes:
        ids: item ids (B).  labels: (B,) int64 class labels (``num_classes`` = none).
        coords: (N, 4) int64 (batch, x, y, z) latent voxels.  feats: (N, C) latent means.
        latent_res: R of the latent grid.  res: the grid resolution the latents were encoded from.
        ref_points: per item, the (P, 3) reference cloud of its ground-truth surface in [-1, 1]³.
        sharp_frac: (B,) the ground truth's sharp-edge fractions.  names: class names (None: no label).
    """

    ids: list[str]
    labels: torch.Tensor
    coords: torch.Tensor
    feats: torch.Tensor
    latent_res: int
    res: int
    ref_points: list[torch.Tensor] = field(default_factory=list)
    sharp_frac: torch.Tensor | None = None
    names: list[str | None] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.ids)

    def depth_images(self, size: int) -> torch.Tensor:
        """(B, 1, size, size) depth images of the items' reference clouds (``image_cond.depth_image``),
        on the CPU: the conditioning images of the image option."""
        if len(self.ref_points) != len(self.ids):
            raise ValueError("this batch carries no reference clouds to draw the depth images from")
        return depth_images(self.ref_points, size)

    def to(self, device, non_blocking: bool = False) -> LatentBatch:
        return LatentBatch(self.ids, self.labels.to(device, non_blocking=non_blocking),
                           self.coords.to(device, non_blocking=non_blocking),
                           self.feats.to(device, non_blocking=non_blocking), self.latent_res, self.res,
                           self.ref_points, self.sharp_frac, self.names)


def collate_latents(items: list[dict]) -> LatentBatch:
    """Cached items (``LatentDataset`` entries) -> ``LatentBatch``."""
    if not items:
        raise ValueError("cannot collate an empty batch")
    ress = {(it["latent_res"], it["res"]) for it in items}
    if len(ress) != 1:
        raise ValueError(f"items of one resolution expected, got {sorted(ress)}")
    latent_res, res = ress.pop()
    coords = torch.cat([torch.cat((torch.full_like(it["coords"][:, :1], b), it["coords"]), dim=1)
                        for b, it in enumerate(items)])
    return LatentBatch([it["id"] for it in items], torch.tensor([it["label_id"] for it in items], dtype=torch.long),
                       coords, torch.cat([it["feats"] for it in items]), latent_res, res,
                       [it["ref_points"] for it in items], torch.tensor([it["sharp_frac"] for it in items]),
                       [it["label"] for it in items])


class LatentDataset(Dataset):
    """In-memory cached items of one split (each repeated ``repeat`` times per epoch)."""

    def __init__(self, items: list[dict], repeat: int = 1):
        self.items, self.repeat = list(items), int(repeat)

    def __len__(self) -> int:
        return len(self.items) * self.repeat

    def __getitem__(self, idx: int) -> dict:
        if not 0 <= idx < len(self):
            raise IndexError(idx)
        return self.items[idx % len(self.items)]


def order_classes(labels) -> list[str]:
    """Distinct labels (None left out): procedural families in ``FAMILIES`` order, then the rest sorted."""
    found = {str(x) for x in labels if x is not None}
    fam = [f for f in FAMILIES if f in found]
    return fam + sorted(found - set(fam))


class LatentDataModule(L.LightningDataModule):
    """Args:
        meshes: the ``MeshDataModule`` whose items are encoded (its source, res, splits, remesher).
        vae: the VAE weights (a ``topomesh.pretrained`` weights file; None: the shipped one).
        cache_dir: where the latent cache goes (``<cache_dir>/latents/...``).
        batch_size, eval_batch_size, num_workers: of the loaders.
        ref_points: points of each item's reference cloud (generation metrics).
        encode_batch_size: items per encoder pass.  device: where the VAE encodes ("cpu", "cuda").
        repeat: training items per epoch = repeat x training set.
        classes: the class names in label order; None: from the training split (module docstring).
        limit: use at most the first ``limit`` items (by id) of the mesh data; None: ``meshes.limit``.
        seed: shuffling seed.  progress: a progress bar while encoding.
    """

    def __init__(self, meshes: MeshDataModule, vae: str | None = None, cache_dir: str = "cache", batch_size: int = 16,
                 eval_batch_size: int = 16, num_workers: int = 0, ref_points: int = 2048, encode_batch_size: int = 8,
                 device: str = "cpu", repeat: int = 1, classes: list[str] | None = None, limit: int | None = None,
                 seed: int = 0, progress: bool = True):
        super().__init__()
        if not isinstance(meshes, MeshDataModule):
            raise DataSourceError(f"data.meshes must be a MeshDataModule, got {type(meshes).__name__}")
        for name, v in (("batch_size", batch_size), ("eval_batch_size", eval_batch_size), ("repeat", repeat),
                        ("ref_points", ref_points), ("encode_batch_size", encode_batch_size)):
            if v < 1:
                raise ValueError(f"data.{name} must be >= 1, got {v}")
        if limit is not None and limit < 1:
            raise ValueError(f"data.limit must be >= 1 or null, got {limit}")
        self.meshes, self.vae_path = meshes, (None if vae is None else str(vae))
        self.cache_dir = Path(cache_dir)
        self.batch_size, self.eval_batch_size, self.num_workers = batch_size, eval_batch_size, num_workers
        self.ref_points, self.encode_batch_size, self.device = ref_points, encode_batch_size, device
        self.repeat, self.seed, self.progress = repeat, seed, progress
        self.limit = meshes.limit if limit is None else int(limit)
        self.fixed_classes = None if classes is None else [str(c) for c in classes]
        self.classes: list[str] | None = None
        self.splits: dict[str, LatentDataset] = {}
        self.folders: dict[int, Path] = {}
        self._vae = None
        self._vae_id: dict | None = None
        self._parts: dict[int, dict[str, list[dict]]] = {}

    # -- the VAE and the cache ---------------------------------------------------------------------

    @property
    def res(self) -> int:
        return self.meshes.res

    def vae(self):
        """(model, WeightsInfo) of the VAE, loaded once."""
        if self._vae is None:
            from topomesh.pretrained.weights import load_autoencoder

            self._vae = load_autoencoder(self.vae_path, self.device)
            self._vae_id = vae_identity(self._vae[0], self._vae[1].path)
        return self._vae

    def encode_settings(self) -> EncodeSettings:
        m = self.meshes
        return EncodeSettings(points=m.points, num_points=m.num_points, seed=m.seed, ref_points=self.ref_points)

    def _split_records(self, res: int) -> tuple[Path, dict[str, list[dict]]]:
        if res not in self._parts:
            root = self.meshes.prepared_root(res)
            records = mf.read_manifest(root)
            if self.limit is not None:
                records = records[: self.limit]
            self._parts[res] = (root, self.meshes.split_records(records))
        return self._parts[res]

    def cache_folder(self, res: int | None = None) -> Path:
        """The latent cache folder at ``res`` (default: the current resolution), encoded if needed."""
        res = self.res if res is None else check_resolution(res, "data.res")
        if res not in self.folders:
            root, parts = self._split_records(res)
            vae, _ = self.vae()
            settings = self.encode_settings()
            identity = cache_identity(self._vae_id["latent_sha256"], root, settings)
            folder = latent_cache_dir(self.cache_dir, identity)
            unique = list({str(r["id"]): r for recs in parts.values() for r in recs}.values())
            encode_items(vae, root, unique, folder, settings, identity=identity, batch_size=self.encode_batch_size,
                         progress=self.progress)
            self.folders[res] = folder
        return self.folders[res]

    def prepare_data(self) -> None:
        self.cache_folder()

    # -- splits ------------------------------------------------------------------------------------

    def setup(self, stage: str | None = None) -> None:
        folder = self.cache_folder()
        _, parts = self._split_records(self.res)
        loaded = {s: [read_item(folder, str(r["id"])) for r in recs] for s, recs in parts.items()}
        if self.classes is None:
            self.classes = self.fixed_classes or order_classes(it["label"] for it in loaded["train"])
        index = {c: i for i, c in enumerate(self.classes)}
        for items in loaded.values():
            for it in items:
                it["label_id"] = index.get(it["label"], len(self.classes))
        for s in SPLITS:
            self.splits[s] = LatentDataset(loaded[s], self.repeat if s == "train" else 1)

    def set_resolution(self, res: int) -> None:
        """Serve every split from the latents encoded at grid resolution ``res`` from now on."""
        self.meshes.set_resolution(res)
        if self.splits:
            self.setup()

    def _split(self, name: str) -> LatentDataset:
        if name not in self.splits:
            self.setup()
        return self.splits[name]

    def latent_stats(self) -> tuple[list[float], list[float]]:
        """Per-channel mean and standard deviation of the training latents' voxels."""
        feats = torch.cat([it["feats"] for it in self._split("train").items])
        if feats.shape[0] < 2:
            raise DataSourceError("the training split has fewer than two latent voxels; cannot standardise")
        std = feats.std(dim=0).clamp(min=1e-6)
        return [float(v) for v in feats.mean(dim=0)], [float(v) for v in std]

    def model_kwargs(self) -> dict:
        """What the generator module needs from the data: classes, latent width, statistics and
        resolutions, and the VAE's identity (``latent_cache.vae_identity``)."""
        train = self._split("train")
        first = train.items[0]
        mean, std = self.latent_stats()
        self.vae()
        return {"classes": list(self.classes), "latent_channels": int(first["feats"].shape[1]),
                "latent_mean": mean, "latent_std": std, "latent_res": int(first["latent_res"]),
                "res": int(first["res"]), "vae": dict(self._vae_id)}

    def train_batch(self, ids) -> LatentBatch:
        """The training items ``ids`` collated at the current resolution (the curriculum's reload)."""
        ds = self._split("train")
        index = {str(it["id"]): it for it in ds.items}
        missing = [i for i in ids if i not in index]
        if missing:
            raise KeyError(f"not training items at res {self.res}: {missing}")
        return collate_latents([index[i] for i in ids])

    # -- loaders -----------------------------------------------------------------------------------

    def _batches_done(self) -> int:
        trainer = getattr(self, "trainer", None)
        if trainer is None:
            return 0
        return trainer.fit_loop.epoch_loop.batch_progress.current.processed

    def _sampler(self, ds: Dataset, shuffle: bool) -> EpochShuffleSampler:
        trainer = getattr(self, "trainer", None)
        world, rank = (1, 0) if trainer is None else (int(trainer.world_size), int(trainer.global_rank))
        return EpochShuffleSampler(ds, self.seed, shuffle, num_replicas=world, rank=rank)

    def train_dataloader(self) -> DataLoader:
        ds = self._split("train")
        return ResumableLoader(ds, batch_size=self.batch_size, sampler=self._sampler(ds, True),
                               num_workers=self.num_workers, collate_fn=collate_latents, progress=self._batches_done,
                               persistent_workers=self.num_workers > 0)

    def _loader(self, name: str) -> DataLoader:
        ds = self._split(name)
        return DataLoader(ds, batch_size=self.eval_batch_size, sampler=self._sampler(ds, False),
                          num_workers=self.num_workers, collate_fn=collate_latents)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val")

    def test_dataloader(self) -> DataLoader:
        return self._loader("test")
