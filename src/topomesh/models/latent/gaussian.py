"""Diagonal Gaussian latent on sparse voxels (8 channels in the paper, as TRELLIS)."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from topomesh.models.sparse.tensor import SparseVoxelTensor


def gaussian_kl(mean: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, exp(logvar)) || N(0, I)) summed over channels, averaged over voxels. mean, logvar: (N, C)."""
    if mean.shape[0] == 0:
        return mean.sum() * 0
    return (0.5 * (mean.square() + logvar.exp() - 1 - logvar).sum(dim=1)).mean()


@dataclass
class LatentSample:
    """z: sparse latent (N, C) (a sample, or the mean when not sampling); mean, logvar: (N, C)."""

    z: SparseVoxelTensor
    mean: torch.Tensor
    logvar: torch.Tensor

    def kl(self) -> torch.Tensor:
        return gaussian_kl(self.mean, self.logvar)


class DiagonalGaussianLatent(nn.Module):
    """Linear head to (mean, log-variance) per voxel and the reparameterised sample
    ``z = mean + exp(logvar / 2) * eps``.

    Args:
        in_channels: width of the encoder output.  latent_channels: C of z (8 by default).
        logvar_range: clamp of the log-variance for numerical safety.
    """

    def __init__(self, in_channels: int, latent_channels: int = 8, logvar_range: tuple[float, float] = (-30.0, 20.0)):
        super().__init__()
        self.latent_channels = latent_channels
        self.logvar_range = logvar_range
        self.proj = nn.Linear(in_channels, 2 * latent_channels)

    def forward(self, x: SparseVoxelTensor, sample: bool | None = None) -> LatentSample:
        """Sample when ``sample`` (default: in training mode), else return the mean."""
        mean, logvar = self.proj(x.feats).float().chunk(2, dim=1)  # float32 for the KL under autocast
        logvar = logvar.clamp(*self.logvar_range)
        if self.training if sample is None else sample:
            z = mean + torch.exp(0.5 * logvar) * torch.randn_like(mean)
        else:
            z = mean
        return LatentSample(x.replace(z), mean, logvar)
