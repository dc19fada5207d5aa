"""Sweeps as config files: each composes to a multirun over valid configs, a two-variant sweep at res 16
runs through the CLI, and scripts/collect_sweep.py tabulates the runs' test metrics."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from tests.lit.cfg import path_overrides
from topomesh.cli.common import CONF_DIR, check_config

REPO = Path(__file__).resolve().parents[1]
SWEEPS = sorted(p.stem for p in (REPO / "conf" / "sweep").glob("*.yaml"))
sys.path.insert(0, str(REPO / "scripts"))
import collect_sweep  # noqa: E402


def test_the_five_ablations_exist():
    assert SWEEPS == ["decoder_ablation", "loss_ablation", "paper_ablations", "remesher_ablation",
                      "resolution_ablation", "teacher_forcing"]


def test_every_paper_ablation_changes_one_factor_of_the_reference(tmp_path):
    def composed(variant):
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            return compose("train", overrides=[*path_overrides(tmp_path), "experiment=ablation_cpu",
                                               f"+ablation={variant}"])

    def factors(c):
        pr = c.callbacks.get("progressive_resolution")
        return {"decoder": c.model.decoder._target_, "loss": c.model.loss._target_,
                "teacher_forcing": c.callbacks.teacher_forcing.schedule,
                "progressive": None if pr is None else str(list(pr.stages)), "distance": c.remesher.distance}

    ref = factors(composed("default"))
    variants = (REPO / "conf" / "sweep" / "paper_ablations.yaml").read_text().split("+ablation:")[1].split()[0]
    names = variants.split(",")
    assert names[0] == "default" and len(names) == 6
    changed = {}
    for v in names[1:]:
        f = factors(composed(v))
        changed[v] = [k for k in ref if f[k] != ref[k]]
    assert changed == {"coupled_decoder": ["decoder"], "render_loss": ["loss"],
                       "no_teacher_forcing": ["teacher_forcing"], "fixed_resolution": ["progressive"],
                       "l2_ground_truth": ["distance"]}


@pytest.mark.parametrize("sweep", SWEEPS)
def test_sweep_composes_to_a_multirun_of_valid_configs(tmp_path, sweep):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("train", overrides=[*path_overrides(tmp_path), f"+sweep={sweep}", "experiment=smoke"],
                      return_hydra_config=True)
        assert str(cfg.hydra.mode) in ("MULTIRUN", "RunMode.MULTIRUN") and cfg.task_name == sweep
        params = dict(cfg.hydra.sweeper.params)
        assert params
        for key, values in params.items():
            choices = str(values).split(",")
            assert len(choices) >= 2, (key, values)
            for v in choices:  # every variant composes and passes the CLI's checks
                variant = compose("train", overrides=[*path_overrides(tmp_path), "experiment=smoke", f"{key}={v}"])
                check_config(variant)


def _run(sweep_dir: Path, name: str, metrics: dict, overrides: list[str]) -> None:
    run = sweep_dir / name
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    (run / "metrics.json").write_text(json.dumps(metrics))


def test_collect_sweep_on_synthetic_runs(tmp_path):
    for i, (dec, cd) in enumerate((("flexi_decoupled", 0.01), ("flexi", 0.03))):
        _run(tmp_path, str(i), {"test/cd": cd, "test/f1": 0.9 - cd, "test/anc": 0.95, "train/loss": 1.0},
             [f"decoder={dec}", "experiment=smoke"])
    (tmp_path / "10").mkdir()  # a job that never finished: skipped
    # an evaluation inside its training run (scripts/ablations.sh): named by the run's overrides
    (tmp_path / "2" / "heldout").mkdir(parents=True)
    (tmp_path / "2" / ".hydra").mkdir()
    (tmp_path / "2" / ".hydra" / "overrides.yaml").write_text("- +decoder=coupled\n- ckpt_path=last\n"
                                                             "- experiment=smoke\n- torch_threads=1\n")
    (tmp_path / "2" / "heldout" / "metrics.json").write_text(json.dumps({"test/cd": 0.05}))
    (tmp_path / "2" / "metrics.json").write_text(json.dumps({"train/loss": 0.5}))  # its training: no row
    assert collect_sweep.main([str(tmp_path), "--out", str(tmp_path / "table")]) == 0
    rows = list(csv.DictReader((tmp_path / "table" / "sweep.csv").open()))
    # only the swept key is a column (not experiment, nor the resume's ckpt_path, nor torch_threads)
    assert list(rows[0]) == ["run", "decoder", "test/cd", "test/f1", "test/f1_sharp", "test/anc"]
    assert [r["decoder"] for r in rows] == ["flexi_decoupled", "flexi", "coupled"]
    assert [r["run"] for r in rows] == ["0", "1", "2/heldout"]
    assert [float(r["test/cd"]) for r in rows] == [0.01, 0.03, 0.05]
    assert rows[0]["test/f1_sharp"] == ""  # missing metric
    md = (tmp_path / "table" / "sweep.md").read_text()
    assert "| 1 | flexi | 0.0300 | 0.8700 | - | 0.9500 |" in md and "experiment" not in md
    assert (tmp_path / "table" / "sweep.png").read_bytes()[:4] == b"\x89PNG"


def test_collect_sweep_mean_over_seeds(tmp_path, capsys):
    for i, (dec, seed, f1) in enumerate((("flexi_decoupled", 0, 0.30), ("flexi", 0, 0.28),
                                         ("flexi_decoupled", 1, 0.34), ("flexi", 1, 0.28))):
        _run(tmp_path, str(i), {"test/f1": f1}, [f"decoder={dec}", f"seed={seed}"])
    assert collect_sweep.main([str(tmp_path), "--metrics", "test/f1", "--mean-over", "seed"]) == 0
    rows = list(csv.DictReader((tmp_path / "sweep_mean.csv").open()))
    assert [(r["decoder"], r["n"]) for r in rows] == [("flexi_decoupled", "2"), ("flexi", "2")]
    assert float(rows[0]["test/f1"]) == pytest.approx(0.32) and float(rows[0]["test/f1 ±"]) == pytest.approx(0.02)
    assert float(rows[1]["test/f1 ±"]) == 0.0
    assert "| flexi_decoupled | 2 | 0.3200 ± 0.0200 |" in (tmp_path / "sweep_mean.md").read_text()
    assert (tmp_path / "sweep_mean.png").read_bytes()[:4] == b"\x89PNG"
    assert collect_sweep.main([str(tmp_path), "--mean-over", "lr"]) == 2  # not swept: a clear error
    assert "--mean-over lr: not a varying override" in capsys.readouterr().err


def test_collect_sweep_without_runs_is_a_clear_error(tmp_path, capsys):
    assert collect_sweep.main([str(tmp_path)]) == 2
    assert "no run folder with a metrics.json" in capsys.readouterr().err


def test_two_variant_sweep_at_res_16_runs_and_is_collected(tmp_path):
    sweep_dir = tmp_path / "multi"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, str(REPO / "train.py"), "+sweep=decoder_ablation", "experiment=smoke",
           "trainer.enable_progress_bar=false", "trainer.enable_model_summary=false", "data.progress=false",
           f"paths.root_dir={tmp_path}", f"paths.cache_dir={tmp_path / 'cache'}", f"hydra.sweep.dir={sweep_dir}"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in sweep_dir.iterdir() if p.is_dir()) == ["0", "1"]
    assert collect_sweep.main([str(sweep_dir)]) == 0
    rows = list(csv.DictReader((sweep_dir / "sweep.csv").open()))
    assert sorted(r["decoder"] for r in rows) == ["flexi", "flexi_decoupled"]
    for r in rows:
        assert float(r["test/cd"]) > 0 and 0 <= float(r["test/f1"]) <= 1
    assert "| decoder |" in (sweep_dir / "sweep.md").read_text()
