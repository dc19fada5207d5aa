"""Reconstruction artifacts: OBJ / GLB files, GT | prediction renders, wandb images and Object3D."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from topomesh.data.procedural import cad_shape
from topomesh.lit.artifacts import log_artifacts, render_comparison, save_glb, save_obj
from topomesh.render import png_bytes


@pytest.fixture
def mesh():
    _, v, f = cad_shape(2, seed=0)  # a plate with holes
    return torch.from_numpy(v).float(), torch.from_numpy(f)


def test_obj_and_glb_round_trip(tmp_path, mesh):
    v, f = mesh
    for path in (save_obj(tmp_path / "m.obj", v, f), save_glb(tmp_path / "m.glb", v, f)):
        back = trimesh.load(str(path), force="mesh", process=False)
        assert back.faces.shape == tuple(f.shape)
        np.testing.assert_allclose(np.sort(back.vertices, axis=0), np.sort(v.numpy(), axis=0), atol=1e-5)


def test_render_comparison_shows_gt_and_prediction(mesh):
    v, f = mesh
    img = render_comparison((v, f), (v * 0.5, f), size=64)
    assert img.shape == (64, 64 * 2 + 6, 3) and img.dtype == torch.uint8
    left, right = img[:, :64].float(), img[:, 70:].float()
    assert float((left < 250).float().mean()) > float((right < 250).float().mean()) > 0  # the half-size mesh is smaller
    empty = render_comparison((v, f), (v[:0], f[:0]), size=32)
    assert bool((empty[:, 38:] == 255).all())  # an empty prediction renders blank


def test_wandb_offline_receives_render_and_object3d(tmp_path, mesh, monkeypatch):
    pytest.importorskip("wandb")
    from lightning.pytorch.loggers import WandbLogger

    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    v, f = mesh
    png = tmp_path / "r.png"
    png.write_bytes(png_bytes(render_comparison((v, f), (v, f), size=32)))
    glb = save_glb(tmp_path / "m.glb", v, f)
    logger = WandbLogger(project="topomesh-test", save_dir=str(tmp_path), offline=True)
    try:
        log_artifacts([logger], "val/item", png, glb, step=7, caption="test")
    finally:
        logger.experiment.finish()
    media = list((tmp_path / "wandb").glob("offline-run-*/files/media"))
    assert media, "no offline wandb run was written"
    assert list(media[0].rglob("*.png")) and list(media[0].rglob("*.glb"))
