"""``LatentFlowModule``: the Lightning module that trains both generator stages on cached latents.

    module = LatentFlowModule(structure={...}, dit={...}, **latent_datamodule.model_kwargs(),
                              optimizer=partial(torch.optim.AdamW, lr=1e-4))

Every training step computes the rectified-flow losses of the structure stage (dense occupancy at
the latent resolution) and of the sparse latent DiT (features on the data's own voxels) on the same
batch, with classifier-free-guidance label dropout, and optimises their weighted sum (the stages
share no parameter, so this is two trainings in one loop). Logged: ``train/loss``,
``train/loss/structure``, ``train/loss/latent``; validation gives the same as ``val/*`` with fixed
noise (comparable across epochs).

Testing samples every class of the test split (as many shapes as it has test items, unless
``test_samples``), decodes them with the VAE the latents came from and writes the evaluation of
``generation.evaluate`` under ``<root>/<test_prefix>/generation``: per class COV, MMD and 1-NNA
against the test shapes, the watertight and sharp-edge fractions, render grids, ``report.md``;
the means are logged as ``test/1nna``, ``test/cov``, ... and per class as ``test/<class>/<metric>``.

At the end of fitting the generator is exported as ``<root>/generator.pt`` (``generation.weights``)
with its model card ``<root>/GENERATOR_CARD.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import lightning as L
import torch

from topomesh.generation.datamodule import LatentBatch
from topomesh.generation.evaluate import REPORTED, Reference, evaluate_generator
from topomesh.generation.generator import STAGE_MODULES, STAGES, GeneratedLatent, LatentGenerator
from topomesh.generation.image_cond import ImageEncoder
from topomesh.generation.sparse_dit import SparseLatentDiT
from topomesh.generation.structure import StructureFlow
from topomesh.generation.weights import CKPT_KEY


class LatentFlowModule(L.LightningModule):
    """Args:
        structure: ``StructureFlow`` arguments (``conf/generator``), num_classes left out.
        dit: ``SparseLatentDiT`` arguments, num_classes and latent_channels left out.
        classes, latent_channels, latent_mean, latent_std, latent_res, res, vae: from the data
            (``LatentDataModule.model_kwargs``).
        optimizer: factory ``optimizer(params=...)``.  scheduler: None or ``scheduler(optimizer=...)``.
        label_dropout: probability of training a step's item unconditionally (classifier-free guidance).
        t_sampling: "logit_normal" or "uniform" training times.
        structure_weight, latent_weight: of the two losses.
        trained_stages: the stages that train ("structure", "latent"); the other's network is frozen
            and its loss not computed in training (for example a new structure stage beside a trained
            feature stage).
        threshold: of the sampled occupancy signal.  min_component, structure_target: ``LatentGenerator``'s.
        image: None, or the ``image_cond.ImageEncoder`` arguments (size, dim, channels) of the image
            conditioning option: every item is then conditioned on the depth image of its reference cloud
            too (``LatentBatch.depth_images``), dropped with probability ``image_dropout`` (default:
            ``label_dropout``).
        sample_steps, sample_cfg, sample_shift: sampling in test.
        test_samples: shapes sampled per class in test (None: as many as its test items).
        test_points: points per shape for the metrics.  test_baseline: also score training shapes
            decoded by the VAE (the reference level).  test_stage2: also score stage 2 alone, features
            sampled on those training shapes' voxel sets (``evaluate_generator``).  render_size: of the
            render tiles.
        seed: base of the per-step seeding.  export: write ``generator.pt`` at the end of fitting.
    """

    def __init__(self, structure: Mapping, dit: Mapping, classes: list[str], latent_channels: int,
                 latent_mean: list[float], latent_std: list[float], latent_res: int, res: int,
                 vae: Mapping | None = None, optimizer: Callable | None = None, scheduler: Callable | None = None,
                 scheduler_interval: str = "step", label_dropout: float = 0.1, t_sampling: str = "logit_normal",
                 structure_weight: float = 1.0, latent_weight: float = 1.0,
                 trained_stages: Sequence[str] = STAGES, threshold: float = 0.0, min_component: int = 0,
                 structure_target: str = "shell", sample_steps: int = 25, sample_cfg: float = 3.0,
                 sample_shift: float = 1.0,
                 test_samples: int | None = None, test_points: int = 2048, test_baseline: bool = True,
                 test_stage2: bool = False, render_size: int = 128, decode_batch_size: int = 16, seed: int = 0,
                 export: bool = True, image: Mapping | None = None, image_dropout: float | None = None):
        super().__init__()
        if not 0.0 <= label_dropout <= 1.0:
            raise ValueError(f"label_dropout must be in [0, 1], got {label_dropout}")
        if scheduler_interval not in ("step", "epoch"):
            raise ValueError(f"scheduler_interval must be 'step' or 'epoch', got {scheduler_interval!r}")
        structure, dit = dict(structure), dict(dit)
        for name, spec, owned in (("structure", structure, ("num_classes",)),
                                  ("dit", dit, ("num_classes", "latent_channels"))):
            clash = [k for k in owned if k in spec]
            if clash:
                raise ValueError(f"model.{name} must not set {clash}: they come from the data")
        n = len(classes)
        encoder = None if not image else ImageEncoder(**dict(image))
        dim = {} if encoder is None else {"image_dim": encoder.dim}
        self.generator = LatentGenerator(StructureFlow(n, **structure, **dim),
                                         SparseLatentDiT(n, int(latent_channels), **dit, **dim), list(classes),
                                         latent_mean, latent_std, int(latent_res), int(res), threshold,
                                         int(min_component), structure_target, encoder)
        if image_dropout is not None and not 0.0 <= image_dropout <= 1.0:
            raise ValueError(f"image_dropout must be in [0, 1], got {image_dropout}")
        self.image_dropout = None if image_dropout is None else float(image_dropout)
        self.vae_identity = dict(vae or {})
        self.optimizer_factory, self.scheduler_factory = optimizer, scheduler
        self.scheduler_interval = scheduler_interval
        self.label_dropout, self.t_sampling = float(label_dropout), t_sampling
        self.structure_weight, self.latent_weight = float(structure_weight), float(latent_weight)
        self.trained_stages = tuple(trained_stages)
        bad = sorted(set(self.trained_stages) - set(STAGES))
        if bad or not self.trained_stages:
            raise ValueError(f"trained_stages must name some of {list(STAGES)}, got {list(trained_stages)}")
        for stage, module in STAGE_MODULES.items():
            if stage not in self.trained_stages:
                getattr(self.generator, module).requires_grad_(False)
        self.sample_steps, self.sample_cfg = int(sample_steps), float(sample_cfg)
        self.sample_shift = float(sample_shift)
        self.test_samples, self.test_points, self.test_baseline = test_samples, int(test_points), bool(test_baseline)
        self.test_stage2 = bool(test_stage2)
        self.render_size, self.decode_batch_size = int(render_size), int(decode_batch_size)
        self.seed, self.export = int(seed), bool(export)
        self.test_prefix = "test"
        self._refs: dict[str, list[Reference]] = {}
        self._trained_res: tuple[int, int] | None = None
        self._vae = None
        # plain containers only, so that checkpoints load with torch.load(weights_only=True)
        self.save_hyperparameters(ignore=["optimizer", "scheduler"])

    # -- training ----------------------------------------------------------------------------------

    def _losses(self, batch: LatentBatch, generator: torch.Generator | None = None,
                stages: Sequence[str] = STAGES) -> dict[str, torch.Tensor]:
        size = self.generator.image_size
        images = None if size is None else batch.depth_images(size).to(batch.labels.device)
        terms = self.generator.losses(batch.coords, batch.feats, batch.labels, batch.latent_res,
                                      label_dropout=self.label_dropout, t_sampling=self.t_sampling,
                                      generator=generator, stages=stages, images=images,
                                      image_dropout=self.image_dropout)
        terms["total"] = self.structure_weight * terms["structure"] + self.latent_weight * terms["latent"]
        return terms

    def on_train_batch_start(self, batch, batch_idx: int) -> None:
        torch.manual_seed(self.seed * 1_000_003 + self.global_step)

    def training_step(self, batch: LatentBatch, batch_idx: int) -> torch.Tensor:
        terms = self._losses(batch, stages=self.trained_stages)
        bs = len(batch)
        self.log("train/loss", terms["total"].detach(), prog_bar=True, batch_size=bs)
        self.log("train/loss/structure", terms["structure"].detach(), batch_size=bs)
        self.log("train/loss/latent", terms["latent"].detach(), batch_size=bs)
        self.log("train/res", float(batch.res), batch_size=bs)
        self._trained_res = (int(batch.res), int(batch.latent_res))
        return terms["total"]

    def validation_step(self, batch: LatentBatch, batch_idx: int) -> None:
        # fixed noise and times per batch: the validation loss is comparable between epochs
        g = torch.Generator().manual_seed(self.seed * 7_919 + batch_idx)
        terms = self._losses(batch, g)
        bs = len(batch)
        self.log("val/loss", terms["total"], batch_size=bs, sync_dist=True)
        self.log("val/loss/structure", terms["structure"], batch_size=bs, sync_dist=True)
        self.log("val/loss/latent", terms["latent"], batch_size=bs, sync_dist=True)

    # -- test: sample, decode, score ---------------------------------------------------------------

    def vae(self):
        """The VAE the latents came from (loaded once, on this module's device), checked by its sha256."""
        if self._vae is None:
            from topomesh.generation.latent_cache import latent_space_mismatch
            from topomesh.pretrained.weights import load_autoencoder

            path = self.vae_identity.get("path")
            model, _ = load_autoencoder(path, self.device)
            bad = latent_space_mismatch(self.vae_identity, model)
            if bad:
                raise ValueError(f"the VAE at {path} is not the one whose latents this generator learnt ({bad})")
            self._vae = model
        return self._vae

    def on_test_epoch_start(self) -> None:
        self._refs = {}
        self._baseline: dict[str, list[GeneratedLatent]] = {}

    def test_step(self, batch: LatentBatch, batch_idx: int) -> None:
        for name, pts, sharp in zip(batch.names, batch.ref_points, batch.sharp_frac.tolist(), strict=True):
            if name is not None:
                self._refs.setdefault(name, []).append(Reference(pts, float(sharp)))

    def _baseline_latents(self) -> dict[str, list[GeneratedLatent]]:
        """Per class, as many training latents as the class has test shapes."""
        dm = getattr(self.trainer, "datamodule", None)
        if dm is None or not hasattr(dm, "splits") or "train" not in dm.splits:
            return {}
        out: dict[str, list[GeneratedLatent]] = {}
        seen: set[str] = set()
        for it in dm.splits["train"].items:
            name = it["label"]
            if name in self._refs and it["id"] not in seen and len(out.get(name, [])) < len(self._refs[name]):
                seen.add(it["id"])
                out.setdefault(name, []).append(GeneratedLatent(it["coords"], it["feats"], name, it["latent_res"]))
        return out

    def on_test_epoch_end(self) -> None:
        if not self._refs:
            return
        folder = Path(self.trainer.default_root_dir) / self.test_prefix / "generation"
        t0 = time.perf_counter()
        train = self._baseline_latents() if self.test_baseline or self.test_stage2 else None
        result = evaluate_generator(self.generator, self.vae(), self._refs, num_samples=self.test_samples,
                                    steps=self.sample_steps, cfg=self.sample_cfg, shift=self.sample_shift,
                                    seed=self.seed, points=self.test_points,
                                    baseline=train if self.test_baseline else None,
                                    structures=train if self.test_stage2 else None,
                                    out_dir=folder if self.trainer.is_global_zero else None,
                                    render_size=self.render_size, decode_batch_size=self.decode_batch_size)
        logged = {f"{self.test_prefix}/{k}": float(v) for k, v in result["mean"].items()
                  if k in REPORTED and not math.isnan(v)}
        for name, m in result["classes"].items():
            logged.update({f"{self.test_prefix}/{name}/{k}": float(v) for k, v in m.items()
                           if k in ("1nna", "cov", "mmd", "watertight") and not math.isnan(v)})
        for part in ("baseline", "stage2"):
            logged.update({f"{self.test_prefix}/{part}/{k}": float(v) for k, v in result.get(f"{part}_mean", {}).items()
                           if k in ("1nna", "cov", "mmd") and not math.isnan(v)})
        logged[f"{self.test_prefix}/seconds"] = time.perf_counter() - t0
        self.log_dict(logged)

    # -- checkpoints and export --------------------------------------------------------------------

    def generator_config(self) -> dict:
        """The weights file's config: the generator's spec (at the resolution trained last) and the VAE."""
        spec = self.generator.spec()
        if self._trained_res is not None:
            spec["res"], spec["latent_res"] = self._trained_res
        vae = {"state_sha256": str(self.vae_identity.get("state_sha256", "")),
               "file": Path(str(self.vae_identity.get("path", ""))).name}
        for key in ("latent_sha256", "decoder_sha256"):
            if self.vae_identity.get(key):
                vae[key] = str(self.vae_identity[key])
        return {"generator": spec, "vae": vae}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint[CKPT_KEY] = self.generator_config()

    def on_fit_end(self) -> None:
        if not self.export or not self.trainer.is_global_zero or not self.vae_identity.get("state_sha256"):
            return
        from topomesh.generation.model_card import write_card
        from topomesh.generation.weights import save_generator

        root = Path(self.trainer.default_root_dir)
        cfg = self.generator_config()
        spec = cfg["generator"]
        self.generator.latent_res, self.generator.res = int(spec["latent_res"]), int(spec["res"])
        train = {"steps": int(self.global_step), "epochs": int(self.current_epoch),
                 "label_dropout": self.label_dropout, "t_sampling": self.t_sampling,
                 "classes": list(self.generator.classes), "res": int(spec["res"]),
                 "latent_res": int(spec["latent_res"])}
        dm = getattr(self.trainer, "datamodule", None)
        if dm is not None and hasattr(dm, "meshes") and "train" in getattr(dm, "splits", {}):
            train["data"] = dm.meshes.source.describe()
            train["train_items"] = len({it["id"] for it in dm.splits["train"].items})
        prov = {"training": train}
        save_generator(root / "generator.pt", self.generator, cfg["vae"], prov)
        write_card(root / "generator.pt", root / "GENERATOR_CARD.md")

    # -- optimisation ------------------------------------------------------------------------------

    def configure_optimizers(self):
        if self.optimizer_factory is None:
            raise ValueError("LatentFlowModule needs an optimizer factory (e.g. partial(torch.optim.AdamW, lr=1e-4))")
        opt = self.optimizer_factory(params=[p for p in self.parameters() if p.requires_grad])
        if self.scheduler_factory is None:
            return opt
        return {"optimizer": opt, "lr_scheduler": {"scheduler": self.scheduler_factory(optimizer=opt),
                                                   "interval": self.scheduler_interval}}
