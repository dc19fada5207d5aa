"""Reconstruction with the shipped weights: the regression guard on a shared CAD mesh against the
reference the export measured, a watertight output in the input's frame, and the latent and ``.dmc``
outputs decoding back to the same mesh."""

from __future__ import annotations

import pytest
import torch

from tests.helpers import assert_valid_mesh
from topomesh import codec
from topomesh.pretrained import decode_latent, load_autoencoder, load_latent, reconstruct, save_latent, write_mesh
from topomesh.remesh.io import load_mesh
from topomesh.utils.files import sha256_file

GUARD = 0.05  # F1 may fall this much below the stored reference


@pytest.fixture(scope="module")
def shipped():
    return load_autoencoder()


@pytest.fixture(scope="module")
def reference(shipped):
    """The stored reference entry at 64³ whose mesh is among the shared meshes (skips where they are
    absent, as the ``shared_meshes`` fixture does), its path and its reconstruction now."""
    from tests.helpers import meshes_dir

    _, info = shipped
    refs = [r for r in info.provenance.get("reference", []) if r["res"] == 64]
    assert refs, "the shipped weights store no reference reconstruction at 64³ (topomesh-export-weights --reference)"
    folder = meshes_dir()
    ref = next((r for r in refs if (folder / r["mesh"]).is_file()), None)
    if ref is None:
        pytest.skip(f"none of the reference meshes {[r['mesh'] for r in refs]} is in {folder}")
    path = folder / ref["mesh"]
    if sha256_file(path) != ref["sha256"]:
        pytest.skip(f"{path} is not the file the reference was measured on (sha256 differs)")
    return ref, path, reconstruct(path, *shipped, res=64, metrics=True)


def test_f1_at_64_stays_within_the_guard_of_the_stored_reference(shared_meshes, reference):
    ref, path, rec = reference
    assert rec.res == 64 and not rec.is_empty
    # against the input: the fixed ground truth (the remeshed input moves with the remesher's own changes)
    assert rec.metrics["f1"] >= ref["metrics"]["f1"] - GUARD, (path.name, rec.metrics["f1"], ref["metrics"]["f1"])
    for m in (rec.metrics, rec.metrics_remeshed):
        assert 0.0 <= m["f1"] <= 1.0 and 0.0 <= m["f1_sharp"] <= 1.0 and m["cd"] > 0


def test_reconstruction_is_watertight_and_in_the_input_frame(shared_meshes, reference, shipped):
    _, path, rec = reference
    assert_valid_mesh(rec.verts, rec.faces, watertight=True)
    verts, _ = load_mesh(path)
    lo, hi = torch.from_numpy(verts.min(0)).float(), torch.from_numpy(verts.max(0)).float()
    size = float((hi - lo).max())
    # the decoded surface lies around the input (a few voxels of slack at 64³), not in grid units
    assert (rec.verts.min(0).values - lo).abs().max() < 0.15 * size
    assert (rec.verts.max(0).values - hi).abs().max() < 0.15 * size
    assert rec.dmc.res == 64 and rec.latent_res == 64 >> shipped[0].encoder.num_down
    assert rec.latent_coords.shape[0] == rec.latent_feats.shape[0] > 0
    assert int(rec.latent_coords.max()) < rec.latent_res


def test_saved_latent_decodes_to_the_same_mesh(shared_meshes, reference, shipped, tmp_path):
    _, _, rec = reference
    save_latent(tmp_path / "z.pt", rec)
    lat = load_latent(tmp_path / "z.pt")
    assert set(lat) >= {"coords", "feats", "latent_res", "res"}
    assert lat["feats"].shape == (rec.latent_coords.shape[0], shipped[0].latent.latent_channels)
    verts, faces = decode_latent(shipped[0], lat)
    assert torch.equal(faces, rec.faces)
    assert torch.allclose(verts, rec.verts, atol=1e-5)


def test_dmc_output_decodes_to_the_reconstruction(shared_meshes, reference, tmp_path):
    _, _, rec = reference
    write_mesh(tmp_path / "out.dmc", rec)
    mesh = codec.decode((tmp_path / "out.dmc").read_bytes()).to_mesh(world=True)
    assert mesh.faces.shape == rec.faces.shape
    # the codec quantises vertex offsets inside their voxels
    assert torch.allclose(mesh.verts.float(), rec.verts, atol=rec.dmc.voxel_size)
