"""``TopoVAE``: the Lightning module of the Topo-VAE (TopoMesh §3-4), built from ready plugins.

    model = TopoVAE(encoder, latent, decoder, loss=TopoMeshLoss(), optimizer=partial(torch.optim.AdamW, lr=1e-4))

Training encodes each batch's points and normals, decodes with the training-time switches and logs
every loss term as ``train/loss/<term>``. The switches are plain attributes that callbacks may change
between steps (the documented interface for the curriculum callbacks):

    teacher_forcing_ratio  probability that a step takes its topology from the GT occupancy (1: always)
    gt_pruning             keep the GT voxels (widened by ``gt_band``) at every upsampling level
    gt_band                that widening, in voxels at the output resolution

Validation and test decode as at inference (own pruning and topology, latent mean, 2 triangles per
quad) and compare with the GT mesh through ``metrics.MeshMetrics``: ``val/cd``, ``val/f1``,
``val/f1_sharp``, ``val/anc`` (and the rest of ``METRIC_KEYS``), plus ``val/loss``. The first
``num_renders`` validation items are written as ``<root>/val/epoch=E-step=S/<id>.{png,obj,glb}``
(GT | prediction render, predicted mesh) and sent to the loggers that show images or meshes; test
writes every predicted and GT mesh to ``<root>/test/{pred,gt}/<id>.obj`` (an id's ``/`` as ``__``)
for the evaluation report (``test_prefix`` renames ``test`` in the folder and the log keys, for
multi-resolution evaluation). ``<root>`` is the trainer's ``default_root_dir``.

Every training step reseeds torch from ``(seed, global_step)``, so the latent noise of step k is the
same in an uninterrupted and in a resumed run.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path

import lightning as L
import torch
from torchmetrics import MeanMetric

from topomesh.data.collate import MeshBatch
from topomesh.lit.artifacts import file_stem, log_artifacts, render_comparison, save_glb, save_obj
from topomesh.losses import TopoMeshLoss
from topomesh.metrics import METRIC_KEYS, MeshMetrics
from topomesh.models.autoencoder import AutoencoderOutput, MeshAutoencoder
from topomesh.models.compile import compile_dense_parts
from topomesh.models.sparse.conv import set_sparse_conv_impl
from topomesh.pretrained.closing import close_decoded
from topomesh.render import png_bytes

NETWORK_PARTS = ("encoder", "latent", "decoder")
LOGGED_METRICS = ("cd", "cd_l2", "f1", "f1_sharp", "anc", "precision", "recall", "accuracy", "completeness",
                  "num_meshes")  # num_meshes: how many meshes the means are over (all ranks)


def freeze_parts(net: MeshAutoencoder, parts: Sequence[str]) -> tuple[str, ...]:
    """Stop the gradients of the named parts of ``net`` (``NETWORK_PARTS``); returns them as a tuple."""
    parts = tuple(str(p) for p in (parts or ()))
    bad = [p for p in parts if p not in NETWORK_PARTS]
    if bad:
        raise ValueError(f"frozen: unknown network parts {bad}; choose from {list(NETWORK_PARTS)}")
    if set(parts) == set(NETWORK_PARTS):
        raise ValueError("frozen: every network part is frozen; nothing would train")
    for p in parts:
        getattr(net, p).requires_grad_(False)
    return parts


def part_param_groups(net: MeshAutoencoder, lr: float, lr_scale: Mapping[str, float]) -> list[dict]:
    """One optimizer parameter group per network part that trains, at ``lr`` times its ``lr_scale``
    (1 where unnamed). A scheduler then scales each group from its own starting rate."""
    scale = {str(k): float(v) for k, v in dict(lr_scale or {}).items()}
    bad = [p for p in scale if p not in NETWORK_PARTS]
    if bad:
        raise ValueError(f"lr_scale: unknown network parts {bad}; choose from {list(NETWORK_PARTS)}")
    if any(not v > 0 for v in scale.values()):
        raise ValueError(f"lr_scale: each scale must be > 0 (freeze a part with frozen=[...]), got {scale}")
    groups = []
    for part in NETWORK_PARTS:
        params = [p for p in getattr(net, part).parameters() if p.requires_grad]
        if params:
            groups.append({"params": params, "lr": lr * scale.get(part, 1.0), "name": part})
    return groups


class TopoVAE(L.LightningModule):
    """Args:
        encoder, latent, decoder: the network parts (``MeshAutoencoder`` checks that they fit).
        loss: a ``TopoMeshLoss`` (its weights come from ``conf/loss``).
        optimizer: a factory ``optimizer(params=...)``, e.g. ``functools.partial(torch.optim.AdamW, lr=1e-4)``.
        scheduler: None, or a factory ``scheduler(optimizer=...)``; stepped every ``scheduler_interval``.
        teacher_forcing_ratio, gt_pruning, gt_band: training switches (module docstring).
        metrics: keyword arguments of ``metrics.MetricSettings`` for validation and test.
        num_renders: validation items rendered and exported per validation run.  render_size: pixels.
        export_glb: also write GLB files (wandb's interactive 3D view).
        seed: base of the per-step seeding.
        sparse_conv_impl: 'gather_gemm' (one gather and GEMM per layer) or 'per_offset' (one per
            kernel offset, the earlier path); see ``models.sparse.conv``.
        batched_extraction: decode and score all grids of a batch at once (``models.tiling``) instead
            of one by one (where the loss has a tiled form: ``TopoMeshLoss.supports_tiled``).
        compile: ``torch.compile`` the dense MLPs (``models.compile``; first steps are slow).
        frozen: network parts kept fixed (``"encoder"``, ``"latent"``, ``"decoder"``): left out of the
            optimizer and of autograd. Freezing encoder and latent fine-tunes the decoder alone and keeps
            the latent space, so a generator trained on the latents still fits (``latent_cache.latent_space_digest``).
        lr_scale: per-part multipliers of the optimizer's learning rate, e.g. ``{"decoder": 0.1}``: a
            whole-model fine-tune that moves a trained decoder more gently than the encoder. A
            scheduler moves each part's rate from its own start, but an absolute floor
            (CosineAnnealingLR's ``eta_min``) is shared: every part ends at that same rate.
        close_holes: validation and test score (and export) each decoded mesh with the holes closed
            where the pruning dropped a cell of a crossing edge (``pretrained.closing``: watertight, what
            ``topomesh-reconstruct`` writes); False: the decoder's mesh as it is, open there.
    Mixed precision comes from the trainer (``trainer.precision=bf16-mixed``): autocast then covers
    the network, while the decoder's mesh extraction and the losses run in float32.
    """

    def __init__(self, encoder, latent, decoder, loss: TopoMeshLoss | None = None,
                 optimizer: Callable | None = None, scheduler: Callable | None = None,
                 scheduler_interval: str = "step", teacher_forcing_ratio: float = 1.0, gt_pruning: bool = True,
                 gt_band: int = 0, metrics: Mapping | None = None, num_renders: int = 2, render_size: int = 256,
                 export_glb: bool = True, seed: int = 0, sparse_conv_impl: str = "gather_gemm",
                 batched_extraction: bool = True, compile: bool = False, frozen: Sequence[str] = (),
                 close_holes: bool = False, lr_scale: Mapping[str, float] | None = None):
        super().__init__()
        # plain containers only, so that checkpoints load with torch.load(weights_only=True)
        metrics = {str(k): v for k, v in dict(metrics or {}).items()}
        frozen = [str(p) for p in (frozen or ())]
        lr_scale = {str(k): float(v) for k, v in dict(lr_scale or {}).items()}
        if not 0.0 <= teacher_forcing_ratio <= 1.0:
            raise ValueError(f"teacher_forcing_ratio must be in [0, 1], got {teacher_forcing_ratio}")
        if scheduler_interval not in ("step", "epoch"):
            raise ValueError(f"scheduler_interval must be 'step' or 'epoch', got {scheduler_interval!r}")
        self.net = MeshAutoencoder(encoder, latent, decoder)
        self.frozen = freeze_parts(self.net, frozen)
        self.lr_scale = lr_scale
        part_param_groups(self.net, 1.0, lr_scale)  # check the names now, not at the first step
        self.loss = loss if loss is not None else TopoMeshLoss()
        set_sparse_conv_impl(self.net, sparse_conv_impl)
        # a loss scored per shape (the render ablation) would only extract every batch twice
        self.net.decoder.batched_extraction = bool(batched_extraction) and self.loss.supports_tiled
        if compile:
            compile_dense_parts(self.net)
        self.optimizer_factory = optimizer
        self.scheduler_factory, self.scheduler_interval = scheduler, scheduler_interval
        self.teacher_forcing_ratio, self.gt_pruning, self.gt_band = float(teacher_forcing_ratio), gt_pruning, gt_band
        self.metric_settings = metrics
        self.val_metrics = MeshMetrics(**self.metric_settings)
        self.test_metrics = MeshMetrics(**self.metric_settings)
        # eval loss means as metrics (sums over the ranks), so that DDP padding repeats can be left out
        self.val_loss_mean, self.test_loss_mean = MeanMetric(), MeanMetric()
        self.num_renders, self.render_size, self.export_glb, self.seed = num_renders, render_size, export_glb, seed
        self.close_holes = bool(close_holes)
        self._renders: list[tuple[str, tuple, tuple]] = []
        # log-key prefix and export folder of the test step; multi-resolution evaluation sets
        # ``test_res<r>`` for each resolution it decodes at
        self.test_prefix = "test"
        self.save_hyperparameters(ignore=["encoder", "latent", "decoder", "loss", "optimizer", "scheduler"])

    # -- forward -----------------------------------------------------------------------------------

    def forward(self, batch: MeshBatch, *, teacher_forcing: bool = False, gt_pruning: bool = False,
                training_mesh: bool | None = None, sample: bool | None = None) -> AutoencoderOutput:
        gts = batch.gts if (teacher_forcing or gt_pruning) else None
        return self.net(batch.points, batch.normals, batch.batch, gts=gts, teacher_forcing=teacher_forcing,
                        gt_pruning=gt_pruning, gt_band=self.gt_band, sample=sample, training_mesh=training_mesh,
                        res=batch.res)

    def teacher_forcing_now(self) -> bool:
        """Draw this step's teacher-forcing switch from ``teacher_forcing_ratio``."""
        r = self.teacher_forcing_ratio
        if r >= 1.0:
            return True
        if r <= 0.0:
            return False
        return bool(torch.rand(()) < r)

    def on_train_batch_start(self, batch, batch_idx: int) -> None:
        torch.manual_seed(self.seed * 1_000_003 + self.global_step)

    def training_step(self, batch: MeshBatch, batch_idx: int) -> torch.Tensor:
        tf = self.teacher_forcing_now()
        out = self(batch, teacher_forcing=tf, gt_pruning=self.gt_pruning)
        total, terms = self.loss(out.decoded, batch.gts, out.latent.kl())
        bs = len(batch)
        self.log("train/loss", total.detach(), prog_bar=True, batch_size=bs)
        self.log_dict({f"train/loss/{k}": v.detach() for k, v in terms.items()}, batch_size=bs)
        self.log("train/teacher_forcing", float(tf), batch_size=bs)
        self.log("train/teacher_forcing_ratio", self.teacher_forcing_ratio, batch_size=bs)
        self.log("train/gt_pruning", float(self.gt_pruning), batch_size=bs)
        self.log("train/res", float(batch.res), batch_size=bs)
        return total

    # -- evaluation --------------------------------------------------------------------------------

    def _eval_step(self, batch: MeshBatch, stage: str, metric: MeshMetrics):
        # DDP padding repeats (items another rank scores) are dropped before the forward pass, so
        # they weigh on neither the loss nor the metrics, whatever the eval batch size
        batch = batch.without_padding()
        if not len(batch):
            return []
        out = self(batch, sample=False, training_mesh=False)
        total, _ = self.loss(out.decoded, batch.gts, out.latent.kl())
        self._loss_mean(metric).update(total.detach(), weight=len(batch))
        pairs = []
        for shape, gt, item in zip(out.decoded.shapes, batch.gts, batch.ids, strict=True):
            gm = gt.to_mesh()
            if self.close_holes:
                closed = close_decoded(shape.grid, shape.occ, shape.mesh)[0].to_mesh()
                pred = (closed.verts, closed.faces)
            else:
                pred = (shape.mesh.verts.detach(), shape.mesh.faces)
            metric.update(pred[0], pred[1], gm.verts, gm.faces)
            # exports in the input mesh's coordinates (a similarity of grid units: the metrics, which
            # normalise by the GT's bounding box, are the same in either frame)
            pairs.append((item, (gt.to_world(gm.verts), gm.faces), (gt.to_world(pred[0]), pred[1])))
        return pairs

    def _loss_mean(self, metric: MeshMetrics) -> MeanMetric:
        return self.val_loss_mean if metric is self.val_metrics else self.test_loss_mean

    def _log_metrics(self, stage: str, metric: MeshMetrics) -> dict[str, float]:
        values = metric.compute()
        metric.reset()
        logged = {f"{stage}/{k}": float(values[k]) for k in LOGGED_METRICS if k in values}
        loss = self._loss_mean(metric)
        logged[f"{stage}/loss"] = float(loss.compute())
        loss.reset()
        # compute() has already reduced the sums over the DDP ranks, so every rank holds the same values;
        # sync_dist averages equal numbers (a no-op on one process) and keeps the logger connector in step
        self.log_dict(logged, sync_dist=True)
        return logged

    def on_validation_epoch_start(self) -> None:
        self._renders = []

    def validation_step(self, batch: MeshBatch, batch_idx: int) -> None:
        for item, gt, pred in self._eval_step(batch, "val", self.val_metrics):
            if len(self._renders) < self.num_renders:
                self._renders.append((item, tuple(t.cpu() for t in gt), tuple(t.cpu() for t in pred)))

    def on_validation_epoch_end(self) -> None:
        self._log_metrics("val", self.val_metrics)
        if self.trainer.sanity_checking or not self._renders or not self.trainer.is_global_zero:
            return
        folder = self.root_dir / "val" / f"epoch={self.current_epoch}-step={self.global_step}"
        folder.mkdir(parents=True, exist_ok=True)
        for item, gt, pred in self._renders:
            stem = file_stem(item)
            png = folder / f"{stem}.png"
            png.write_bytes(png_bytes(render_comparison(gt, pred, self.render_size)))
            save_obj(folder / f"{stem}.obj", *pred)
            glb = save_glb(folder / f"{stem}.glb", *pred) if self.export_glb and pred[1].shape[0] else None
            log_artifacts(self.loggers, f"val/{item}", png, glb, step=self.global_step,
                          caption=f"{item}: GT | prediction, step {self.global_step}")
        self._renders = []

    def test_step(self, batch: MeshBatch, batch_idx: int) -> None:
        root = self.root_dir / self.test_prefix
        for item, gt, pred in self._eval_step(batch, self.test_prefix, self.test_metrics):
            save_obj(root / "pred" / f"{file_stem(item)}.obj", *pred)
            save_obj(root / "gt" / f"{file_stem(item)}.obj", *gt)

    def on_test_epoch_end(self) -> None:
        self._log_metrics(self.test_prefix, self.test_metrics)

    @property
    def root_dir(self) -> Path:
        return Path(self.trainer.default_root_dir)

    # -- optimisation ------------------------------------------------------------------------------

    def configure_optimizers(self):
        if self.optimizer_factory is None:
            raise ValueError("TopoVAE needs an optimizer factory (e.g. functools.partial(torch.optim.AdamW, lr=1e-4))")
        if self.lr_scale:
            base_lr = self.optimizer_factory.keywords.get("lr") if isinstance(self.optimizer_factory, partial) else None
            if base_lr is None:
                raise ValueError("lr_scale needs an optimizer factory with its lr, e.g. partial(AdamW, lr=1e-4)")
            opt = self.optimizer_factory(params=part_param_groups(self.net, float(base_lr), self.lr_scale))
        else:
            opt = self.optimizer_factory(params=[p for p in self.parameters() if p.requires_grad])
        if self.scheduler_factory is None:
            return opt
        return {"optimizer": opt, "lr_scheduler": {"scheduler": self.scheduler_factory(optimizer=opt),
                                                   "interval": self.scheduler_interval}}


__all__ = ["LOGGED_METRICS", "METRIC_KEYS", "NETWORK_PARTS", "TopoVAE", "freeze_parts", "part_param_groups"]
