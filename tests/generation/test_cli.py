"""topomesh-generate: bad arguments exit 2 with one clear line; a good run writes watertight OBJ files,
a render grid and samples.json; the shipped weights run by default."""

from __future__ import annotations

import json

import pytest
import torch
import trimesh

from topomesh.cli.generate import main
from topomesh.generation.generator import LatentGenerator
from topomesh.generation.latent_cache import vae_digest
from topomesh.generation.sparse_dit import SparseLatentDiT
from topomesh.generation.structure import StructureFlow
from topomesh.generation.weights import DEFAULT_GENERATOR, SHIPPED_GENERATORS, save_generator, update_provenance
from topomesh.pretrained import DEFAULT_WEIGHTS, load_autoencoder, save_weights


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """A small random generator on the shipped VAE's latents (4³ latents, decoded at 16³)."""
    vae, _ = load_autoencoder()
    torch.manual_seed(0)
    gen = LatentGenerator(StructureFlow(2, 16, 1, 2, 2, 2.0, 2), SparseLatentDiT(2, 8, 16, 1, 2, 64, 2.0, 2),
                          ["box", "tube"], [0.0] * 8, [1.0] * 8, 4, 16)
    with torch.no_grad():
        gen.structure.final.out.bias.fill_(-0.5)  # velocity eps - x0 < 0 everywhere: a sample is mostly occupied
    path = tmp_path_factory.mktemp("gen") / "g.pt"
    save_generator(path, gen, {"state_sha256": vae_digest(vae), "file": DEFAULT_WEIGHTS.name})
    return path


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("topomesh-generate: error: "), err
    return err[0]


