"""Lightning DDP on the CPU: the smoke experiment on 2 processes (gloo) shards every epoch into disjoint
per-rank slices, ends with identical weights on both ranks, writes its checkpoints once, and resumes
from a mid-epoch DDP checkpoint on a single process with the items the two ranks had not yet seen."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from tests.ddp_probe import DDPProbe, weights_hash
from tests.lit.cfg import QUIET, compose_cfg
from topomesh.cli.eval import run_eval
from topomesh.cli.train import run_train

REPO = Path(__file__).resolve().parents[1]
PROBE = "+callbacks.ddp_probe._target_=tests.ddp_probe.DDPProbe"
# 4 distinct items, 1 per batch: 2 steps per rank and epoch, a checkpoint every step (step 3: mid-epoch 1);
# 3 test items: rank 1 gets a padding repeat
SHORT = ["experiment=smoke", "data.limit=4", "data.repeat=1", "data.num_test=3", "trainer.max_steps=4",
         "trainer.check_val_every_n_epoch=2", "callbacks.model_checkpoint.every_n_train_steps=1",
         "callbacks.lr_monitor=null"]


def train_ddp(tmp: Path, cache: Path, overrides: list[str] = ()) -> tuple[Path, list[dict]]:
    """The short smoke run on 2 CPU processes (trainer=ddp, gloo) through the CLI; (run dir, rank probes)."""
    run = tmp / "run"
    env = {**os.environ, "TOPOMESH_CACHE_DIR": str(cache), "OMP_NUM_THREADS": "1", "WANDB_MODE": "offline",
           "HYDRA_FULL_ERROR": "0", "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    args = [*SHORT, "trainer=ddp", PROBE, f"hydra.run.dir={run}", f"paths.cache_dir={cache}", *QUIET, *overrides]
    r = subprocess.run([sys.executable, str(REPO / "train.py"), *args], cwd=tmp, env=env, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-4000:]
    return run, [json.loads((run / "ddp_probe" / f"rank{k}.json").read_text()) for k in range(2)]


@pytest.fixture(scope="module")
def ddp_run(tmp_path_factory, cache_dir):
    return train_ddp(tmp_path_factory.mktemp("ddp"), cache_dir)


def test_ddp_ranks_train_on_disjoint_slices_and_end_with_identical_weights(ddp_run):
    run, probes = ddp_run
    assert [p["rank"] for p in probes] == [0, 1] and all(p["world_size"] == 2 for p in probes)
    for p in probes:
        assert [b["step"] for b in p["batches"]] == [0, 1, 2, 3]
        assert [b["epoch"] for b in p["batches"]] == [0, 0, 1, 1]
    for epoch in (0, 1):
        seen = [[i for b in p["batches"] if b["epoch"] == epoch for i in b["ids"]] for p in probes]
        assert len(seen[0]) == len(seen[1]) == 2
        assert not set(seen[0]) & set(seen[1]), (epoch, seen)  # disjoint slices
        assert len(set(seen[0]) | set(seen[1])) == 4  # together: the whole training set once
    # a different shuffle each epoch (the comparison is not of one fixed order)
    assert [p["batches"][0]["ids"] + p["batches"][1]["ids"] for p in probes] != \
        [p["batches"][2]["ids"] + p["batches"][3]["ids"] for p in probes]
    assert probes[0]["weights"] == probes[1]["weights"]
    # rank 0 alone wrote the checkpoints, whose weights are the ranks' final ones
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["last.ckpt", *(f"step{s:07d}.ckpt"
                                                                                     for s in range(1, 5))]
    state = torch.load(run / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)["state_dict"]
    assert weights_hash(_Holder(state)) == probes[0]["weights"]
    metrics = json.loads((run / "metrics.json").read_text())  # val / test reduced over both ranks
    assert math.isfinite(metrics["val/cd"]) and math.isfinite(metrics["test/cd"])
    # 1 val and 3 test items on 2 ranks: the repeats that even out the steps are not scored twice
    assert metrics["val/num_meshes"] == 1 and metrics["test/num_meshes"] == 3
    assert (run / "test" / "report" / "report.md").is_file()


def test_ddp_test_metrics_equal_a_single_process_test_of_the_same_weights(ddp_run, tmp_path, cache_dir):
    """Sharded evaluation with a padding repeat gives the one-process means (metrics and loss)."""
    run, _ = ddp_run
    cfg = compose_cfg("eval", tmp_path, [f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}", *QUIET[:3]],
                      cache=cache_dir)  # the run's own config (its data settings) comes with the checkpoint
    one = run_eval(cfg)
    ddp = json.loads((run / "metrics.json").read_text())
    assert one["test/num_meshes"] == ddp["test/num_meshes"] == 3
    for k in ("loss", "cd", "f1", "anc"):
        assert ddp[f"test/{k}"] == pytest.approx(one[f"test/{k}"], rel=1e-4, abs=1e-6), k


def test_ddp_checkpoint_resumes_on_one_process(ddp_run, tmp_path, cache_dir):
    run, probes = ddp_run
    ckpt = run / "checkpoints" / "step0000003.ckpt"  # after 1 of 2 batches per rank in epoch 1
    probe = DDPProbe()
    cfg = compose_cfg("train", tmp_path, [*SHORT, *QUIET, "test=false", "trainer=cpu", "trainer.max_steps=7",
                                          f"ckpt_path={ckpt}"], cache=cache_dir)
    run_train(cfg, extra_callbacks=[probe])
    steps = [(b["step"], b["epoch"]) for b in probe.batches]
    # continues at the step and epoch it was saved at; epoch 1 has 2 batches left, then epoch 2 starts
    assert steps == [(3, 1), (4, 1), (5, 2), (6, 2)], steps
    # one process finishes epoch 1 with the 2 items the 2 ranks had not reached at step 3 ...
    rest = {i for b in probe.batches if b["epoch"] == 1 for i in b["ids"]}
    unseen = {i for p in probes for b in p["batches"] if b["step"] == 3 for i in b["ids"]}
    assert len(unseen) == 2 and rest == unseen
    # ... then draws epoch 2 from the whole training set on its own (no rank slice)
    assert len({i for b in probe.batches if b["epoch"] == 2 for i in b["ids"]}) == 2


class _Holder:
    """A ``state_dict()`` provider for ``weights_hash`` from a checkpoint's state dict."""

    def __init__(self, state: dict):
        self._state = state

    def state_dict(self) -> dict:
        return self._state


def test_ddp_progressive_resolution_switches_every_rank_at_the_same_step(tmp_path, cache_dir):
    """res 16 -> 32 at step 2: local rank 0 prepares res 32 while rank 1 waits, both train on it."""
    run, probes = train_ddp(tmp_path, cache_dir, ["callbacks=curriculum",
                                                  "callbacks.progressive_resolution.stages=[[0,16],[2,32]]",
                                                  "test=false"])
    for p in probes:
        assert [(b["step"], b["res"]) for b in p["batches"]] == [(0, 16), (1, 16), (2, 32), (3, 32)]
    for epoch in (0, 1):
        seen = [{i for b in p["batches"] if b["epoch"] == epoch for i in b["ids"]} for p in probes]
        assert not seen[0] & seen[1] and len(seen[0] | seen[1]) == 4
    assert probes[0]["weights"] == probes[1]["weights"]
    assert math.isfinite(json.loads((run / "metrics.json").read_text())["val/cd"])  # validated at res 32
