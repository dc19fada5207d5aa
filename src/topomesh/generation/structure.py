"""Stage 1, the structure: which latent voxels exist.

The occupancy of the latent grid (R³, the VAE's latent resolution: 16³ for a 64³ VAE with two
downsamplings) is a dense binary volume. ``StructureFlow`` is a DiT over its p³ patches that
predicts the rectified-flow velocity of the volume encoded as ±1 (``occupancy_signal``); a sample is
thresholded at 0 into a sparse voxel set (``signal_to_coords``). TRELLIS first compresses the
occupancy with a VAE; at these resolutions the volume itself is small enough to model directly.

The data are thin shells (the latent voxels hold the surface), and a patch transformer alone leaves
gaps in their walls where patches meet: at 16³ only about 1 sample in 5 was a closed shell, against
every data item. ``conv_blocks`` adds residual 3³ convolutions at the full grid resolution that
correct the transformer's velocity from the signal's neighbourhood (``ConvRefine``). With
``structure_target="solid"`` stage 1 models the shell's solid instead (``fill_enclosed``: a blob
without thin walls), and a sample's latent voxels are the solid's boundary layer (``solid_shell``),
closed whatever the sample.
"""

from __future__ import annotations

import torch
from torch import nn

from topomesh.generation.layers import AdaLNBlock, Conditioning, FinalLayer, SelfAttention
from topomesh.models.fourier import FourierFeatures


def occupancy_grid(coords: torch.Tensor, batch_size: int, res: int) -> torch.Tensor:
    """(B, 1, R, R, R) float32 volume, 1 at the voxels ``coords`` (N, 4) = (batch, x, y, z), else 0."""
    out = torch.zeros((batch_size, 1, res, res, res), device=coords.device)
    if coords.numel():
        b, x, y, z = coords.long().unbind(dim=1)
        out[b, 0, x, y, z] = 1.0
    return out


def occupancy_signal(occ: torch.Tensor) -> torch.Tensor:
    """Occupancy {0, 1} -> the flow's data {-1, +1}."""
    return 2.0 * occ - 1.0


def signal_to_coords(x: torch.Tensor, threshold: float = 0.0) -> torch.Tensor:
    """Voxels where a sampled signal (B, 1, R, R, R) exceeds ``threshold``: (N, 4) int64 (batch, x, y, z),
    unique and sorted by (batch, x, y, z)."""
    if x.dim() != 5 or x.shape[1] != 1:
        raise ValueError(f"expected a (B, 1, R, R, R) signal, got {tuple(x.shape)}")
    return torch.nonzero(x[:, 0] > threshold)


STRUCTURE_TARGETS = ("shell", "solid")


def check_target(target: str) -> str:
    """``target`` if it names a structure target, else ValueError listing them."""
    if target not in STRUCTURE_TARGETS:
        raise ValueError(f"structure_target must be one of {list(STRUCTURE_TARGETS)}, got {target!r}")
    return target


def _dilate6(x: torch.Tensor) -> torch.Tensor:
    """6-neighbourhood dilation of a {0, 1} volume (B, 1, R, R, R), the grid's outside counted as 0."""
    y = x.clone()
    for d in (2, 3, 4):
        n = x.shape[d]
        y.narrow(d, 1, n - 1).copy_(torch.maximum(y.narrow(d, 1, n - 1), x.narrow(d, 0, n - 1)))
        y.narrow(d, 0, n - 1).copy_(torch.maximum(y.narrow(d, 0, n - 1), x.narrow(d, 1, n - 1)))
    return y


def fill_enclosed(occ: torch.Tensor) -> torch.Tensor:
    """The solid of a shell: occupancy (B, 1, R, R, R) in {0, 1} plus every empty voxel that no
    6-connected path of empty voxels joins to the grid's border (``scipy.ndimage.binary_fill_holes``).
    Pure tensor code on the input's device."""
    if occ.dim() != 5 or occ.shape[1] != 1:
        raise ValueError(f"expected a (B, 1, R, R, R) occupancy, got {tuple(occ.shape)}")
    empty = 1.0 - occ.float()
    border = torch.zeros_like(empty)
    border[..., 0, :, :] = border[..., -1, :, :] = 1.0
    border[..., :, 0, :] = border[..., :, -1, :] = 1.0
    border[..., :, :, 0] = border[..., :, :, -1] = 1.0
    outside = border * empty
    for _ in range(empty[0, 0].numel()):  # a path of empty voxels crosses at most every voxel
        grown = _dilate6(outside) * empty
        if torch.equal(grown, outside):
            break
        outside = grown
    return 1.0 - outside


