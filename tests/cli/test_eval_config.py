"""The config that evaluating a checkpoint runs: the training run's settings, with this command line's picks on
top (a data option replaces the run's source, never merges into it; key overrides apply; a model group is an
error, not a silent drop). The run folders here hold only a saved config and an empty checkpoint file."""

from __future__ import annotations

from pathlib import Path

import hydra
import pytest
from omegaconf import OmegaConf

from tests.lit.cfg import compose_cfg
from topomesh.cli.common import ConfigError, build
from topomesh.cli.eval import apply_train_config, eval_config, split_overrides
from topomesh.data.sources import MeshFolderSource, ProceduralSource


def fake_run(tmp: Path, overrides: list[str]) -> Path:
    """A run folder as topomesh-train leaves it (config.yaml, checkpoints/last.ckpt); returns the checkpoint."""
    run = tmp / "trained"
    (run / "checkpoints").mkdir(parents=True)
    OmegaConf.save(compose_cfg("train", tmp, overrides), run / "config.yaml")
    ckpt = run / "checkpoints" / "last.ckpt"
    ckpt.write_bytes(b"")
    return ckpt


def evaluated(tmp: Path, ckpt: Path, overrides: list[str]):
    """The config ``python eval.py ckpt_path=<ckpt> <overrides>`` runs."""
    command = [f"ckpt_path={ckpt}", *overrides]
    return eval_config(compose_cfg("eval", tmp / "eval", command), command)


@pytest.fixture
def procedural_run(tmp_path) -> Path:
    return fake_run(tmp_path, ["experiment=smoke", "seed=5", "data.samples=1024"])


def test_another_data_option_replaces_the_source_and_keeps_the_run_settings(tmp_path, procedural_run):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    cfg = evaluated(tmp_path, procedural_run, ["data=mesh_folder", f"data.source.root={meshes}"])
    assert set(cfg.data.source) == {"_target_", "root", "include"}  # nothing of the procedural source is left
    src = hydra.utils.instantiate(cfg.data.source)
    assert isinstance(src, MeshFolderSource) and Path(src.root) == meshes
    # the model and the rest of the data settings are still the run's (smoke: res 16, tiny channels)
    assert cfg.data.res == 16 and cfg.data.samples == 1024 and cfg.seed == 5
    assert list(cfg.model.encoder.channels) == [8, 16, 16] and cfg.model.encoder.res == 16
    assert isinstance(hydra.utils.instantiate(cfg.data).source, MeshFolderSource)


def test_a_picked_source_is_tested_whole_unless_told_otherwise(tmp_path, procedural_run):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    cfg = evaluated(tmp_path, procedural_run, ["data=mesh_folder", f"data.source.root={meshes}"])
    assert cfg.data.holdout is False and cfg.data.num_test is None  # a folder to evaluate: every mesh
    cfg = evaluated(tmp_path, procedural_run, ["data=mesh_folder", f"data.source.root={meshes}", "data.num_test=3"])
    assert cfg.data.num_test == 3
    cfg = evaluated(tmp_path, procedural_run, [])  # the run's own source: its held-out split as trained
    assert cfg.data.num_test == 1


def test_a_corpus_is_evaluated_without_preparing_its_training_items(tmp_path, procedural_run):
    assert evaluated(tmp_path, procedural_run, []).data.source.get("prepare_splits") is None  # not a corpus
    run = fake_run(tmp_path / "corpus", ["data=corpus"])
    assert list(evaluated(tmp_path, run, []).data.source.prepare_splits) == ["test"]
    cfg = evaluated(tmp_path, run, ["data=corpus", "data.source.test_split=train"])  # the train / held-out gap
    assert list(cfg.data.source.prepare_splits) == ["test"] and cfg.data.source.test_split == "train"
    assert evaluated(tmp_path, run, ["+data.source.prepare_splits=null"]).data.source.prepare_splits is None


