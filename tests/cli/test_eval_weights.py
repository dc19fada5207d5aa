"""``python eval.py ckpt_path=<shipped weights> data=mesh_folder data.source.root=DIR``: the network,
data and metric settings come from the weights file; this command line picks the meshes."""

from __future__ import annotations

import json
import math

import pytest

from tests.lit.cfg import QUIET, compose_cfg
from topomesh.cli.common import ConfigError
from topomesh.cli.eval import run_eval, weights_eval_config
from topomesh.pretrained.weights import DEFAULT_WEIGHTS, is_weights_file, load_autoencoder


def command(tmp_path, meshes, extra=()) -> list[str]:
    return [f"ckpt_path={DEFAULT_WEIGHTS}", "data=mesh_folder", f"data.source.root={meshes}",
            "data.source.include=[fandisk.obj]", "data.holdout=false", *QUIET, *extra]


def test_the_shipped_weights_evaluate_a_folder(tmp_path, shared_meshes):
    cmd = command(tmp_path, shared_meshes, ["data.res=32", "model.metrics.points=2000"])
    metrics = run_eval(compose_cfg("eval", tmp_path, cmd), cmd)
    assert metrics["test/num_meshes"] == 1 and 0.0 <= metrics["test/f1"] <= 1.0 and math.isfinite(metrics["test/cd"])
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert saved["test/f1"] == pytest.approx(metrics["test/f1"])
    assert (tmp_path / "run" / "test" / "report" / "metrics.csv").is_file()


def test_weights_settings_apply_under_the_command_line(tmp_path, shared_meshes):
    _, info = load_autoencoder(DEFAULT_WEIGHTS)
    cmd = command(tmp_path, shared_meshes, ["model.metrics.points=1234"])
    cfg = weights_eval_config(compose_cfg("eval", tmp_path, cmd), cmd, info)
    assert cfg.data.res == info.default_res and cfg.data.samples == info.data["samples"]
    assert cfg.model.metrics.points == 1234 and cfg.model.metrics.tau == info.metrics["tau"]
    assert cfg.remesher.distance == info.remesher["distance"] and cfg.callbacks is None
    cmd = command(tmp_path, shared_meshes, ["decoder=flexi"])
    with pytest.raises(ConfigError, match="network comes from the weights file"):
        weights_eval_config(compose_cfg("eval", tmp_path, cmd), cmd, info)


def test_a_lightning_checkpoint_is_not_a_weights_file(tmp_path):
    assert is_weights_file(DEFAULT_WEIGHTS)
    (tmp_path / "x.pt").write_bytes(b"not a torch file")
    assert not is_weights_file(tmp_path / "x.pt")