def solid_shell(solid: torch.Tensor) -> torch.Tensor:
    """The voxels of a solid (B, 1, R, R, R) in {0, 1} with a 26-neighbour outside it (the grid's
    outside counts as outside): the latent voxel set that a solid stands for. On the procedural
    shapes' latents at 16³ it holds 99.1-100 % of the shell that ``fill_enclosed`` filled, with 4-8 %
    extra voxels. A solid's boundary layer is closed, so its shell has no gaps, whatever the sample."""
    if solid.dim() != 5 or solid.shape[1] != 1:
        raise ValueError(f"expected a (B, 1, R, R, R) solid, got {tuple(solid.shape)}")
    s = solid.float()
    outside = torch.nn.functional.max_pool3d(torch.nn.functional.pad(1.0 - s, (1,) * 6, value=1.0), 3, stride=1)
    return s * outside


def structure_volume(occ: torch.Tensor, target: str) -> torch.Tensor:
    """What stage 1 models for a latent occupancy (B, 1, R, R, R): the shell itself, or its solid."""
    return occ if check_target(target) == "shell" else fill_enclosed(occ)


def structure_occupancy(volume: torch.Tensor, target: str) -> torch.Tensor:
    """Inverse of ``structure_volume`` for a sampled volume (B, 1, R, R, R) in {0, 1}: the latent voxels."""
    return volume if check_target(target) == "shell" else solid_shell(volume)


def drop_small_components(coords: torch.Tensor, res: int, min_size: int) -> torch.Tensor:
    """The rows of ``coords`` (N, 4) = (batch, x, y, z) whose 26-connected component within their item
    has at least ``min_size`` voxels (order kept). Components are found by propagating the largest voxel
    id through each 3³ neighbourhood until nothing changes: pure tensor code on the input's device."""
    if min_size <= 1 or coords.shape[0] == 0:
        return coords
    n = coords.shape[0]
    dtype = torch.float32 if n < 2 ** 24 else torch.float64  # voxel ids must stay exact
    b, x, y, z = coords.long().unbind(dim=1)
    occ = occupancy_grid(coords, int(b.max()) + 1, res)
    lab = torch.zeros(occ.shape, dtype=dtype, device=coords.device)
    lab[b, 0, x, y, z] = torch.arange(1, n + 1, dtype=dtype, device=coords.device)
    occ = occ.to(dtype)
    for _ in range(n):  # a component's id crosses it in at most its voxel count of steps
        grown = torch.nn.functional.max_pool3d(lab, 3, stride=1, padding=1) * occ
        if torch.equal(grown, lab):
            break
        lab = grown
    _, inverse, counts = torch.unique(lab[b, 0, x, y, z], return_inverse=True, return_counts=True)
    return coords[counts[inverse] >= min_size]


def patchify(x: torch.Tensor, p: int) -> torch.Tensor:
    """(B, C, R, R, R) -> (B, (R/p)³, C p³) tokens in (i, j, k) patch order."""
    b, c, r = x.shape[0], x.shape[1], x.shape[2]
    n = r // p
    x = x.reshape(b, c, n, p, n, p, n, p).permute(0, 2, 4, 6, 1, 3, 5, 7)
    return x.reshape(b, n ** 3, c * p ** 3)


def unpatchify(tokens: torch.Tensor, c: int, p: int, n: int) -> torch.Tensor:
    """Inverse of ``patchify``: (B, n³, C p³) -> (B, C, n p, n p, n p)."""
    b = tokens.shape[0]
    x = tokens.reshape(b, n, n, n, c, p, p, p).permute(0, 4, 1, 5, 2, 6, 3, 7)
    return x.reshape(b, c, n * p, n * p, n * p)


def patch_centres(n: int, device) -> torch.Tensor:
    """(n³, 3) centres of an n³ patch grid in [-1, 1] (``patchify`` order)."""
    r = (torch.arange(n, device=device, dtype=torch.float32) + 0.5) * (2.0 / n) - 1.0
    return torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(-1, 3)


