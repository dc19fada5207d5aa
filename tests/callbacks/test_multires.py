"""Multi-resolution inference: after a 16 -> 32 curriculum from the configs, the final weights are tested at
every resolution they were trained for."""

from __future__ import annotations

import math

import pytest

from tests.lit.cfg import QUIET, compose_cfg
from topomesh.cli.common import ConfigError
from topomesh.cli.eval import run_eval
from topomesh.cli.train import run_train


def test_curriculum_run_is_tested_at_every_trained_resolution(tmp_path, cache_dir):
    cfg = compose_cfg("train", tmp_path, ["experiment=smoke", *QUIET, "callbacks=curriculum",
                                          "callbacks.progressive_resolution.stages=[[0,16],[20,32]]",
                                          "eval_resolutions=trained", "callbacks.lr_monitor=null"], cache=cache_dir)
    metrics = run_train(cfg)
    assert metrics["train/res"] == 32.0  # the last step trained at 32
    for r in (16, 32):
        for m in ("cd", "f1", "anc"):
            assert math.isfinite(metrics[f"test_res{r}/{m}"]), (r, m)
        assert any((tmp_path / "run" / f"test_res{r}" / "pred").glob("*.obj"))
    # the final test ran at the final resolution; the per-resolution ones decode the same weights elsewhere
    assert metrics["test/cd"] == pytest.approx(metrics["test_res32/cd"], rel=1e-5)
    assert metrics["test_res16/cd"] != metrics["test_res32/cd"]
    # the eval CLI reads the trained resolutions from the run's config and reproduces the same numbers
    ev = compose_cfg("eval", tmp_path / "eval", [f"ckpt_path={tmp_path / 'run' / 'checkpoints' / 'last.ckpt'}",
                                                 "eval_resolutions=trained", *QUIET[:3]], cache=cache_dir)
    out = run_eval(ev)
    for r in (16, 32):
        assert out[f"test_res{r}/cd"] == pytest.approx(metrics[f"test_res{r}/cd"], rel=1e-5, abs=1e-7)


def test_bad_eval_resolutions(tmp_path, cache_dir):
    cfg = compose_cfg("train", tmp_path, ["experiment=smoke", *QUIET, "eval_resolutions=[12]"],
                      cache=cache_dir)
    with pytest.raises(ConfigError, match="eval_resolutions"):  # before anything is built or trained
        run_train(cfg)
    assert not (tmp_path / "run" / "checkpoints").exists()
