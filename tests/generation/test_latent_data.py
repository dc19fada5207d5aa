"""The latent cache (encode once, per-item atomic files, resumable, keyed by the VAE and the data
settings) and the latent data module (classes, statistics, batches, resolution switch)."""

from __future__ import annotations

import json

import pytest
import torch

from topomesh.data import manifest as mf
from topomesh.data.collate import collate_meshes
from topomesh.data.datamodule import MeshDataModule
from topomesh.data.datasets import MeshDataset
from topomesh.data.sources import ProceduralSource
from topomesh.generation.datamodule import LatentDataModule, order_classes
from topomesh.generation.latent_cache import (
    SETTINGS,
    EncodeSettings,
    cache_identity,
    encode_items,
    item_path,
    latent_cache_dir,
    latent_space_digest,
    read_item,
    vae_digest,
)
from topomesh.models.sparse.tensor import validate_voxel_coords
from topomesh.pretrained import load_autoencoder
from topomesh.remesh.pipeline import Remesher

RES = 16


@pytest.fixture(scope="module")
def vae():
    model, info = load_autoencoder()
    return model, info


def mesh_data(cache_dir, info, n=4, res=RES) -> MeshDataModule:
    return MeshDataModule(ProceduralSource(n, kinds=["tube", "box"]), res=res, remesher=Remesher(**info.remesher),
                          cache_dir=str(cache_dir), points="samples", samples=2048, holdout=False, num_val=2,
                          num_test=4, progress=False)


@pytest.fixture(scope="module")
def prepared(cache_dir, vae):
    dm = mesh_data(cache_dir, vae[1])
    root = dm.prepared_root()
    return root, mf.read_manifest(root)


def test_items_are_encoded_once_and_resume(tmp_path, vae, prepared):
    model, _ = vae
    root, records = prepared
    settings = EncodeSettings(points="samples", ref_points=256)
    ident = cache_identity(latent_space_digest(model), root, settings)
    folder = latent_cache_dir(tmp_path, ident)
    stats = encode_items(model, root, records, folder, settings, identity=ident, batch_size=3, progress=False)
    assert stats == {"encoded": 4, "skipped": 0, "total": 4}
    assert json.loads((folder / SETTINGS).read_text()) == json.loads(json.dumps(ident))
    assert encode_items(model, root, records, folder, settings, progress=False)["skipped"] == 4
    item_path(folder, records[2]["id"]).unlink()  # an interrupted run: one item missing
    assert encode_items(model, root, records, folder, settings, progress=False) == {"encoded": 1, "skipped": 3,
                                                                                     "total": 4}
    assert not list(folder.rglob(".*.tmp-*"))
    it = read_item(folder, records[0]["id"])
    assert it["label"] == "tube" and it["latent_res"] == RES // 4 and it["res"] == RES
    validate_voxel_coords(torch.cat((torch.zeros_like(it["coords"][:, :1]), it["coords"]), 1), it["latent_res"])
    assert it["ref_points"].shape == (256, 3) and float(it["ref_points"].abs().max()) <= 1.0
    assert 0.0 <= it["sharp_frac"] <= 1.0


def test_cached_latents_are_the_vaes_encoding(tmp_path, vae, prepared):
    """The cache holds what the VAE's forward pass gives for the item, as training feeds it."""
    model, _ = vae
    root, records = prepared
    settings = EncodeSettings(points="samples", ref_points=64)
    folder = tmp_path / "c"
    encode_items(model, root, records, folder, settings, batch_size=4, progress=False)
    ds = MeshDataset(root, records, points="samples", cache=False)
    for i in (0, 3):
        b = collate_meshes([ds.load(i)])
        with torch.no_grad():
            out = model(b.points, b.normals, b.batch, sample=False, training_mesh=False, res=RES)
        it = read_item(folder, records[i]["id"])
        assert torch.equal(it["coords"], out.latent.z.coords[:, 1:])
        assert torch.allclose(it["feats"], out.latent.mean, atol=1e-5)


def test_the_cache_is_keyed_by_the_vae_latent_side_and_the_settings(vae, prepared, tmp_path):
    model, _ = vae
    root, _ = prepared
    sha = latent_space_digest(model)
    base = latent_cache_dir(tmp_path, cache_identity(sha, root, EncodeSettings()))
    assert base == latent_cache_dir(tmp_path, cache_identity(sha, root, EncodeSettings()))
    assert base != latent_cache_dir(tmp_path, cache_identity(sha, root, EncodeSettings(ref_points=100)))
    assert base != latent_cache_dir(tmp_path, cache_identity(sha, root, EncodeSettings(points="vertices")))
    other = load_autoencoder()[0]
    with torch.no_grad():
        next(other.encoder.parameters()).add_(1e-3)
    assert latent_space_digest(other) != sha
    assert base != latent_cache_dir(tmp_path, cache_identity(latent_space_digest(other), root, EncodeSettings()))
    finetuned = load_autoencoder()[0]  # a decoder-only change keeps the latents, so the cache
    with torch.no_grad():
        next(finetuned.decoder.parameters()).add_(1e-3)
    assert vae_digest(finetuned) != vae_digest(model) and latent_space_digest(finetuned) == sha
    assert base.name.startswith(sha[:12]) and f"-r{RES}-" in base.name


def test_the_latent_data_module_serves_labelled_batches(cache_dir, vae, tmp_path):
    dm = LatentDataModule(mesh_data(cache_dir, vae[1]), cache_dir=str(tmp_path), batch_size=3, ref_points=128,
                          progress=False)
    dm.prepare_data()
    dm.setup("fit")
    assert dm.classes == ["box", "tube"]  # procedural families in FAMILIES order
    kw = dm.model_kwargs()
    assert kw["classes"] == ["box", "tube"] and kw["latent_channels"] == 8
    assert kw["latent_res"] == RES // 4 and kw["res"] == RES
    assert len(kw["latent_mean"]) == 8 and all(s > 0 for s in kw["latent_std"])
    assert kw["vae"]["state_sha256"] == vae_digest(vae[0])
    assert kw["vae"]["latent_sha256"] == latent_space_digest(vae[0])
    feats = torch.cat([it["feats"] for it in dm.splits["train"].items])
    assert torch.allclose(torch.tensor(kw["latent_mean"]), feats.mean(0).double().float(), atol=1e-5)
    batch = next(iter(dm.train_dataloader()))
    assert len(batch) == 3 and batch.labels.tolist() == [dm.classes.index(n) for n in batch.names]
    validate_voxel_coords(batch.coords, batch.latent_res)
    assert batch.feats.shape == (batch.coords.shape[0], 8) and len(batch.ref_points) == 3
    assert set(batch.coords[:, 0].tolist()) == {0, 1, 2}
    # the curriculum's hook: the same items encoded from res 32
    dm.set_resolution(32)
    b32 = dm.train_batch(batch.ids)
    assert b32.ids == batch.ids and b32.res == 32 and b32.latent_res == 8
    assert len(list((tmp_path / "latents").iterdir())) == 2  # one cache folder per resolution


def test_classes_order_and_unlabelled_items():
    assert order_classes(["tube", None, "pybullet", "box", "tube"]) == ["box", "tube", "pybullet"]