@pytest.mark.parametrize(("args", "message"), [
    (["--class", "gear"], "unknown class 'gear'; known classes: box, tube"),
    (["--num", "0"], "--num must be >= 1"),
    (["--steps", "0"], "--steps must be >= 1"),
    (["--structure-steps", "0"], "--structure-steps must be >= 1"),
    (["--cfg", "nan"], "--cfg must be a finite number"),
    (["--threads", "0"], "--threads must be >= 1"),
    (["--device", "tpu"], "unknown device 'tpu': use cpu, cuda or cuda:N"),
    (["--device", "meta"], "device must be cpu or cuda"),
    (["--res", "32"], "--res 32, but"),  # the file decodes at 16^3: --res is checked against it
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, capsys, weights, args, message):
    assert main([str(tmp_path / "out"), "--weights", str(weights), *args]) == 2
    assert message in one_error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_missing_files_exit_2(tmp_path, capsys, weights):
    assert main([str(tmp_path), "--weights", str(tmp_path / "none.pt")]) == 2
    assert "--weights: file not found" in one_error_line(capsys)
    assert main([str(tmp_path), "--weights", str(weights), "--vae", str(tmp_path / "none.pt")]) == 2
    assert "--vae: file not found" in one_error_line(capsys)
    assert main([str(tmp_path), "--weights", str(DEFAULT_WEIGHTS)]) == 2  # a VAE file where the generator goes
    assert "a Topo-VAE weights file, not a generator" in one_error_line(capsys)
    assert main([]) == 2
    assert "OUT_DIR is required" in one_error_line(capsys)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_a_gpu_exits_2(tmp_path, capsys, weights):
    assert main([str(tmp_path), "--weights", str(weights), "--device", "cuda"]) == 2
    assert "CUDA is not available" in one_error_line(capsys)


def test_another_vae_exits_2(tmp_path, capsys, weights):
    vae, info = load_autoencoder()
    with torch.no_grad():
        next(vae.parameters()).add_(0.01)
    save_weights(tmp_path / "other.pt", vae, info.config)
    assert main([str(tmp_path / "out"), "--weights", str(weights), "--vae", str(tmp_path / "other.pt")]) == 2
    assert "trained on the latents of VAE" in one_error_line(capsys)


def test_a_run_writes_watertight_meshes_a_grid_and_a_summary(tmp_path, capsys, weights):
    out = tmp_path / "out"
    assert main([str(out), "--weights", str(weights), "--class", "tube", "--num", "3", "--steps", "3",
                 "--seed", "1", "--batch-size", "2"]) == 0
    summary = json.loads((out / "samples.json").read_text())
    rows = summary["samples"]
    written = [r for r in rows if r["file"] is not None]  # a random generator may sample a shape with no surface
    assert len(rows) == 3 and written and f"wrote {len(written)} meshes ({len(written)} watertight)" in \
        capsys.readouterr().out
    for k, r in enumerate(rows):
        assert (r["file"] == f"tube_{k:03d}.obj") == (r["faces"] > 0) == r["watertight"]
        assert (out / f"tube_{k:03d}.obj").is_file() == (r["file"] is not None)
    for r in written:
        mesh = trimesh.load(out / r["file"], process=False)
        assert mesh.is_watertight and len(mesh.faces) == r["faces"]
    assert (out / "grid.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the same seed gives the same shapes; unconditional sampling too
    again = tmp_path / "again"
    assert main([str(again), "--weights", str(weights), "--class", "tube", "--num", "3", "--steps", "3",
                 "--seed", "1", "--no-render"]) == 0
    assert (again / written[0]["file"]).read_text() == (out / written[0]["file"]).read_text()
    assert not (again / "grid.png").exists()
    assert main([str(tmp_path / "u"), "--weights", str(weights), "--num", "3", "--steps", "3", "--seed", "1",
                 "--no-render"]) == 0
    assert list((tmp_path / "u").glob("uncond_00*.obj"))
    # stage 1 by Heun's method: recorded in the summary, and the samples are the generator's own
    heun = tmp_path / "heun"
    assert main([str(heun), "--weights", str(weights), "--class", "tube", "--num", "3", "--steps", "3",
                 "--seed", "1", "--no-render", "--structure-sampler", "heun", "--structure-steps", "2"]) == 0
    got = json.loads((heun / "samples.json").read_text())
    assert (got["structure_sampler"], got["structure_steps"], got["steps"]) == ("heun", 2, 3)
    # a file that names stage 1's solver is sampled with it by default: the same shapes as the flags give
    named = tmp_path / "named.pt"
    named.write_bytes(weights.read_bytes())
    update_provenance(named, {"sampling": {"structure_sampler": "heun", "structure_steps": 2}})
    by_file = tmp_path / "by_file"
    assert main([str(by_file), "--weights", str(named), "--class", "tube", "--num", "3", "--steps", "3",
                 "--seed", "1", "--no-render"]) == 0
    got = json.loads((by_file / "samples.json").read_text())
    assert (got["structure_sampler"], got["structure_steps"]) == ("heun", 2)
    assert [r["faces"] for r in got["samples"]] == [r["faces"] for r in
                                                    json.loads((heun / "samples.json").read_text())["samples"]]


def test_list_classes(capsys, weights):
    assert main(["--weights", str(weights), "--list-classes"]) == 0
    assert capsys.readouterr().out.split() == ["box", "tube"]


def test_res_picks_a_shipped_generator_and_an_unshipped_res_exits_2(tmp_path, capsys):
    assert main([str(tmp_path / "out"), "--res", "48"]) == 2
    assert "--res: no generator is shipped for res 48; shipped: [32, 64]" in one_error_line(capsys)
    assert not (tmp_path / "out").exists()
    for res in SHIPPED_GENERATORS:
        assert main(["--res", str(res), "--list-classes"]) == 0, capsys.readouterr().err
        assert "box" in capsys.readouterr().out.split()


def test_the_shipped_generator_runs_by_default(tmp_path, capsys):
    if not DEFAULT_GENERATOR.is_file():
        pytest.fail(f"the shipped generator {DEFAULT_GENERATOR} is missing")
    assert main([str(tmp_path), "--num", "2", "--steps", "5", "--no-render"]) == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "samples.json").read_text())
    assert all(r["watertight"] for r in summary["samples"])


def test_a_run_with_no_surface_exits_1(tmp_path, capsys):
    vae, _ = load_autoencoder()
    gen = LatentGenerator(StructureFlow(1, 16, 1, 2, 2, 2.0, 2), SparseLatentDiT(1, 8, 16, 1, 2, 64, 2.0, 2),
                          ["box"], [0.0] * 8, [1.0] * 8, 4, 16)
    with torch.no_grad():
        gen.structure.final.out.bias.fill_(10.0)  # the signal ends far below the threshold: no voxel
    save_generator(tmp_path / "empty.pt", gen, {"state_sha256": vae_digest(vae), "file": "topovae.pt"})
    assert main([str(tmp_path / "out"), "--weights", str(tmp_path / "empty.pt"), "--num", "2", "--steps", "2"]) == 1
    assert "every sample decoded to no surface" in capsys.readouterr().err
    rows = json.loads((tmp_path / "out" / "samples.json").read_text())["samples"]
    assert [r["latent_voxels"] for r in rows] == [0, 0]


