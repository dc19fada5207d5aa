"""The console scripts: every entry point resolves, the README lists each one on one line, and the renamed
commands' old names warn on stderr and then run the new command."""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh

from topomesh.cli import aliases, report

REPO = Path(__file__).resolve().parents[2]


def console_scripts() -> dict[str, str]:
    """name -> "module:function" of pyproject.toml's [project.scripts] (no tomllib on Python 3.10)."""
    text = (REPO / "pyproject.toml").read_text()
    section = text.split("[project.scripts]", 1)[1].split("\n[", 1)[0]
    return dict(re.findall(r'^([\w-]+)\s*=\s*"([\w.]+:\w+)"', section, flags=re.M))


SCRIPTS = console_scripts()
RENAMED = {"topomesh-eval": "topomesh-report", "topomesh-eval-model": "topomesh-evaluate"}


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_every_entry_point_resolves_to_a_function(name):
    module, func = SCRIPTS[name].split(":")
    assert callable(getattr(importlib.import_module(module), func)), SCRIPTS[name]


def test_renamed_commands_keep_their_old_names():
    for old, new in RENAMED.items():
        assert old in SCRIPTS and new in SCRIPTS and SCRIPTS[old].startswith("topomesh.cli.aliases:")


def test_readme_lists_every_console_script_on_one_line():
    rows = re.findall(r"^\| `(topomesh-[a-z-]+)` \| (.+) \|$", (REPO / "README.md").read_text(), flags=re.M)
    described = dict(rows)
    assert len(described) == len(rows), "a console script is listed twice"
    assert set(described) == set(SCRIPTS), set(described) ^ set(SCRIPTS)
    for old, new in RENAMED.items():
        assert "deprecated" in described[old] and f"`{new}`" in described[old]


def test_old_report_name_warns_then_runs_the_report(tmp_path, capsys):
    for side in ("pred", "gt"):
        (tmp_path / side).mkdir()
        trimesh.creation.box().export(tmp_path / side / "cube.obj")
    out = tmp_path / "rep"
    assert aliases.eval_report([str(tmp_path / "pred"), str(tmp_path / "gt"), "--out", str(out), "--points", "2000",
                                "--sharp-points", "200", "--render-size", "32"]) == 0
    err = capsys.readouterr().err
    assert "topomesh-eval: deprecated" in err and "topomesh-report" in err
    assert (out / "report.md").is_file() and (out / "metrics.csv").is_file()
    # bad input: the same status and message as the new name, after the warning
    assert aliases.eval_report([str(tmp_path / "nope"), str(tmp_path / "gt"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.index("topomesh-eval: deprecated") < err.index("topomesh-report: error: prediction directory not found")
    assert report.main([str(tmp_path / "nope"), str(tmp_path / "gt"), "--out", str(out)]) == 2
    assert "deprecated" not in capsys.readouterr().err


def test_old_evaluate_name_warns_then_runs_the_evaluation(tmp_path):
    code = "import sys; from topomesh.cli.aliases import eval_model; sys.argv[0] = 'topomesh-eval-model'; eval_model()"
    env = {**os.environ, "HYDRA_FULL_ERROR": "0"}
    r = subprocess.run([sys.executable, "-c", code, f"ckpt_path={tmp_path / 'none.ckpt'}",
                        f"hydra.run.dir={tmp_path / 'out'}"], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "topomesh-eval-model: deprecated" in r.stderr
    assert "topomesh-evaluate: error: ckpt_path: checkpoint not found" in r.stderr and "Traceback" not in r.stderr
