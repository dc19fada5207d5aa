"""Image conditioning of the latent generator (an option; the paper conditions on renders through DINO,
whose pretrained weights cannot be downloaded here, so the image encoder is a small CNN trained with
the generator).

The conditioning image is a depth image of the shape from a fixed view (``VIEW_DEGREES``): surface
points in the VAE grid's [-1, 1]³ frame are turned by the view, projected orthographically onto a
size × size grid, and each pixel keeps its nearest point's nearness (1 at the front of the cube's
circumsphere, 0 at its back); pixels that no point reaches are background (0). Pure tensor code; the
device follows the points.

    img = depth_image(points, size=32)                 # points (P, 3) -> (1, 32, 32)
    enc = ImageEncoder(size=32, dim=128)               # (B, 1, 32, 32) -> (B, 128)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

# the view: about y by -35 degrees, then about x by 25 degrees (the three visible faces of a box
# aligned with the axes all show)
VIEW_DEGREES = (25.0, -35.0)
_RADIUS = math.sqrt(3.0)  # every point of [-1, 1]³ lies within it of the centre, in every view


def view_rotation(degrees: Sequence[float] = VIEW_DEGREES, dtype=torch.float64, device=None) -> torch.Tensor:
    """(3, 3) rotation by ``degrees[1]`` about y, then ``degrees[0]`` about x."""
    ax, ay = (math.radians(float(d)) for d in degrees)
    rx = torch.tensor([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]], dtype=dtype)
    ry = torch.tensor([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]], dtype=dtype)
    return (rx @ ry).to(device)


def depth_image(points: torch.Tensor, size: int = 32, degrees: Sequence[float] = VIEW_DEGREES) -> torch.Tensor:
    """(1, size, size) float32 depth image of surface points (P, 3) in [-1, 1]³ (module docstring), on
    the points' device. Raises ValueError for a bad shape or size; (P = 0) gives an empty image."""
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be (P, 3), got {tuple(points.shape)}")
    if isinstance(size, bool) or int(size) != size or size < 2:
        raise ValueError(f"size must be an integer >= 2, got {size!r}")
    img = torch.zeros(size * size, dtype=torch.float32, device=points.device)
    p = points.double()
    p = p[torch.isfinite(p).all(dim=1)]
    if p.shape[0] == 0:
        return img.reshape(1, size, size)
    q = p @ view_rotation(degrees, device=p.device).T
    # image x to the right, y down (row 0 at the top); the camera looks along -z, so larger z is nearer
    col = ((q[:, 0] + _RADIUS) / (2 * _RADIUS) * size).floor().long().clamp(0, size - 1)
    row = ((_RADIUS - q[:, 1]) / (2 * _RADIUS) * size).floor().long().clamp(0, size - 1)
    near = ((q[:, 2] + _RADIUS) / (2 * _RADIUS)).clamp(1e-3, 1.0).float()
    img.scatter_reduce_(0, row * size + col, near, reduce="amax", include_self=True)
    return img.reshape(1, size, size)


def depth_images(clouds: Sequence[torch.Tensor], size: int = 32) -> torch.Tensor:
    """(B, 1, size, size) depth images of B point clouds (each (P_b, 3)), on the first cloud's device."""
    if not clouds:
        raise ValueError("need at least one point cloud")
    dev = clouds[0].device
    return torch.stack([depth_image(c.to(dev), size) for c in clouds])


class ImageEncoder(nn.Module):
    """(B, 1, size, size) depth images -> (B, dim) conditioning features: three stride-2 3×3
    convolutions, then a linear layer over the whole (size / 8)² map (the shape's proportions are
    where it is in the image, so no global pooling).

    Args:
        size: image side, a multiple of 8.  dim: the feature width.  channels: of the first convolution
            (doubled by each of the next two).
    """

    def __init__(self, size: int = 32, dim: int = 128, channels: int = 16):
        super().__init__()
        if size < 8 or size % 8:
            raise ValueError(f"the image size must be a positive multiple of 8, got {size}")
        if dim < 1 or channels < 1:
            raise ValueError(f"dim and channels must be >= 1, got {dim} and {channels}")
        self.size, self.dim, self.channels = int(size), int(dim), int(channels)
        c = self.channels
        self.net = nn.Sequential(
            nn.Conv2d(1, c, 3, stride=2, padding=1), nn.SiLU(),
            nn.Conv2d(c, 2 * c, 3, stride=2, padding=1), nn.SiLU(),
            nn.Conv2d(2 * c, 4 * c, 3, stride=2, padding=1), nn.SiLU(),
            nn.Flatten(), nn.Linear(4 * c * (size // 8) ** 2, dim))

    def spec(self) -> dict:
        return {"size": self.size, "dim": self.dim, "channels": self.channels}

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.ndim != 4 or images.shape[1:] != (1, self.size, self.size):
            raise ValueError(f"expected (B, 1, {self.size}, {self.size}) images, got {tuple(images.shape)}")
        return self.net(images.to(self.net[0].weight.dtype))
