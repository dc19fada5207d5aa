"""The two-stage latent generator: structure (which voxels) then features (their latents).

    gen = LatentGenerator(StructureFlow(4), SparseLatentDiT(4, 8), classes, mean, std, latent_res=16, res=64)
    losses = gen.losses(coords, feats, labels, latent_res=16)          # training (both stages)
    samples = gen.sample(8, "spur_gear", steps=25, cfg=3.0, seed=0)     # [GeneratedLatent, ...]

Latent features are standardised per channel with the training set's statistics (``latent_mean``,
``latent_std``) before the flow sees them, and mapped back after sampling, so that the flow's data
have roughly unit scale whatever VAE produced them. Classifier-free guidance: labels are replaced by
the "no class" label with probability ``label_dropout`` in training; sampling with ``cfg`` != 1 runs
the conditional and the unconditional pass as one batch and mixes their velocities.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn

from topomesh.generation import flow
from topomesh.generation.image_cond import ImageEncoder
from topomesh.generation.sparse_dit import SparseLatentDiT
from topomesh.generation.structure import (
    StructureFlow,
    check_target,
    drop_small_components,
    occupancy_grid,
    occupancy_signal,
    signal_to_coords,
    structure_occupancy,
    structure_volume,
)
from topomesh.models.sparse.tensor import SparseVoxelTensor

# the two stages, by the names their losses are logged under; the networks are ``structure`` and ``dit``
STAGES = ("structure", "latent")
STAGE_MODULES = {"structure": "structure", "latent": "dit"}


class UnknownClassError(ValueError):
    """A class name that the generator was not trained on (the message lists the known ones)."""


@dataclass
class GeneratedLatent:
    """One sampled latent (CPU): coords (N, 3) int64 in [0, latent_res), feats (N, C) float32 in the
    VAE's latent scale, its class label (None: unconditional) and the latent resolution."""

    coords: torch.Tensor
    feats: torch.Tensor
    label: str | None
    latent_res: int

    @property
    def num_voxels(self) -> int:
        return int(self.coords.shape[0])