@pytest.fixture(scope="module")
def image_weights(tmp_path_factory):
    """A small random generator with the image option (16 x 16 depth images), on the shipped VAE's latents."""
    from topomesh.generation.image_cond import ImageEncoder

    vae, _ = load_autoencoder()
    torch.manual_seed(0)
    gen = LatentGenerator(StructureFlow(2, 16, 1, 2, 2, 2.0, 2, image_dim=8),
                          SparseLatentDiT(2, 8, 16, 1, 2, 64, 2.0, 2, image_dim=8), ["box", "tube"],
                          [0.0] * 8, [1.0] * 8, 4, 16, image_encoder=ImageEncoder(16, 8, 4))
    with torch.no_grad():
        gen.structure.final.out.bias.fill_(-0.5)
    path = tmp_path_factory.mktemp("gen") / "g_image.pt"
    save_generator(path, gen, {"state_sha256": vae_digest(vae), "file": DEFAULT_WEIGHTS.name})
    return path


def test_image_conditioned_run_writes_its_condition_and_reads_it_back(tmp_path, capsys, image_weights):
    from topomesh.generation.condition_input import condition_image
    from topomesh.pretrained import load_autoencoder as load_vae

    box = tmp_path / "box.obj"
    trimesh.creation.box(extents=(1.0, 0.5, 0.3)).export(box)
    out = tmp_path / "out"
    assert main([str(out), "--weights", str(image_weights), "--class", "box", "--num", "2", "--steps", "2",
                 "--image", str(box), "--no-render"]) == 0
    summary = json.loads((out / "samples.json").read_text())
    assert summary["image"] == str(box) and len(summary["samples"]) == 2
    # condition.png holds the box's image, as the training items got theirs; it reads back to within a grey level
    want = condition_image(box, 16, load_vae()[1], 16)
    back = condition_image(out / "condition.png", 16)
    assert back.shape == want.shape == (1, 16, 16) and float((want > 0).float().sum()) > 10
    assert float((back - want).abs().max()) <= 0.5 / 255 + 1e-6
    capsys.readouterr()
    assert main([str(tmp_path / "again"), "--weights", str(image_weights), "--num", "1", "--steps", "1",
                 "--image", str(out / "condition.png"), "--no-render"]) == 0


def test_bad_images_exit_2(tmp_path, capsys, weights, image_weights):
    box = tmp_path / "box.obj"
    trimesh.creation.box().export(box)
    assert main([str(tmp_path / "o"), "--weights", str(weights), "--image", str(box)]) == 2
    assert "trained without image conditioning" in one_error_line(capsys)
    assert main([str(tmp_path / "o"), "--weights", str(image_weights), "--image", str(tmp_path / "none.obj")]) == 2
    assert "--image: file not found" in one_error_line(capsys)
    (tmp_path / "notes.txt").write_text("not an image")
    assert main([str(tmp_path / "o"), "--weights", str(image_weights), "--image", str(tmp_path / "notes.txt")]) == 2
    assert "unsupported --image type" in one_error_line(capsys)
    (tmp_path / "broken.png").write_bytes(b"not a png")
    assert main([str(tmp_path / "o"), "--weights", str(image_weights), "--image", str(tmp_path / "broken.png")]) == 2
    assert "not a readable image" in one_error_line(capsys)
    (tmp_path / "empty.obj").write_text("# nothing\n")
    assert main([str(tmp_path / "o"), "--weights", str(image_weights), "--image", str(tmp_path / "empty.obj")]) == 2
    assert "--image:" in one_error_line(capsys)


def test_image_runs_the_shipped_image_generator_by_default(tmp_path, capsys):
    box = tmp_path / "box.obj"
    trimesh.creation.box(extents=(1.0, 0.5, 0.3)).export(box)
    assert main([str(tmp_path / "out"), "--class", "box", "--num", "1", "--steps", "3", "--image", str(box),
                 "--no-render"]) == 0, capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "samples.json").read_text())
    assert summary["generator"].endswith("generator_image.pt") and summary["samples"][0]["watertight"]
    assert main([str(tmp_path / "o64"), "--res", "64", "--image", str(box)]) == 2
    assert "decodes at 32" in one_error_line(capsys)
