"""A Lightning checkpoint of a tiny training run -> topomesh-export-weights -> a weights file that
loads (weights_only) and computes what the checkpoint computes; its reference metrics are measured on
the written file; a checkpoint with a pickled custom class is refused; topomesh-reconstruct reads a
run's checkpoint through its config.yaml."""

from __future__ import annotations

import json

import pytest
import torch
import trimesh

from tests.helpers import assert_valid_mesh
from tests.lit.cfg import QUIET, compose_cfg
from tests.pretrained.nets import outputs
from tests.pretrained.unsafe import RAN, Payload
from topomesh.cli import export_weights
from topomesh.cli import reconstruct as cli
from topomesh.cli.train import run_train
from topomesh.pretrained.export import measure_references
from topomesh.pretrained.weights import WeightsError, load_autoencoder, read_weights


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, cache_dir):
    """The smoke run (30 steps at res 16, seconds) with its config.yaml and checkpoints/last.ckpt."""
    tmp = tmp_path_factory.mktemp("tiny_run")
    cfg = compose_cfg("train", tmp, ["experiment=smoke", *QUIET, "test=false"], cache=cache_dir)
    run_train(cfg)
    run = tmp / "run"
    assert (run / "checkpoints" / "last.ckpt").is_file() and (run / "config.yaml").is_file()
    return run


@pytest.fixture(scope="module")
def box_mesh(tmp_path_factory):
    path = tmp_path_factory.mktemp("box") / "box.obj"
    trimesh.creation.box(extents=(1.0, 0.6, 0.4)).export(path)
    return path


def test_checkpoint_exports_and_computes_what_the_checkpoint_computes(tiny_run, tmp_path, capsys):
    out = tmp_path / "w.pt"
    assert export_weights.main([str(tiny_run), str(out), "--resolutions", "16,32", "--default-res", "16"]) == 0
    printed = capsys.readouterr().out
    assert f"{out.stat().st_size} bytes" in printed and "float32" in printed
    ckpt = tiny_run / "checkpoints" / "last.ckpt"
    from_ckpt, ckpt_info = load_autoencoder(ckpt, config=export_weights.checkpoint_weights_config(ckpt))
    shipped, info = load_autoencoder(out)
    assert ckpt_info.source == "lightning" and info.source == "weights"
    a, b = outputs(from_ckpt), outputs(shipped)
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert info.resolutions == [16, 32] and info.default_res == 16 and info.data["res"] == 16
    assert "samples_res" not in info.data  # the run left data.samples_res null
    assert info.config["network"]["encoder"]["_target_"].startswith("topomesh.models.")
    prov = info.provenance
    assert prov["checkpoint"]["global_step"] == 30 and prov["training"]["data"]["res"] == 16
    assert prov["training"]["trainer"]["max_steps"] == 30
    json.dumps(prov)  # plain values only


def test_fp16_export_is_smaller_and_stores_measured_references(tiny_run, tmp_path, box_mesh):
    out16, out32 = tmp_path / "w16.pt", tmp_path / "w32.pt"
    args = [str(tiny_run), "--resolutions", "16", "--default-res", "16"]
    assert export_weights.main([args[0], str(out32), *args[1:]]) == 0
    assert export_weights.main([args[0], str(out16), *args[1:], "--fp16", "--reference", str(box_mesh),
                                "--card", str(tmp_path / "card.md"), "--status", "a test model"]) == 0
    assert out16.stat().st_size < 0.7 * out32.stat().st_size
    (ref,) = read_weights(out16)["provenance"]["reference"]
    assert ref["mesh"] == "box.obj" and ref["res"] == 16 and ref["faces"] > 0
    assert set(ref["metrics"]) >= {"cd", "f1", "f1_sharp", "anc"}
    # measured on the written (float16) file: measuring again gives the same numbers
    (again,) = measure_references(out16, [box_mesh], res=16)
    assert again["metrics"] == ref["metrics"] and again["metrics_remeshed"] == ref["metrics_remeshed"]
    card = (tmp_path / "card.md").read_text()
    assert "a test model" in card and "box.obj" in card and f"{ref['metrics']['f1']:.4g}" in card


def test_a_checkpoint_with_a_pickled_class_is_refused(tiny_run, tmp_path, capsys):
    ckpt = torch.load(tiny_run / "checkpoints" / "last.ckpt", weights_only=True)
    ckpt["callbacks"] = {"Evil": Payload()}
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    torch.save(ckpt, run / "checkpoints" / "last.ckpt")
    (run / "config.yaml").write_text((tiny_run / "config.yaml").read_text())
    assert export_weights.main([str(run), str(tmp_path / "w.pt")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "refused" in err and "_record_call" in err
    with pytest.raises(WeightsError, match="refused"):
        load_autoencoder(run / "checkpoints" / "last.ckpt", config=export_weights.checkpoint_weights_config)
    assert RAN == [] and not (tmp_path / "w.pt").exists()


def test_export_errors_exit_2(tiny_run, tmp_path, capsys):
    cases = [([str(tmp_path / "nothing"), str(tmp_path / "w.pt")], "no such run folder"),
             ([str(tiny_run), str(tmp_path / "w.bin")], "must be a .pt"),
             ([str(tmp_path), str(tmp_path / "w.pt")], "without checkpoints/last.ckpt")]
    lone = tmp_path / "lone.ckpt"
    lone.write_bytes((tiny_run / "checkpoints" / "last.ckpt").read_bytes())
    cases.append(([str(lone), str(tmp_path / "w.pt")], "no config.yaml"))
    for argv, message in cases:
        assert export_weights.main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, err


def test_reconstruct_cli_reads_a_run_checkpoint_with_its_config(tiny_run, tmp_path, box_mesh, capsys):
    out = tmp_path / "box.ply"
    ckpt = tiny_run / "checkpoints" / "last.ckpt"
    assert cli.main([str(box_mesh), str(out), "--ckpt", str(ckpt), "--res", "16", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["weights"] == str(ckpt) and report["res"] == 16 and report["faces"] > 0
    mesh = trimesh.load(out, process=False)
    assert_valid_mesh(torch.as_tensor(mesh.vertices), torch.as_tensor(mesh.faces), watertight=True)


def test_trained_resolutions_count_the_stages_and_the_replayed_ones(tmp_path):
    cfg = compose_cfg("train", tmp_path, ["experiment=corpus_vae_cpu_128"])
    assert export_weights.trained_resolutions(cfg) == [32, 64, 128]
    assert export_weights.trained_resolutions(compose_cfg("train", tmp_path, ["experiment=corpus_vae_cpu_64"])) == [64]


def test_a_run_with_samples_res_exports_it(tiny_run):
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(tiny_run / "config.yaml")
    cfg.data.samples_res = 16
    assert export_weights.weights_config(cfg)["data"]["samples_res"] == 16

