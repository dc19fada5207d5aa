"""The callbacks from conf/callbacks: default and curriculum options, nulling a key, and conflicts with the
model's fixed switches."""

from __future__ import annotations

import pytest

from tests.lit.cfg import compose_cfg
from topomesh.callbacks import GTGuidedPruning, ProgressiveResolution, TeacherForcing
from topomesh.cli.common import ConfigError, check_config, instantiate_list


def _types(cfg):
    return {type(c) for c in instantiate_list(cfg.callbacks, "callbacks")}


def test_default_and_curriculum_options(tmp_path):
    cfg = compose_cfg("train", tmp_path, ["experiment=smoke", "model.gt_band=2"])
    cbs = instantiate_list(cfg.callbacks, "callbacks")
    (gp,) = [c for c in cbs if isinstance(c, GTGuidedPruning)]
    assert gp.band == 2  # follows the model's gt_band
    assert TeacherForcing in _types(cfg) and ProgressiveResolution not in _types(cfg)
    cur = compose_cfg("train", tmp_path, ["callbacks=curriculum"])
    (pr,) = [c for c in instantiate_list(cur.callbacks, "callbacks") if isinstance(c, ProgressiveResolution)]
    assert pr.resolutions == [32, 64, 128]
    off = compose_cfg("train", tmp_path, ["callbacks.teacher_forcing=null", "callbacks.gt_guided_pruning=null"])
    assert not _types(off) & {TeacherForcing, GTGuidedPruning}


def test_fixed_switches_beside_their_callback_are_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"callbacks\.teacher_forcing"):
        check_config(compose_cfg("train", tmp_path, ["model.teacher_forcing_ratio=0.5"]))
    check_config(compose_cfg("train", tmp_path, ["model.teacher_forcing_ratio=0.5", "callbacks.teacher_forcing=null"]))
    with pytest.raises(ConfigError, match=r"callbacks\.gt_guided_pruning"):
        check_config(compose_cfg("train", tmp_path, ["model.gt_pruning=false"]))


def test_bad_schedule_is_a_clear_error(tmp_path):
    cfg = compose_cfg("train", tmp_path, ["callbacks.teacher_forcing.schedule=sometimes"])
    with pytest.raises(Exception, match="always"):
        instantiate_list(cfg.callbacks, "callbacks")
