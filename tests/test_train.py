"""End-to-end training on CPU: the smoke experiment learns, tests from its checkpoint, resumes exactly,
and the CLI (single run, multirun, bad config) behaves."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import lightning as L
import pytest
import torch

from tests.lit.cfg import QUIET, compose_cfg
from topomesh.cli.common import ConfigError, build
from topomesh.cli.eval import run_eval
from topomesh.cli.train import run_train

REPO = Path(__file__).resolve().parents[1]
METRICS = ("cd", "f1", "f1_sharp", "anc")


class LossRecorder(L.Callback):
    """Training loss of every optimisation step, by the global step it was computed at."""

    def __init__(self):
        self.losses: dict[int, float] = {}

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        loss = outputs["loss"] if isinstance(outputs, dict) else outputs
        self.losses[trainer.global_step - 1] = float(loss.detach())


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, cache_dir):
    """The smoke experiment, trained and tested once for the tests of this module."""
    tmp = tmp_path_factory.mktemp("smoke")
    cfg = compose_cfg("train", tmp, ["experiment=smoke", *QUIET], cache=cache_dir)
    rec = LossRecorder()
    metrics = run_train(cfg, extra_callbacks=[rec])
    return tmp / "run", metrics, rec.losses


def test_smoke_training_makes_the_loss_fall_and_writes_artifacts(smoke_run):
    run, metrics, losses = smoke_run
    steps = sorted(losses)
    assert steps == list(range(30))
    first, last = sum(losses[s] for s in steps[:3]) / 3, sum(losses[s] for s in steps[-3:]) / 3
    assert all(math.isfinite(v) for v in losses.values())
    assert last < 0.85 * first, (first, last)
    assert (run / "checkpoints" / "last.ckpt").is_file()
    renders = sorted((run / "val").rglob("*.png"))
    assert renders and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in renders)
    assert sorted((run / "val").rglob("*.obj")) and sorted((run / "val").rglob("*.glb"))
    for k in METRICS:
        assert math.isfinite(metrics[f"test/{k}"]) and math.isfinite(metrics[f"val/{k}"])
    assert {f"train/loss/{t}" for t in ("topo", "vert", "normal", "occ", "con", "reg", "kl")} <= set(metrics)
    report = run / "test" / "report" / "report.md"
    assert report.is_file() and "renders/" in report.read_text()
    assert json.loads((run / "metrics.json").read_text())["test/cd"] == pytest.approx(metrics["test/cd"])


def test_exported_test_meshes_are_in_the_input_coordinates(smoke_run, cache_dir):
    import trimesh

    from topomesh import codec

    run, _, _ = smoke_run
    (gt_obj,) = sorted((run / "test" / "gt").glob("*.obj"))
    (dmc,) = sorted((cache_dir / "prepared").glob(f"procedural-s0-n1-r16-*/items/{gt_obj.stem}.dmc"))
    world = codec.decode(dmc.read_bytes()).to_mesh(world=True)  # the remeshed GT in the input's frame
    bounds = torch.stack((world.verts.min(0).values, world.verts.max(0).values)).numpy()
    gt = trimesh.load(gt_obj, process=False)
    assert abs(gt.bounds - bounds).max() < 1e-5, (gt.bounds, bounds)  # not grid units (0..16)
    pred = trimesh.load(run / "test" / "pred" / gt_obj.name, process=False)
    # the same frame (a 30-step model is coarse; grid units would be off by ~10 voxels)
    assert abs(pred.bounds - bounds).max() < 4 * codec.decode(dmc.read_bytes()).voxel_size


def test_test_from_saved_checkpoint_returns_the_metrics(smoke_run, tmp_path, cache_dir):
    run, metrics, _ = smoke_run
    cfg = compose_cfg("eval", tmp_path, [f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}", *QUIET[:3]],
                      cache=cache_dir)
    out = run_eval(cfg)
    for k in METRICS:
        assert math.isfinite(out[f"test/{k}"])
        # the same final weights and seeded metric sampling as the training run's own test
        assert out[f"test/{k}"] == pytest.approx(metrics[f"test/{k}"], rel=1e-5, abs=1e-7)
    assert 0.0 <= out["test/f1"] <= 1.0 and 0.0 <= out["test/anc"] <= 1.0 and out["test/cd"] > 0
    assert (tmp_path / "run" / "test" / "report" / "report.md").is_file()
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["test/f1"] == pytest.approx(out["test/f1"])


def test_eval_scores_the_closed_meshes_when_told(smoke_run, tmp_path, cache_dir):
    """model.close_holes=true: the exported and scored predictions are watertight, as
    topomesh-reconstruct writes them; false (the default) keeps the decoder's mesh, open where it
    pruned a cell."""
    import trimesh

    run, _, _ = smoke_run
    open_edges = {}
    for close in (True, False):
        out_dir = tmp_path / str(close)
        overrides = [f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}", f"model.close_holes={close}", *QUIET]
        run_eval(compose_cfg("eval", out_dir, overrides, cache=cache_dir), overrides)
        preds = [trimesh.load(p, process=False) for p in sorted((out_dir / "run" / "test" / "pred").glob("*.obj"))]
        assert preds
        open_edges[close] = sum(int((trimesh.grouping.group_rows(m.edges_sorted, require_count=1)).size)
                                for m in preds)
    assert open_edges[True] == 0 and open_edges[False] > 0


def test_eval_with_the_training_experiment_reproduces_the_test_metrics(smoke_run, tmp_path, cache_dir):
    """python eval.py experiment=smoke ckpt_path=<a smoke run>: the overrides it trained with evaluate too."""
    run, metrics, _ = smoke_run
    overrides = ["experiment=smoke", f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}", *QUIET]
    out = run_eval(compose_cfg("eval", tmp_path, overrides, cache=cache_dir), overrides)
    for k in METRICS:
        assert out[f"test/{k}"] == pytest.approx(metrics[f"test/{k}"], rel=1e-5, abs=1e-7)


def test_eval_on_a_mesh_folder_of_a_run_trained_on_procedural_shapes(smoke_run, tmp_path, cache_dir):
    """data=mesh_folder replaces the run's procedural source; the run's model and resolution stay."""
    from topomesh.data.procedural import write_cad_shapes

    run, _, _ = smoke_run
    folder = tmp_path / "cad_shapes"  # not "meshes": another test counts the session cache's folder-meshes-*
    folder.mkdir()
    write_cad_shapes(folder, 2, seed=11)
    overrides = [f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}", "data=mesh_folder", f"data.source.root={folder}",
                 "data.limit=null", "data.num_test=2", *QUIET]
    out = run_eval(compose_cfg("eval", tmp_path, overrides, cache=cache_dir), overrides)
    assert all(math.isfinite(out[f"test/{k}"]) for k in ("cd", "f1", "anc"))
    names = {p.stem for p in (tmp_path / "run" / "test" / "gt").glob("*.obj")}
    assert names == {p.stem for p in folder.iterdir()}, names  # the folder's meshes, not procedural items
    assert len(list((cache_dir / "prepared").glob("folder-cad_shapes-r16-*"))) == 1  # remeshed at the run's res 16


@pytest.mark.parametrize("ckpt_step", [3, 4])  # the end of epoch 0, and mid-epoch 1
def test_resume_continues_at_the_same_step_with_the_same_loss(tmp_path, cache_dir, ckpt_step):
    common = ["experiment=smoke", *QUIET, "test=false", "trainer.max_steps=8", "data.repeat=1",
              "data.limit=3", "trainer.check_val_every_n_epoch=100",
              f"callbacks.model_checkpoint.every_n_train_steps={ckpt_step}", "callbacks.lr_monitor=null"]
    full = LossRecorder()
    run_train(compose_cfg("train", tmp_path / "a", common, cache=cache_dir), extra_callbacks=[full])
    ckpt = tmp_path / "a" / "run" / "checkpoints" / f"step{ckpt_step:07d}.ckpt"
    assert ckpt.is_file() and sorted(full.losses) == list(range(8))
    resumed = LossRecorder()
    run_train(compose_cfg("train", tmp_path / "b", [*common, f"ckpt_path={ckpt}"], cache=cache_dir),
              extra_callbacks=[resumed])
    assert sorted(resumed.losses) == list(range(ckpt_step, 8))
    for s in range(ckpt_step, 8):
        assert resumed.losses[s] == pytest.approx(full.losses[s], rel=1e-6), s
    assert len(set(full.losses.values())) == 8  # every step differs: the comparison is not vacuous


def _cli(args: list[str], tmp: Path, cache: Path, timeout: int = 240, script: str = "train.py"):
    env = {**os.environ, "TOPOMESH_CACHE_DIR": str(cache), "OMP_NUM_THREADS": "1", "WANDB_MODE": "offline",
           "HYDRA_FULL_ERROR": "0"}
    return subprocess.run([sys.executable, str(REPO / script), *args], cwd=tmp, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_eval_cli_reads_the_run_config_and_applies_overrides(smoke_run, tmp_path, cache_dir):
    run, metrics, _ = smoke_run
    out = tmp_path / "ev"
    r = _cli([f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}", f"hydra.run.dir={out}", "model.metrics.points=2000",
              "trainer.enable_progress_bar=false"], tmp_path, cache_dir, script="eval.py")
    assert r.returncode == 0, r.stderr[-3000:]
    m = json.loads((out / "metrics.json").read_text())
    assert all(math.isfinite(m[f"test/{k}"]) for k in METRICS)
    saved = (out / "config.yaml").read_text()
    assert "points: 2000" in saved and "res: 16" in saved  # the smoke run's data, this command's override
    assert m["test/cd"] != pytest.approx(metrics["test/cd"], rel=1e-9)  # fewer metric samples: other numbers
    assert (out / "test" / "report" / "report.md").is_file()
    r = _cli([f"ckpt_path={tmp_path / 'none.ckpt'}", f"hydra.run.dir={out}"], tmp_path, cache_dir, script="eval.py")
    assert r.returncode == 2 and "topomesh-evaluate: error: ckpt_path: checkpoint not found" in r.stderr


def test_train_script_prepares_with_worker_processes(tmp_path):
    """Preparation workers are spawned: they import train.py again, which must not start a second run."""
    run = tmp_path / "r"
    r = _cli(["experiment=smoke", "data.prepare_workers=1", "trainer.max_steps=2", "test=false",
              f"hydra.run.dir={run}", "trainer.enable_progress_bar=false"], tmp_path, tmp_path / "fresh-cache")
    assert r.returncode == 0, r.stderr[-3000:]
    assert (run / "checkpoints" / "last.ckpt").is_file() and "bootstrapping phase" not in r.stderr


def test_init_weights_starts_a_new_run_from_a_checkpoint(smoke_run, tmp_path, cache_dir):
    run, _, _ = smoke_run
    ckpt = run / "checkpoints" / "last.ckpt"
    cfg = compose_cfg("train", tmp_path, ["experiment=smoke", *QUIET, f"init_weights={ckpt}"], cache=cache_dir)
    _, model, _ = build(cfg)
    saved = torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]
    own = model.net.state_dict()
    assert all(torch.equal(own[k], saved[f"net.{k}"]) for k in own)
    fresh = build(compose_cfg("train", tmp_path, ["experiment=smoke", *QUIET], cache=cache_dir))[1].net.state_dict()
    assert not all(torch.equal(own[k], fresh[k]) for k in own)  # not what a fresh model starts from
    # another architecture does not fit: one line naming the first mismatching tensor
    cfg = compose_cfg("train", tmp_path, ["experiment=smoke", *QUIET, f"init_weights={ckpt}",
                                          "model.encoder.out_channels=24"], cache=cache_dir)
    with pytest.raises(ConfigError, match="does not fit this model"):
        build(cfg)


def test_init_weights_shipped_starts_from_the_package_weights(tmp_path, cache_dir):
    from topomesh.pretrained.weights import load_autoencoder

    cfg = compose_cfg("train", tmp_path, ["experiment=corpus_vae_cpu_finetune", "data.source.sources.shared=null",
                                          *QUIET], cache=cache_dir)
    assert cfg.init_weights == "shipped"
    _, model, _ = build(cfg)
    shipped, _ = load_autoencoder()
    ref = shipped.state_dict()
    assert all(torch.equal(t, ref[k]) for k, t in model.net.state_dict().items())


def test_cli_rejects_bad_config_with_a_clear_message(tmp_path, cache_dir):
    r = _cli(["data.res=48", f"hydra.run.dir={tmp_path / 'r'}"], tmp_path, cache_dir)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "topomesh-train: error: data.res must be a power of two" in r.stderr
    assert "Traceback" not in r.stderr
    r = _cli(["decoder=nope", f"hydra.run.dir={tmp_path / 'r'}"], tmp_path, cache_dir)
    assert r.returncode != 0 and "Could not find 'decoder/nope'" in r.stderr


def test_multirun_over_decoders_completes(tmp_path, cache_dir):
    sweep = tmp_path / "sweep"
    r = _cli(["-m", "decoder=flexi,flexi_decoupled", "experiment=smoke", "trainer.max_steps=2", "test=false",
              "trainer.enable_progress_bar=false", "data.progress=false", f"hydra.sweep.dir={sweep}"],
             tmp_path, cache_dir, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    for job, target in (("0", "FlexiDecoder"), ("1", "FlexiDecoupledDecoder")):
        cfg = (sweep / job / "config.yaml").read_text()
        assert f"decoder.{'flexi' if job == '0' else 'flexi_decoupled'}.{target}" in cfg
        assert (sweep / job / "checkpoints" / "last.ckpt").is_file()
        m = json.loads((sweep / job / "metrics.json").read_text())
        assert math.isfinite(m["train/loss"])


def test_training_on_a_mesh_folder_and_on_its_prepared_folder(tmp_path, cache_dir, shared_meshes):
    """data=mesh_folder on real meshes (a soup among them), then data=prepared on the cache it made."""
    import shutil

    from topomesh.data import manifest as mf

    folder = tmp_path / "meshes"
    folder.mkdir()
    for name in ("fandisk.obj", "plate_holes.stl", "soup.stl"):
        shutil.copy(shared_meshes / name, folder / name)
    short = ["experiment=smoke", *QUIET, "test=false", "trainer.max_steps=3", "data.repeat=1", "data.limit=null",
             "trainer.check_val_every_n_epoch=1", "callbacks.lr_monitor=null"]
    m = run_train(compose_cfg("train", tmp_path / "a", [*short, "data=mesh_folder", f"data.source.root={folder}"],
                              cache=cache_dir))
    assert math.isfinite(m["train/loss"]) and math.isfinite(m["val/cd"])
    prepared = sorted((cache_dir / "prepared").glob("folder-meshes-r16-linf-*"))
    assert len(prepared) == 1 and [r["id"] for r in mf.read_manifest(prepared[0])] == ["fandisk", "plate_holes",
                                                                                         "soup"]
    m = run_train(compose_cfg("train", tmp_path / "b", [*short, "data=prepared", f"data.source.root={prepared[0]}"],
                              cache=cache_dir))
    assert math.isfinite(m["train/loss"]) and math.isfinite(m["val/cd"])
    assert {p.stem for p in (tmp_path / "b" / "run" / "val").rglob("*.png")} == {"fandisk"}  # val: first item


@pytest.mark.slow
def test_demo_experiment_trains_and_writes_the_report(tmp_path, cache_dir):
    """The README's main command (python train.py experiment=demo), about 2-3 minutes on 2 CPU cores."""
    r = _cli(["experiment=demo", f"hydra.run.dir={tmp_path / 'demo'}", "trainer.enable_progress_bar=false"],
             tmp_path, cache_dir, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    run = tmp_path / "demo"
    m = json.loads((run / "metrics.json").read_text())
    assert m["test/f1"] > 0.5 and m["test/cd"] < 0.05, m  # 6 overfit shapes: measured F1 0.72, CD 0.016
    report = (run / "test" / "report" / "report.md").read_text()
    assert report.count("![") >= 3 and len(list((run / "test" / "report" / "renders").glob("*.png"))) >= 1