class _ConvBlock(nn.Module):
    """h + conv(silu(conv(silu(film(norm(h)))))), FiLM-modulated by the condition (B, cond_channels)."""

    def __init__(self, channels: int, cond_channels: int):
        super().__init__()
        groups = 8 if channels % 8 == 0 else 1
        self.norm1, self.norm2 = nn.GroupNorm(groups, channels), nn.GroupNorm(groups, channels)
        self.conv1 = nn.Conv3d(channels, channels, 3, padding=1)
        self.conv2 = nn.Conv3d(channels, channels, 3, padding=1)
        self.film = nn.Sequential(nn.SiLU(), nn.Linear(cond_channels, 2 * channels))

    def forward(self, h: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, shift = self.film(cond)[:, :, None, None, None].chunk(2, dim=1)
        y = self.conv1(torch.nn.functional.silu(self.norm1(h) * (1 + scale) + shift))
        return h + self.conv2(torch.nn.functional.silu(self.norm2(y)))


class ConvRefine(nn.Module):
    """Velocity correction at full resolution: (signal x, velocity v), both (B, 1, R, R, R), and the
    condition (B, cond_channels) -> v + a residual 3³ convolution net's output. The last convolution
    starts at zero, so a flow with a new refinement starts as the transformer alone (and loads a
    file trained without it unchanged)."""

    def __init__(self, cond_channels: int, channels: int = 32, blocks: int = 2):
        super().__init__()
        self.inp = nn.Conv3d(2, channels, 3, padding=1)
        self.blocks = nn.ModuleList(_ConvBlock(channels, cond_channels) for _ in range(blocks))
        self.norm = nn.GroupNorm(8 if channels % 8 == 0 else 1, channels)
        self.out = nn.Conv3d(channels, 1, 3, padding=1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor, v: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.inp(torch.cat((x, v), dim=1))
        for blk in self.blocks:
            h = blk(h, cond)
        return v + self.out(torch.nn.functional.silu(self.norm(h)))


class StructureFlow(nn.Module):
    """Velocity of the occupancy signal: DiT over p³ patches with full attention.

    Positions enter as Fourier features of the patch centres in [-1, 1], so the same weights run at
    any grid resolution divisible by ``patch_size`` (the progressive curriculum).

    Args:
        num_classes: class labels (label ``num_classes`` = unconditional).
        channels, depth, num_heads, mlp_ratio: the transformer.  patch_size: p.
        pos_freqs: Fourier octaves of the positions.
        conv_blocks, conv_channels: the full-resolution refinement (``ConvRefine``; 0 blocks: none).
        image_dim: width of the image features it may be conditioned on (0: none; ``Conditioning``).
    """

    def __init__(self, num_classes: int, channels: int = 128, depth: int = 4, num_heads: int = 4,
                 patch_size: int = 2, mlp_ratio: float = 4.0, pos_freqs: int = 6, conv_blocks: int = 0,
                 conv_channels: int = 32, image_dim: int = 0):
        super().__init__()
        if patch_size < 1:
            raise ValueError(f"patch_size must be >= 1, got {patch_size}")
        if conv_blocks < 0 or conv_channels < 1:
            raise ValueError(f"conv_blocks must be >= 0 and conv_channels >= 1, got {conv_blocks}, {conv_channels}")
        self._spec = {"num_classes": int(num_classes), "channels": int(channels), "depth": int(depth),
                      "num_heads": int(num_heads), "patch_size": int(patch_size), "mlp_ratio": float(mlp_ratio),
                      "pos_freqs": int(pos_freqs)}
        if conv_blocks:  # files written before the refinement existed keep their spec
            self._spec.update(conv_blocks=int(conv_blocks), conv_channels=int(conv_channels))
        if image_dim:
            self._spec.update(image_dim=int(image_dim))
        self.patch_size = patch_size
        tokens_in = patch_size ** 3
        self.embed = nn.Linear(tokens_in, channels)
        self.pos = FourierFeatures(3, pos_freqs)
        self.pos_proj = nn.Linear(self.pos.out_dim, channels)
        self.cond = Conditioning(channels, num_classes, image_dim=image_dim)
        self.attn = nn.ModuleList(SelfAttention(channels, num_heads) for _ in range(depth))
        self.blocks = nn.ModuleList(AdaLNBlock(channels, channels, mlp_ratio) for _ in range(depth))
        self.final = FinalLayer(channels, channels, tokens_in)
        self.refine = ConvRefine(channels, conv_channels, conv_blocks) if conv_blocks else None

    def spec(self) -> dict:
        """The constructor arguments (plain values): ``StructureFlow(**spec)`` rebuilds the network."""
        return dict(self._spec)

    @property
    def null_label(self) -> int:
        return self.cond.null_label

    def check_res(self, res: int) -> None:
        if res % self.patch_size:
            raise ValueError(f"the structure grid resolution {res} is not divisible by patch_size {self.patch_size}")

    def forward(self, x: torch.Tensor, t: torch.Tensor, labels: torch.Tensor,
                image: torch.Tensor | None = None) -> torch.Tensor:
        """x (B, 1, R, R, R) signal at times t (B,) with labels (B,) and image features (B, image_dim)
        or None -> velocity (B, 1, R, R, R)."""
        if x.dim() != 5 or x.shape[1] != 1 or not (x.shape[2] == x.shape[3] == x.shape[4]):
            raise ValueError(f"expected a (B, 1, R, R, R) signal, got {tuple(x.shape)}")
        r, p = x.shape[2], self.patch_size
        self.check_res(r)
        n = r // p
        h = self.embed(patchify(x, p)) + self.pos_proj(self.pos(patch_centres(n, x.device)))[None]
        c = self.cond(t, labels, image)
        for attn, blk in zip(self.attn, self.blocks, strict=True):
            h = blk(h, c, attn)
        v = unpatchify(self.final(h, c), 1, p, n)
        return v if self.refine is None else self.refine(x, v, c)
