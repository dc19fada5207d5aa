"""python train.py experiment=generator_smoke end to end on CPU: both losses fall, the test samples,
decodes (every sample watertight) and scores each class, the run exports a loadable generator, its
checkpoint exports to the same weights; the generator configs compose and bad ones fail clearly."""

from __future__ import annotations

import csv
import json
import shutil

import pytest
import torch

from tests.lit.cfg import QUIET, compose_cfg
from topomesh.cli.common import ConfigError, build, check_config, init_network
from topomesh.cli.export_generator import main as export_main
from topomesh.cli.train import run_train
from topomesh.generation.generator import build_generator
from topomesh.generation.latent_cache import vae_digest
from topomesh.generation.weights import checkpoint_generator, load_generator, read_generator, save_generator
from topomesh.pretrained import load_autoencoder


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, cache_dir):
    tmp = tmp_path_factory.mktemp("gen_smoke")
    cfg = compose_cfg("train", tmp, ["experiment=generator_smoke", *QUIET, "data.progress=false",
                                         "model.test_stage2=true"], cache=cache_dir)
    metrics = run_train(cfg)
    return tmp / "run", metrics


def test_the_smoke_experiment_trains_and_tests(smoke_run):
    run, metrics = smoke_run
    rows = [r for r in csv.DictReader(open(run / "csv" / "metrics.csv")) if r.get("train/loss/structure")]
    first = [float(r["train/loss/structure"]) + float(r["train/loss/latent"]) for r in rows[:5]]
    last = [float(r["train/loss/structure"]) + float(r["train/loss/latent"]) for r in rows[-5:]]
    assert len(rows) == 30 and sum(last) < sum(first)
    assert metrics["test/watertight"] == 1.0  # closing makes every decoded sample watertight
    assert 0.0 <= metrics["test/1nna"] <= 1.0 and 0.0 < metrics["test/cov"] <= 1.0
    assert metrics["test/num_refs"] == 2 and "val/loss" in metrics
    report = (run / "test" / "generation" / "report.md").read_text()
    assert "| box |" in report and "| tube |" in report and "Baseline" in report
    assert "Stage 2 alone" in report and 0.0 <= metrics["test/stage2/1nna"] <= 1.0
    assert (run / "test" / "generation" / "box.png").is_file()
    assert len(list((run / "test" / "generation" / "samples" / "tube").glob("*.obj"))) == 2
    saved = json.loads((run / "test" / "generation" / "metrics.json").read_text())
    assert saved["mean"]["1nna"] == pytest.approx(metrics["test/1nna"])
    assert set(saved["stage2"]) == {"box", "tube"} and saved["stage2"]["box"]["watertight"] == 1.0
    # the latent voxel sets' structure: the training shapes' are one closed shell each
    assert saved["baseline"]["box"]["components"] == 1.0 and saved["baseline"]["box"]["closed"] == 1.0
    assert 0.0 <= saved["mean"]["closed"] <= 1.0 and "| components | closed |" in report