def test_a_source_option_and_its_keys_replace_the_source(tmp_path, procedural_run):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    cfg = evaluated(tmp_path, procedural_run, ["data/source=mesh_folder", f"data.source.root={meshes}",
                                               "data.source.include=[a.obj]"])
    assert cfg.data.source._target_.endswith("MeshFolderSource") and list(cfg.data.source.include) == ["a.obj"]


def test_the_same_data_option_keeps_the_run_data_and_applies_key_overrides(tmp_path, procedural_run):
    cfg = evaluated(tmp_path, procedural_run, ["data.source.kinds=[box]", "seed=7", "model.metrics.points=123"])
    assert isinstance(hydra.utils.instantiate(cfg.data.source), ProceduralSource)
    assert list(cfg.data.source.kinds) == ["box"] and cfg.seed == 7 and cfg.model.metrics.points == 123
    assert cfg.data.res == 16 and cfg.data.source.seed == 7  # the source's ${seed} follows this command's seed


def test_a_run_on_a_mesh_folder_evaluated_on_procedural_shapes(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    ckpt = fake_run(tmp_path, ["experiment=smoke", "data=mesh_folder", f"data.source.root={meshes}",
                               "data.source.include=[x.obj]"])
    cfg = evaluated(tmp_path, ckpt, ["data=procedural"])
    assert isinstance(hydra.utils.instantiate(cfg.data.source), ProceduralSource)
    assert "root" not in cfg.data.source and "include" not in cfg.data.source


def test_deleting_a_key_and_picking_a_remesher(tmp_path):
    ckpt = fake_run(tmp_path, ["experiment=smoke", "data.source.kinds=[box]"])
    cfg = evaluated(tmp_path, ckpt, ["~data.source.seed", "remesher=l2"])
    assert "seed" not in cfg.data.source and list(cfg.data.source.kinds) == ["box"] and cfg.data.res == 16
    assert cfg.remesher.distance == "l2" and cfg.data.remesher.distance == "l2"  # data.remesher is ${remesher}
    assert evaluated(tmp_path / "b", ckpt, []).remesher.distance == "linf"  # the run's


def test_picking_a_model_part_is_an_error_not_a_silent_drop(tmp_path, procedural_run):
    with pytest.raises(ConfigError, match=r"decoder=\.\.\.: the model comes from the training run.*use_train_config"):
        evaluated(tmp_path, procedural_run, ["decoder=flexi"])
    cfg = evaluated(tmp_path, procedural_run, ["decoder=flexi", "use_train_config=false"])
    assert cfg.model.decoder._target_.endswith(".FlexiDecoder")


def test_the_run_with_its_callbacks_evaluates_without_them(tmp_path):
    ckpt = fake_run(tmp_path, ["experiment=smoke", "callbacks=curriculum", "model.gt_band=1",
                               "callbacks.progressive_resolution.stages=[[0,16],[5,32]]"])
    cfg = evaluated(tmp_path, ckpt, ["experiment=smoke", "eval_resolutions=trained"])
    assert cfg.callbacks is None and list(cfg.eval_resolutions) == [16, 32] and cfg.model.gt_band == 1
    _, _, trainer = build(cfg)
    assert not any(type(c).__module__.startswith("topomesh.callbacks") for c in trainer.callbacks)


def test_split_overrides():
    groups, values = split_overrides(["data=mesh_folder", "+data/source=prepared", "experiment=smoke", "seed=1",
                                      "data.res=32", "~data.source.include", "model.metrics.points=5"])
    assert groups == {"data", "data/source", "experiment"}
    assert values == ["seed=1", "data.res=32", "~data.source.include", "model.metrics.points=5"]


def test_without_a_run_config_the_command_settings_are_used(tmp_path, caplog):
    cfg = compose_cfg("eval", tmp_path, [f"ckpt_path={tmp_path / 'a' / 'b' / 'c.ckpt'}", "data.res=32"])
    assert apply_train_config(cfg, ["data.res=32"]).data.res == 32
    assert "no training config beside" in caplog.text