class LatentGenerator(nn.Module):
    """Args:
        structure: stage 1 (``StructureFlow``).  dit: stage 2 (``SparseLatentDiT``); both with
            ``num_classes == len(classes)``.
        classes: the class names, in label order.
        latent_mean, latent_std: (C,) per-channel statistics of the training latents.
        latent_res: the latent grid resolution sampled by default.  res: the VAE grid resolution of it.
        threshold: of the sampled occupancy signal (0: the midpoint of -1 / +1).
        min_component: sampled structures lose their 26-connected components of fewer voxels than this
            (stray voxels the decoder would turn into floating specks; 0: keep everything).
        structure_target: what stage 1 models, ``"shell"`` (the latent voxels themselves) or ``"solid"``
            (the shell with its enclosed cavity filled, ``structure.fill_enclosed``; a sample's voxels are
            its boundary layer, ``structure.solid_shell``, which has no gaps in its walls).
        image_encoder: the option of image conditioning (``image_cond.ImageEncoder``; None: none). Both
            networks then take its features (``image_dim`` = its ``dim``); an item without an image
            gets zero features, the "no image" condition, as in classifier-free guidance.
    """

    def __init__(self, structure: StructureFlow, dit: SparseLatentDiT, classes: Sequence[str],
                 latent_mean: Sequence[float], latent_std: Sequence[float], latent_res: int, res: int,
                 threshold: float = 0.0, min_component: int = 0, structure_target: str = "shell",
                 image_encoder: ImageEncoder | None = None):
        super().__init__()
        if min_component < 0:
            raise ValueError(f"min_component must be >= 0, got {min_component}")
        self.structure_target = check_target(structure_target)
        classes = [str(c) for c in classes]
        if len(set(classes)) != len(classes):
            raise ValueError(f"class names must be unique, got {classes}")
        image_dim = 0 if image_encoder is None else image_encoder.dim
        for name, net in (("structure", structure), ("dit", dit)):
            if net.cond.num_classes != len(classes):
                raise ValueError(f"the {name} network has {net.cond.num_classes} classes, the generator "
                                 f"{len(classes)}")
            if net.cond.image_dim != image_dim:
                raise ValueError(f"the {name} network takes image features of width {net.cond.image_dim}, "
                                 f"the generator's image encoder gives {image_dim}")
        mean = torch.as_tensor(latent_mean, dtype=torch.float32)
        std = torch.as_tensor(latent_std, dtype=torch.float32)
        if mean.shape != (dit.latent_channels,) or std.shape != mean.shape or not bool((std > 0).all()):
            raise ValueError(f"latent_mean and latent_std must be ({dit.latent_channels},) with std > 0")
        structure.check_res(latent_res)
        self.structure, self.dit, self.classes = structure, dit, classes
        self.image_encoder = image_encoder
        self.latent_res, self.res, self.threshold = int(latent_res), int(res), float(threshold)
        self.min_component = int(min_component)
        self.register_buffer("latent_mean", mean)
        self.register_buffer("latent_std", std)

    # -- labels and scaling ------------------------------------------------------------------------

    @property
    def null_label(self) -> int:
        return len(self.classes)

    @property
    def latent_channels(self) -> int:
        return self.dit.latent_channels

    def label_id(self, name: str | None) -> int:
        """The label of a class name; None -> the unconditional label."""
        if name is None:
            return self.null_label
        if name not in self.classes:
            raise UnknownClassError(f"unknown class {name!r}; known classes: {', '.join(self.classes) or '(none)'}")
        return self.classes.index(name)

    @property
    def image_size(self) -> int | None:
        """The side of the conditioning images (``image_cond.depth_image``), None without image conditioning."""
        return None if self.image_encoder is None else self.image_encoder.size

    def image_features(self, images: torch.Tensor | None, count: int) -> torch.Tensor | None:
        """(B, image_dim) features of (B, 1, S, S) images for ``count`` items; None for no images."""
        if images is None:
            return None
        if self.image_encoder is None:
            raise ValueError("this generator was trained without image conditioning: pass no images")
        if images.shape[0] != count:
            raise ValueError(f"need one image per item ({count}), got {images.shape[0]}")
        return self.image_encoder(images.to(self.latent_mean.device))

    def normalize(self, feats: torch.Tensor) -> torch.Tensor:
        return (feats - self.latent_mean) / self.latent_std

    def denormalize(self, feats: torch.Tensor) -> torch.Tensor:
        return feats * self.latent_std + self.latent_mean

    # -- training ----------------------------------------------------------------------------------

    def drop_labels(self, labels: torch.Tensor, p: float, generator: torch.Generator | None = None) -> torch.Tensor:
        """Labels with a fraction ``p`` replaced by the unconditional label (classifier-free guidance)."""
        if p <= 0:
            return labels
        u = torch.rand(labels.shape, generator=generator) if generator is not None else torch.rand(labels.shape)
        return torch.where(u.to(labels.device) < p, torch.full_like(labels, self.null_label), labels)

    def losses(self, coords: torch.Tensor, feats: torch.Tensor, labels: torch.Tensor, latent_res: int, *,
               label_dropout: float = 0.1, t_sampling: str = "logit_normal",
               generator: torch.Generator | None = None,
               stages: Sequence[str] = STAGES, images: torch.Tensor | None = None,
               image_dropout: float | None = None) -> dict[str, torch.Tensor]:
        """Flow-matching losses of both stages on a batch of latents.

        Args:
            coords: (N, 4) int64 (batch, x, y, z) latent voxels.  feats: (N, C) latent means (VAE scale).
            labels: (B,) int64 class labels (``null_label`` for unlabelled items).
            latent_res: R of the latent grid.
            stages: the stages whose loss is computed; a stage left out gets a zero loss and no forward pass.
            images: (B, 1, S, S) conditioning images (image conditioning only), or None.
            image_dropout: probability of an item's image being dropped (zero features), drawn apart
                from the label's; default ``label_dropout``.
        Returns:
            {"structure": scalar, "latent": scalar}.
        """
        bad = sorted(set(stages) - set(STAGES))
        if bad:
            raise ValueError(f"unknown generator stages {bad}; the stages are {list(STAGES)}")
        b, dev = labels.shape[0], labels.device
        lab = self.drop_labels(labels, label_dropout, generator)
        img = self.image_features(images, b)
        if img is not None:
            p = label_dropout if image_dropout is None else float(image_dropout)
            u = torch.rand((b,), generator=generator) if generator is not None else torch.rand((b,))
            img = img * (u.to(dev) >= p).to(img.dtype)[:, None]
        zero = torch.zeros((), device=dev)
        # the random draws happen for both stages either way, so a stage's noise does not depend on the other
        x0 = occupancy_signal(structure_volume(occupancy_grid(coords, b, latent_res), self.structure_target))
        t = flow.sample_t(b, dev, t_sampling, generator=generator)
        eps = flow.randn(x0.shape, generator, dev)
        structure = flow.flow_matching_loss(lambda x, tt: self.structure(x, tt, lab, img), x0, t, eps) \
            if "structure" in stages else zero
        z = SparseVoxelTensor(coords, self.normalize(feats.float()), latent_res, b, validate=False)
        tz = flow.sample_t(b, dev, t_sampling, generator=generator)
        eps_z = flow.randn(z.feats.shape, generator, dev)
        latent = flow.flow_matching_loss(lambda f, tt: self.dit(z.replace(f), tt, lab, img), z.feats, tz, eps_z,
                                         t_index=z.batch) if "latent" in stages else zero
        return {"structure": structure, "latent": latent}

    # -- sampling ----------------------------------------------------------------------------------

    def _guidance(self, labels: torch.Tensor, image: torch.Tensor | None, cfg: float):
        """(guide, labels of both passes, image features of both passes): the unconditional pass has the
        "no class" label and no image."""
        guide = cfg != 1.0 and (bool((labels != self.null_label).any()) or image is not None)
        null = torch.full_like(labels, self.null_label)
        both_img = None if image is None else torch.cat((image, torch.zeros_like(image)))
        return guide, torch.cat((labels, null)), both_img

    def _structure_velocity(self, labels: torch.Tensor, cfg: float, image: torch.Tensor | None = None):
        guide, both_labels, both_img = self._guidance(labels, image, cfg)

        def velocity(x, t):
            if not guide:
                return self.structure(x, t, labels, image)
            v = self.structure(torch.cat((x, x)), torch.cat((t, t)), both_labels, both_img)
            return flow.guided(*v.chunk(2), cfg)

        return velocity

    def _latent_velocity(self, z: SparseVoxelTensor, labels: torch.Tensor, cfg: float,
                         image: torch.Tensor | None = None):
        guide, both_labels, both_img = self._guidance(labels, image, cfg)
        b = z.batch_size
        if guide:  # the unconditional copy of every grid, as grids B .. 2B - 1 of one batch
            shifted = z.coords.clone()
            shifted[:, 0] += b
            both = SparseVoxelTensor(torch.cat((z.coords, shifted)), torch.cat((z.feats, z.feats)), z.res, 2 * b,
                                     validate=False)

        def velocity(f, t):
            if not guide:
                return self.dit(z.replace(f), t, labels, image)
            v = self.dit(both.replace(torch.cat((f, f))), torch.cat((t, t)), both_labels, both_img)
            return flow.guided(*v.chunk(2), cfg)

        return velocity

    @torch.no_grad()
    def sample_structure(self, labels: torch.Tensor, latent_res: int | None = None, steps: int = 25,
                         cfg: float = 3.0, shift: float = 1.0,
                         generators: Sequence[torch.Generator] | None = None,
                         image: torch.Tensor | None = None, sampler: str = "euler") -> torch.Tensor:
        """Sampled voxel sets for labels (B,): (N, 4) int64 (batch, x, y, z), unique, sorted, in
        [0, latent_res). ``generators``: one CPU generator per item (its noise), or None. ``image``:
        (B, image_dim) image features (``image_features``), or None. ``sampler``: ``flow.SAMPLERS``."""
        r = self.latent_res if latent_res is None else int(latent_res)
        self.structure.check_res(r)
        noise = _item_noise([(1, 1, r, r, r)] * labels.shape[0], generators, labels.device)
        x = flow.ode_sample(sampler, self._structure_velocity(labels, cfg, image), noise, steps, shift)
        occ = structure_occupancy((x > self.threshold).float(), self.structure_target)
        return drop_small_components(signal_to_coords(occ, 0.5), r, self.min_component)

    @torch.no_grad()
    def sample_features(self, coords: torch.Tensor, labels: torch.Tensor, latent_res: int | None = None,
                        steps: int = 25, cfg: float = 3.0, shift: float = 1.0,
                        generators: Sequence[torch.Generator] | None = None,
                        image: torch.Tensor | None = None, sampler: str = "euler") -> torch.Tensor:
        """Sampled latents (N, C) in the VAE's scale on the voxels ``coords`` (N, 4), sorted by batch
        index, for labels (B,) and image features (B, image_dim) or None."""
        r = self.latent_res if latent_res is None else int(latent_res)
        b = labels.shape[0]
        counts = torch.bincount(coords[:, 0].cpu(), minlength=b).tolist()
        noise = _item_noise([(n, self.latent_channels) for n in counts], generators, labels.device)
        z = SparseVoxelTensor(coords, noise, r, b, validate=False)
        f = flow.ode_sample(sampler, self._latent_velocity(z, labels, cfg, image), noise, steps, shift, batch_size=b)
        return self.denormalize(f)

    @torch.no_grad()
    def sample(self, num: int, class_name: str | None = None, *, steps: int = 25, cfg: float = 3.0,
               seed: int = 0, latent_res: int | None = None, batch_size: int = 64, shift: float = 1.0,
               structure_steps: int | None = None, structure_cfg: float | None = None,
               images: torch.Tensor | None = None, sampler: str = "euler",
               structure_sampler: str | None = None) -> list[GeneratedLatent]:
        """``num`` latents of class ``class_name`` (None: unconditional), computed on this module's device;
        with ``images`` ((num, 1, S, S), image conditioning only), sample k is conditioned on image k too.

        Item k's noise comes from a CPU generator seeded with ``(seed, k)``, so a seed gives the same
        shapes on every device (up to floating-point differences) and for every ``batch_size``.
        ``structure_steps`` (default ``steps``) and ``structure_cfg`` (default ``cfg``): stage 1's
        integration steps and guidance scale. ``sampler``: the ODE solver of both stages (``flow.SAMPLERS``:
        "euler", or "heun" at two velocity calls a step); ``structure_sampler``: stage 1's (default ``sampler``).
        Raises UnknownClassError for a class the generator does not know, ValueError for num or steps < 1
        or an unknown sampler.
        """
        if num < 1:
            raise ValueError(f"the number of samples must be >= 1, got {num}")
        if steps < 1 or (structure_steps is not None and structure_steps < 1):
            raise ValueError(f"steps must be >= 1, got {steps} (structure_steps {structure_steps})")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        structure_sampler = sampler if structure_sampler is None else structure_sampler
        for name in (sampler, structure_sampler):  # before any batch is sampled
            flow.check_sampler(name)
        label = self.label_id(class_name)
        if images is not None:
            self.image_features(images[:1], 1)  # refuses images to a generator without the option
            if images.shape[0] != num:
                raise ValueError(f"need one image per sample ({num}), got {images.shape[0]}")
        dev = self.latent_mean.device
        r = self.latent_res if latent_res is None else int(latent_res)
        out: list[GeneratedLatent] = []
        was_training = self.training
        self.eval()
        try:
            for start in range(0, num, batch_size):
                b = min(batch_size, num - start)
                gens = _item_generators(seed, start, b)
                labels = torch.full((b,), label, dtype=torch.long, device=dev)
                img = None if images is None else self.image_features(images[start:start + b], b)
                coords = self.sample_structure(labels, r, structure_steps or steps,
                                               cfg if structure_cfg is None else structure_cfg, shift, gens, img,
                                               structure_sampler)
                feats = self.sample_features(coords, labels, r, steps, cfg, shift, gens, img, sampler)
                for k in range(b):
                    m = coords[:, 0] == k
                    out.append(GeneratedLatent(coords[m, 1:].cpu(), feats[m].float().cpu(), class_name, r))
        finally:
            self.train(was_training)
        return out

    @torch.no_grad()
    def sample_on(self, structures: Sequence[torch.Tensor], class_name: str | None = None, *, steps: int = 25,
                  cfg: float = 3.0, seed: int = 0, latent_res: int | None = None, batch_size: int = 64,
                  shift: float = 1.0) -> list[GeneratedLatent]:
        """Stage 2 alone: latents sampled on given voxel sets (each (N_k, 3) int64 in [0, latent_res)),
        for example the training shapes' own, which tells how much of a gap the features make without the
        structure stage's errors. Item k's noise is seeded as in ``sample``."""
        if steps < 1 or batch_size < 1:
            raise ValueError(f"steps and batch_size must be >= 1, got {steps} and {batch_size}")
        r = self.latent_res if latent_res is None else int(latent_res)
        for k, c in enumerate(structures):
            if c.ndim != 2 or c.shape[1] != 3 or c.shape[0] == 0:
                raise ValueError(f"structure {k} must be a non-empty (N, 3) voxel set, got {tuple(c.shape)}")
            if int(c.min()) < 0 or int(c.max()) >= r:
                raise ValueError(f"structure {k} has voxels outside [0, {r})")
        label = self.label_id(class_name)
        dev = self.latent_mean.device
        out: list[GeneratedLatent] = []
        was_training = self.training
        self.eval()
        try:
            for start in range(0, len(structures), batch_size):
                part = [torch.unique(c.long(), dim=0) for c in structures[start:start + batch_size]]
                b = len(part)
                gens = _item_generators(seed, start, b)
                coords = torch.cat([torch.cat([torch.full((c.shape[0], 1), k), c], 1) for k, c in enumerate(part)])
                labels = torch.full((b,), label, dtype=torch.long, device=dev)
                feats = self.sample_features(coords.to(dev), labels, r, steps, cfg, shift, gens)
                off = 0
                for c in part:
                    out.append(GeneratedLatent(c, feats[off:off + c.shape[0]].float().cpu(), class_name, r))
                    off += c.shape[0]
        finally:
            self.train(was_training)
        return out

    def spec(self) -> dict:
        """Plain description of the whole generator (the weights file's ``config``)."""
        return {"structure": self.structure.spec(), "dit": self.dit.spec(), "classes": list(self.classes),
                "latent_mean": [float(v) for v in self.latent_mean.cpu()],
                "latent_std": [float(v) for v in self.latent_std.cpu()],
                "latent_res": self.latent_res, "res": self.res, "threshold": self.threshold,
                **({"min_component": self.min_component} if self.min_component else {}),
                **({"structure_target": self.structure_target} if self.structure_target != "shell" else {}),
                **({"image": self.image_encoder.spec()} if self.image_encoder is not None else {})}