def test_the_run_exports_the_generator_it_trained(smoke_run, tmp_path):
    run, _ = smoke_run
    gen, info = load_generator(run / "generator.pt")
    assert info.classes == ["box", "tube"] and info.res == 32 and info.latent_res == 8
    assert info.vae_sha256 == vae_digest(load_autoencoder()[0])
    assert "box, tube" in (run / "GENERATOR_CARD.md").read_text()
    # the last checkpoint (loaded with weights_only) holds the same generator
    torch.load(run / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    from_ckpt, config, meta = checkpoint_generator(run / "checkpoints" / "last.ckpt")
    assert meta["global_step"] == 30 and config["vae"]["state_sha256"] == info.vae_sha256
    for k, v in gen.state_dict().items():
        assert torch.equal(v, from_ckpt.state_dict()[k]), k
    # and the export command writes it again, in float16 with a status, with a card
    out = tmp_path / "g16.pt"
    assert export_main([str(run), str(out), "--fp16", "--status", "a test export",
                        "--evaluation", str(run / "test" / "generation" / "metrics.json")]) == 0
    g16, i16 = load_generator(out)
    assert i16.dtype == "float16" and i16.provenance["status"] == "a test export"
    card = (tmp_path / "MODEL_CARD.md").read_text()
    assert "a test export" in card and "| box |" in card
    a = gen.sample(2, "box", steps=2, seed=3)
    b = g16.sample(2, "box", steps=2, seed=3)
    assert all(torch.allclose(x.feats, y.feats, atol=0.05) for x, y in zip(a, b, strict=True)
               if torch.equal(x.coords, y.coords))
    assert export_main([str(tmp_path / "nothing"), str(out)]) == 2


def test_the_run_export_names_the_vae_its_last_test_used(smoke_run, tmp_path):
    # a run re-tested through a decoder-only fine-tune of its VAE: generator.pt (same tensors) names that
    # VAE, the checkpoint still the one it trained with; the export takes the newer identity
    run, _ = smoke_run
    copy = tmp_path / "run"
    shutil.copytree(run / "checkpoints", copy / "checkpoints")
    stored = read_generator(run / "generator.pt")
    gen, _ = load_generator(run / "generator.pt")
    retested = {**stored["config"]["vae"], "state_sha256": "cd" * 32}
    save_generator(copy / "generator.pt", gen, retested, stored["provenance"])
    assert export_main([str(copy), str(tmp_path / "g.pt")]) == 0
    assert load_generator(tmp_path / "g.pt")[1].config["vae"] == retested
    with torch.no_grad():  # another generator's file does not count
        next(gen.parameters()).add_(1.0)
    save_generator(copy / "generator.pt", gen, retested, stored["provenance"])
    assert export_main([str(copy), str(tmp_path / "g2.pt")]) == 0
    assert load_generator(tmp_path / "g2.pt")[1].config["vae"] == stored["config"]["vae"]


def test_generator_experiments_compose_and_check(tmp_path):
    for exp, res in (("generator_smoke", 32), ("generator_procedural", 32), ("generator_procedural_64", 64)):
        cfg = compose_cfg("train", tmp_path, [f"experiment={exp}"])
        check_config(cfg)
        assert cfg.trainer.accelerator == "cpu" and "encoder" not in cfg.model
        assert cfg.data.meshes.res == res
    cfg = compose_cfg("train", tmp_path, ["experiment=generator_smoke", "generator=base"])
    assert cfg.model.dit.channels == 256


@pytest.mark.parametrize(("override", "message"), [
    ("callbacks.teacher_forcing={_target_:topomesh.callbacks.TeacherForcing}",
     r"callbacks\.teacher_forcing drives the Topo-VAE's curriculum"),
    ("data=procedural", r"trains on latents: choose data=latents"),
    ("data.vae=/no/such/vae.pt", r"data\.vae: VAE weights file not found"),
    ("data.meshes.res=48", r"data\.meshes\.res must be a power of two"),
    ("eval_resolutions=[32]", r"eval_resolutions is for the Topo-VAE"),
])
def test_bad_generator_configs_fail_with_the_fix(tmp_path, override, message):
    cfg = compose_cfg("train", tmp_path, ["experiment=generator_smoke", override])
    with pytest.raises(ConfigError, match=message):
        check_config(cfg)


def test_a_resumed_run_trains_exactly_as_an_uninterrupted_one(tmp_path, cache_dir):
    common = ["experiment=generator_smoke", *QUIET, "data.progress=false", "test=false",
              "callbacks.model_checkpoint.every_n_train_steps=6", "trainer.check_val_every_n_epoch=100"]
    run_train(compose_cfg("train", tmp_path / "a", [*common, "trainer.max_steps=12"], cache=cache_dir))
    run_train(compose_cfg("train", tmp_path / "b", [*common, "trainer.max_steps=6"], cache=cache_dir))
    ckpt = tmp_path / "b" / "run" / "checkpoints" / "last.ckpt"
    run_train(compose_cfg("train", tmp_path / "b", [*common, "trainer.max_steps=12", f"ckpt_path={ckpt}"],
                          cache=cache_dir))
    a, _ = load_generator(tmp_path / "a" / "run" / "generator.pt")
    b, _ = load_generator(tmp_path / "b" / "run" / "generator.pt")
    for k, v in a.state_dict().items():
        assert torch.equal(v, b.state_dict()[k]), k


def test_init_weights_starts_a_generator_from_a_file_or_checkpoint(smoke_run, tmp_path, cache_dir):
    run, _ = smoke_run
    trained, _ = load_generator(run / "generator.pt")
    for src in (run / "generator.pt", run / "checkpoints" / "last.ckpt"):
        cfg = compose_cfg("train", tmp_path, ["experiment=generator_smoke", *QUIET, "data.progress=false",
                                              f"init_weights={src}"], cache=cache_dir)
        _, model, _ = build(cfg)
        for k, v in trained.state_dict().items():
            assert torch.allclose(model.generator.state_dict()[k], v.float(), atol=1e-3), (src.name, k)


def _spec_with(gen, **changes) -> dict:
    spec = gen.spec()
    spec.update(changes)
    return spec


def test_init_weights_keeps_the_datas_latent_statistics_and_refuses_other_classes(smoke_run, tmp_path):
    run, _ = smoke_run
    trained, _ = load_generator(run / "generator.pt")
    c = len(trained.latent_mean)
    # the model being trained: same networks, latent statistics of other data (another resolution)
    target = build_generator(_spec_with(trained, latent_mean=[0.5] * c, latent_std=[2.0] * c, res=64,
                                        latent_res=16))
    model = type("Module", (), {"generator": target})()
    init_network(model, str(run / "generator.pt"))
    assert torch.equal(target.latent_mean, torch.full((c,), 0.5))
    assert torch.equal(target.latent_std, torch.full((c,), 2.0))
    key = next(k for k in trained.state_dict() if k not in ("latent_mean", "latent_std"))
    assert torch.allclose(target.state_dict()[key], trained.state_dict()[key])
    # label embeddings are per class: another class order is refused, as is another network width
    model.generator = build_generator(_spec_with(trained, classes=list(reversed(trained.classes))))
    with pytest.raises(ConfigError, match=r"trained on classes \['box', 'tube'\].*same order"):
        init_network(model, str(run / "generator.pt"))
    wider = _spec_with(trained)
    wider["dit"] = {**wider["dit"], "channels": wider["dit"]["channels"] * 2}
    model.generator = build_generator(wider)
    with pytest.raises(ConfigError, match="does not fit this generator"):
        init_network(model, str(run / "generator.pt"))
    with pytest.raises(ConfigError, match="init_weights"):
        init_network(model, str(tmp_path / "missing.pt"))
    # a frozen stage 2 keeps its latent statistics only on the same VAE's latents
    other_vae = {"latent_sha256": "f" * 64}
    model = type("Module", (), {"generator": build_generator(trained.spec()), "trained_stages": ("structure",),
                                "vae_identity": other_vae})()
    with pytest.raises(ConfigError, match=r"stage 2 \(frozen here\).*pass data.vae"):
        init_network(model, str(run / "generator.pt"))
    model.trained_stages = ("structure", "latent")
    init_network(model, str(run / "generator.pt"))
    # a whole stage named new keeps its initialisation, even in another size; the rest loads
    larger = _spec_with(trained)
    larger["structure"] = {**larger["structure"], "channels": larger["structure"]["channels"] * 2}
    model.generator = build_generator(larger)
    fresh = {k: v.clone() for k, v in model.generator.state_dict().items()}
    init_network(model, str(run / "generator.pt"), ["structure"])
    now, old = model.generator.state_dict(), trained.state_dict()
    assert all(torch.equal(now[k], fresh[k]) for k in now if k.startswith("structure."))
    assert all(torch.equal(now[k], old[k]) for k in now if k.startswith("dit."))


def test_a_run_with_the_ema_exports_and_checkpoints_the_average(tmp_path, cache_dir):
    """callbacks.ema: the exported generator.pt is the average, and so is a generator read from the
    checkpoint (export, init_weights), not the checkpoint's raw state_dict."""
    cfg = compose_cfg("train", tmp_path, ["experiment=generator_smoke", *QUIET, "data.progress=false", "test=false",
                                          "trainer.max_steps=6", "callbacks.model_checkpoint.every_n_train_steps=6",
                                          "+callbacks.ema._target_=topomesh.callbacks.ema.EMA",
                                          "+callbacks.ema.decay=0.9"], cache=cache_dir)
    run_train(cfg)
    run = tmp_path / "run"
    exported, _ = load_generator(run / "generator.pt")
    from_ckpt, _, meta = checkpoint_generator(run / "checkpoints" / "last.ckpt")
    assert meta["global_step"] == 6
    raw = torch.load(run / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)["state_dict"]
    differs = 0
    for k, v in exported.state_dict().items():
        assert torch.equal(v, from_ckpt.state_dict()[k]), k
        differs += not torch.equal(v, raw[f"generator.{k}"])
    assert differs > 0  # the average is not the last step's weights


def test_a_new_structure_stage_trains_beside_a_frozen_dit(smoke_run, tmp_path, cache_dir):
    """init_weights + init_new + trained_stages: the file's DiT stays as it was, stage 1 (with the new
    full-resolution refinement, started at zero) trains; stage 2 alone is scored in the test."""
    run, _ = smoke_run
    trained, _ = load_generator(run / "generator.pt")
    cfg = compose_cfg("train", tmp_path, ["experiment=generator_smoke", *QUIET, "data.progress=false",
                                          f"init_weights={run / 'generator.pt'}", "init_new=[structure.refine]",
                                          "model.structure.conv_blocks=1", "model.trained_stages=[structure]",
                                          "trainer.max_steps=6", "test=false"], cache=cache_dir)
    run_train(cfg)
    new, info = load_generator(tmp_path / "run" / "generator.pt")
    assert info.config["generator"]["structure"]["conv_blocks"] == 1
    old, now = trained.state_dict(), new.state_dict()
    assert all(torch.equal(now[k], old[k]) for k in old if k.startswith("dit."))
    assert any(not torch.equal(now[k], old[k]) for k in old if k.startswith("structure."))
    assert float(now["structure.refine.out.weight"].abs().max()) > 0  # the zero-started refinement learnt


@pytest.mark.parametrize(("overrides", "message"), [
    (["init_new=[structure.refine]"], "init_weights is not set"),
    (["init_new=[structure.nothing]", "init_weights=GEN"], "has no module 'structure.nothing'"),
    (["model.structure.conv_blocks=1", "init_weights=GEN"], "first mismatch: structure.refine"),
    (["init_weights=shipped7"], r"no generator is shipped for res 7; shipped: \[32, 64\]"),
])
def test_bad_init_new_fails_with_the_reason(smoke_run, tmp_path, overrides, message):
    gen = str(smoke_run[0] / "generator.pt")
    cfg = compose_cfg("train", tmp_path, ["experiment=generator_smoke", *(o.replace("GEN", gen) for o in overrides)])
    with pytest.raises(ConfigError, match=message):
        build(cfg)


def test_trained_stages_must_name_stages():
    from topomesh.generation.latent_flow_module import LatentFlowModule

    with pytest.raises(ValueError, match=r"trained_stages must name some of \['structure', 'latent'\]"):
        LatentFlowModule({}, {}, ["a"], 4, [0.0] * 4, [1.0] * 4, 8, 32, trained_stages=["dit"])


def test_the_image_option_trains_from_a_class_generator_and_exports_its_encoder(smoke_run, tmp_path, cache_dir):
    """model.image + init_new: the run starts from a class-conditional file, conditions every item on its
    reference cloud's depth image, and the exported generator has the image option; its learnt image
    projections are no longer zero."""
    run, _ = smoke_run
    cfg = compose_cfg("train", tmp_path, ["experiment=generator_smoke", *QUIET, "data.progress=false", "test=false",
                                          f"init_weights={run / 'generator.pt'}",
                                          "init_new=[image_encoder,structure.cond.image_proj,dit.cond.image_proj]",
                                          "model.image={size: 16, dim: 8, channels: 4}",
                                          "trainer.max_steps=6"], cache=cache_dir)
    run_train(cfg)
    gen, info = load_generator(tmp_path / "run" / "generator.pt")
    assert gen.image_size == 16 and info.config["generator"]["image"]["dim"] == 8
    for stage in (gen.structure, gen.dit):
        assert float(stage.cond.image_proj.weight.abs().max()) > 0
    images = torch.rand(2, 1, 16, 16)
    assert len(gen.sample(2, gen.classes[0], steps=2, images=images)) == 2
