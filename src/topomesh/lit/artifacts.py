"""Reconstruction artifacts: OBJ / GLB files, GT | prediction renders, and logging them to whatever
loggers a run has (wandb gets images and interactive Object3D meshes; TensorBoard gets images)."""

from __future__ import annotations

from pathlib import Path

import torch

from topomesh.utils.files import atomic_write


def file_stem(item_id: str) -> str:
    """A file name for an item id: a corpus id's ``/`` (``cad/0012_spur_gear``) becomes ``__``, so every
    item of a run lands in one folder (where the evaluation report pairs predictions with GTs)."""
    return str(item_id).replace("/", "__")


def save_obj(path, verts: torch.Tensor, faces: torch.Tensor) -> Path:
    """Write verts (V, 3), faces (F, 3) as an OBJ file (atomically); returns the path."""
    path = Path(path)
    v = verts.detach().double().cpu().numpy()
    f = faces.detach().long().cpu().numpy()
    lines = [f"v {x:.7g} {y:.7g} {z:.7g}" for x, y, z in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    atomic_write(path, ("\n".join(lines) + "\n").encode())
    return path


def save_glb(path, verts: torch.Tensor, faces: torch.Tensor) -> Path:
    """Write a binary glTF (what wandb's Object3D shows interactively); returns the path."""
    import trimesh

    path = Path(path)
    mesh = trimesh.Trimesh(verts.detach().double().cpu().numpy(), faces.detach().long().cpu().numpy(), process=False)
    atomic_write(path, mesh.export(file_type="glb"))
    return path


def render_comparison(gt: tuple[torch.Tensor, torch.Tensor], pred: tuple[torch.Tensor, torch.Tensor],
                      size: int = 256) -> torch.Tensor:
    """(H, W, 3) uint8: GT | prediction, shaded, through one camera that frames the GT."""
    from topomesh.render import frame_mesh, render_mesh, side_by_side

    gv = gt[0].detach().float().cpu()
    cam = frame_mesh(gv, width=size, height=size)
    imgs = []
    for v, f in (gt, pred):
        v, f = v.detach().float().cpu(), f.detach().long().cpu()
        if f.shape[0] == 0:
            imgs.append(torch.full((size, size, 3), 255, dtype=torch.uint8))
        else:
            imgs.append(render_mesh(v, f, cam).image.cpu())
    return side_by_side(imgs, gap=6)


def log_artifacts(loggers, key: str, png: Path | None = None, glb: Path | None = None, step: int = 0,
                  caption: str = "") -> None:
    """Send a render and a mesh to the loggers that can show them (files stay on disk either way)."""
    for logger in loggers or []:
        name = type(logger).__name__
        if name == "WandbLogger":
            import wandb

            payload = {}
            if png is not None:
                payload[f"{key}/render"] = wandb.Image(str(png), caption=caption)
            if glb is not None:
                payload[f"{key}/mesh"] = wandb.Object3D(str(glb))
            if payload:  # Lightning's WandbLogger keys its steps by this metric (wandb's own step runs ahead)
                logger.experiment.log({**payload, "trainer/global_step": step})
        elif name == "TensorBoardLogger" and png is not None:
            import numpy as np
            from PIL import Image

            img = np.asarray(Image.open(png).convert("RGB"))
            logger.experiment.add_image(f"{key}/render", img, global_step=step, dataformats="HWC")
