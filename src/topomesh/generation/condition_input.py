"""The conditioning image of ``topomesh-generate --image FILE``, from a file.

    img = condition_image("part.stl", 32, vae_info, res=32)      # (1, 32, 32), as a training item's
    img = condition_image("depth.png", 32)                       # a saved depth image (condition.png)

A mesh file goes through the path of a training item: remeshed and sampled with the VAE's settings at
``res`` (``pretrained.reconstruct.prepare_input``), its ground-truth surface sampled into the reference
cloud (``ref_points`` points, float16 as the latent cache stores them) and drawn as the depth image
(``image_cond.depth_image``). A PNG is read as a grey depth image (0 background, 255 nearest), resized
to ``size`` × ``size`` (nearest pixel) if it has another size.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from topomesh.generation.image_cond import depth_image
from topomesh.remesh.errors import MeshInputError
from topomesh.remesh.io import MESH_SUFFIXES

IMAGE_SUFFIXES = (".png",)


def condition_image(path, size: int, vae_info=None, res: int | None = None, ref_points: int = 2048,
                    seed: int = 0) -> torch.Tensor:
    """(1, size, size) float32 conditioning image of ``path`` (module docstring); a mesh needs the
    VAE's ``WeightsInfo`` and the grid ``res``. Raises MeshInputError for an unusable mesh, ValueError
    for an unreadable image or an unsupported file type."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        return _read_png(p, size)
    if suffix not in MESH_SUFFIXES:
        raise ValueError(f"{p}: unsupported --image type {p.suffix or '(none)'!r}; use a mesh file "
                         f"{list(MESH_SUFFIXES)} or a depth image {list(IMAGE_SUFFIXES)}")
    if vae_info is None or res is None:
        raise ValueError("a mesh's conditioning image needs the VAE's settings and the grid resolution")
    from topomesh.generation.latent_cache import reference_mesh
    from topomesh.generation.metrics import point_cloud
    from topomesh.pretrained.reconstruct import prepare_input

    sample, _ = prepare_input(p, vae_info, res)
    verts, faces = reference_mesh(sample.gt)
    if faces.shape[0] == 0:
        raise MeshInputError(f"{p}: its remesh at res {res} has no surface")
    cloud = point_cloud(verts, faces, ref_points, seed)
    return depth_image(cloud.to(torch.float16).float(), size)  # float16: as the latent cache stores it


def _read_png(path: Path, size: int) -> torch.Tensor:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im = im.convert("L")
            if im.size != (size, size):
                im = im.resize((size, size), Image.NEAREST)
            arr = np.asarray(im, dtype=np.float32) / 255.0
    except (OSError, UnidentifiedImageError) as exc:
        raise ValueError(f"{path}: not a readable image ({exc})") from exc
    return torch.from_numpy(arr.copy())[None]


def image_png(image: torch.Tensor) -> bytes:
    """PNG bytes of a (1, S, S) depth image in [0, 1] as grey (0 background, 255 nearest): what
    ``condition_image`` reads back."""
    from topomesh.render import png_bytes

    grey = (image[0].clamp(0, 1) * 255).round().to(torch.uint8)
    return png_bytes(grey[:, :, None].expand(*grey.shape, 3).contiguous())
