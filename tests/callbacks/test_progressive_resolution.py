"""ProgressiveResolution: the curriculum switches the data and the decoded resolution at the configured
steps, keeps the weights, and a run resumed mid-curriculum trains every step at the same resolution."""

from __future__ import annotations

import lightning as L
import pytest
import torch

from tests.callbacks.common import StepRecorder, datamodule, tiny_model, trainer
from topomesh.callbacks import ProgressiveResolution

STAGES = [[0, 16], [2, 32], [4, 64]]


def _recorder():
    def seen(trainer, pl_module, batch):
        return (batch.res, trainer.datamodule.res, batch.gts[0].res)
    return StepRecorder(seen)


class DecodedRes(L.Callback):
    """Resolution the model decoded at, per step."""

    def __init__(self):
        self.seen = {}

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.seen[trainer.global_step - 1] = pl_module._last_decoded_res


def _spy_decoded_res(model):
    real = model.loss.forward

    def spy(decoded, gts, *a, **kw):
        model._last_decoded_res = decoded.shapes[0].grid.res
        return real(decoded, gts, *a, **kw)
    model.loss.forward = spy


def test_schedule_and_bad_stages():
    pr = ProgressiveResolution(STAGES)
    assert [pr.res_at(s) for s in range(6)] == [16, 16, 32, 32, 64, 64] and pr.resolutions == [16, 32, 64]
    for bad, msg in (([[1, 16]], "step 0"), ([[0, 16], [0, 32]], "increase"), ([[0, 24]], "power of two"),
                     ([16, 32], "pairs")):
        with pytest.raises(ValueError, match=msg):
            ProgressiveResolution(bad)


def test_curriculum_switches_at_the_configured_steps(tmp_path, cache_dir):
    model = tiny_model()
    _spy_decoded_res(model)
    rec, dec = _recorder(), DecodedRes()
    w0 = {k: v.clone() for k, v in model.state_dict().items()}
    dm = datamodule(cache_dir, res=16)
    # validation every 3 steps runs at the then-current resolution
    trainer(tmp_path, [ProgressiveResolution(STAGES), rec, dec], max_steps=6, limit_val_batches=1,
            val_check_interval=3, check_val_every_n_epoch=None).fit(model, datamodule=dm)
    want = [16, 16, 32, 32, 64, 64]
    assert [rec.seen[s] for s in range(6)] == [(r, r, r) for r in want]
    assert [dec.seen[s] for s in range(6)] == want
    assert dm.res == 64
    # the same parameters, trained (not re-created) across the switches
    w1 = model.state_dict()
    assert w1.keys() == w0.keys() and all(w1[k].shape == w0[k].shape for k in w0)
    assert any(not torch.equal(w1[k], w0[k]) for k in w0)


def test_resume_mid_curriculum_matches_an_uninterrupted_run(tmp_path, cache_dir):
    def run(root, steps, ckpt=None):
        model = tiny_model()
        rec = _recorder()
        losses = {}

        class Loss(L.Callback):
            def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
                losses[trainer.global_step - 1] = float(outputs["loss"])

        t = trainer(root, [ProgressiveResolution(STAGES), rec, Loss()], max_steps=steps,
                    enable_checkpointing=True)
        t.fit(model, datamodule=datamodule(cache_dir, res=16), ckpt_path=ckpt)
        return t, rec.seen, losses

    _, full_res, full_loss = run(tmp_path / "full", 5)
    part_t, _, _ = run(tmp_path / "part", 3)  # stops inside the 32 stage, one step before the switch to 64
    ckpt = tmp_path / "part.ckpt"
    part_t.save_checkpoint(ckpt)
    _, res2, loss2 = run(tmp_path / "resumed", 5, str(ckpt))
    assert sorted(res2) == [3, 4]
    assert res2[3] == full_res[3] == (32, 32, 32) and res2[4] == full_res[4] == (64, 64, 64)
    for s in (3, 4):
        assert loss2[s] == pytest.approx(full_loss[s], rel=1e-5, abs=1e-6)


def test_resume_with_another_schedule_is_refused():
    pr = ProgressiveResolution(STAGES)
    with pytest.raises(ValueError, match="same schedule"):
        pr.load_state_dict({"stages": [[0, 16], [3, 32]]})
    with pytest.raises(ValueError, match=r"replay \[16\] every 2 steps"):
        pr.load_state_dict({"stages": STAGES, "replay": [16], "replay_every": 2})
    pr.load_state_dict({"stages": STAGES})  # a checkpoint from before replay: none


def test_replay_takes_every_kth_step_at_the_replay_resolutions_in_turn():
    pr = ProgressiveResolution([[0, 64]], replay=[32, 16], replay_every=3)
    assert [pr.res_at(s) for s in range(9)] == [64, 64, 32, 64, 64, 16, 64, 64, 32]
    assert pr.resolutions == [64, 32, 16]
    with pytest.raises(ValueError, match="replay_every must be at least 2"):
        ProgressiveResolution([[0, 64]], replay=[32])
    with pytest.raises(ValueError, match="power of two"):
        ProgressiveResolution([[0, 64]], replay=[24], replay_every=2)


class ValRes(L.Callback):
    """The resolution of every validation batch."""

    def __init__(self):
        self.seen = []

    def on_validation_batch_start(self, trainer, pl_module, batch, batch_idx, dataloader_idx=0):
        self.seen.append(batch.res)


def test_replay_steps_train_and_decode_at_the_replay_resolution(tmp_path, cache_dir):
    model = tiny_model()
    _spy_decoded_res(model)
    rec, dec, val = _recorder(), DecodedRes(), ValRes()
    # validation after step 1 (a replay step at 16) and step 3 runs at the stage's 32
    trainer(tmp_path, [ProgressiveResolution([[0, 32]], replay=[16], replay_every=2), rec, dec, val], max_steps=5,
            limit_val_batches=1, val_check_interval=2, check_val_every_n_epoch=None,
            num_sanity_val_steps=0).fit(model, datamodule=datamodule(cache_dir, res=32))
    want = [32, 16, 32, 16, 32]
    assert [rec.seen[s] for s in range(5)] == [(r, r, r) for r in want]
    assert [dec.seen[s] for s in range(5)] == want
    assert val.seen == [32, 32]