def _item_generators(seed: int, start: int, count: int) -> list[torch.Generator]:
    """The CPU generators of items start .. start + count - 1 of a seeded sampling run."""
    return [torch.Generator().manual_seed(int(seed) * 1_000_003 + start + k) for k in range(count)]


def _item_noise(shapes: Sequence[tuple[int, ...]], generators: Sequence[torch.Generator] | None,
                device) -> torch.Tensor:
    """Standard normal noise of each item's shape, concatenated along dim 0: from the item's own
    CPU generator when given (an item's sample then does not depend on its batch), else fresh."""
    if generators is not None and len(generators) != len(shapes):
        raise ValueError(f"need one generator per item ({len(shapes)}), got {len(generators)}")
    parts = [torch.randn(s, generator=None if generators is None else generators[i]) for i, s in enumerate(shapes)]
    return torch.cat(parts).to(device)


def build_generator(spec: dict) -> LatentGenerator:
    """A ``LatentGenerator`` from ``LatentGenerator.spec()`` (untrained weights)."""
    missing = [k for k in ("structure", "dit", "classes", "latent_mean", "latent_std", "latent_res", "res")
               if k not in spec]
    if missing:
        raise ValueError(f"generator config lacks {missing}")
    return LatentGenerator(StructureFlow(**spec["structure"]), SparseLatentDiT(**spec["dit"]), spec["classes"],
                           spec["latent_mean"], spec["latent_std"], spec["latent_res"], spec["res"],
                           spec.get("threshold", 0.0), spec.get("min_component", 0),
                           spec.get("structure_target", "shell"),
                           ImageEncoder(**spec["image"]) if spec.get("image") else None)
