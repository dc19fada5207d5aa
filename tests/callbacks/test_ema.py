"""The EMA callback: the average's arithmetic, frozen parameters, validation on the average, the
average as the final weights, and a resumed run continuing it."""

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader

from topomesh.callbacks.ema import EMA

LR, GRAD = 0.1, 1.0


class Line(L.LightningModule):
    """loss = w * GRAD + 0 * frozen: plain SGD moves w by -LR * GRAD a step; frozen never trains."""

    def __init__(self):
        super().__init__()
        self.w = torch.nn.Parameter(torch.tensor(0.0))
        self.frozen = torch.nn.Parameter(torch.tensor(5.0), requires_grad=False)
        self.seen_in_val: list[float] = []

    def training_step(self, batch, batch_idx):
        return self.w * GRAD + 0.0 * self.frozen

    def validation_step(self, batch, batch_idx):
        self.seen_in_val.append(float(self.w.detach()))

    def configure_optimizers(self):
        return torch.optim.SGD([self.w], lr=LR)


def _loader(n: int) -> DataLoader:
    return DataLoader(torch.zeros(n, 1), batch_size=1)


def _trainer(tmp_path, steps: int, ema: EMA, **kw) -> L.Trainer:
    return L.Trainer(max_steps=steps, accelerator="cpu", logger=False, enable_progress_bar=False,
                     enable_model_summary=False, default_root_dir=tmp_path, callbacks=[ema], **kw)


def _expected(decay: float, steps: int) -> float:
    """The average after ``steps`` SGD steps from w = 0, by the documented rule."""
    ema = EMA(decay)
    w = -LR * GRAD
    s = w  # the first step's weights start the average
    for step in range(1, steps):
        w -= LR * GRAD
        s += (1 - ema.decay_at(step)) * (w - s)
    return s


def test_the_average_follows_its_rule_and_replaces_the_weights_at_the_end(tmp_path):
    ema, model = EMA(0.9), Line()
    _trainer(tmp_path, 20, ema, enable_checkpointing=False).fit(model, _loader(20))
    assert set(ema.shadow) == {"w"}  # the frozen parameter is not averaged
    assert float(model.w.detach()) == pytest.approx(_expected(0.9, 20), abs=1e-6)
    assert float(model.w.detach()) > -LR * GRAD * 20 + 0.1  # the average lags the raw weights (-2.0)
    assert float(model.frozen) == 5.0


def test_validation_sees_the_average_and_training_continues_on_the_raw_weights(tmp_path):
    ema, model = EMA(0.5), Line()
    trainer = _trainer(tmp_path, 8, ema, enable_checkpointing=False, val_check_interval=4, limit_val_batches=1,
                       num_sanity_val_steps=0)
    trainer.fit(model, _loader(8), _loader(1))
    assert model.seen_in_val[0] == pytest.approx(_expected(0.5, 4), abs=1e-6)
    # had the average stayed in, the second validation would differ from the uninterrupted rule
    assert model.seen_in_val[1] == pytest.approx(_expected(0.5, 8), abs=1e-6)


def test_a_resumed_run_continues_the_average(tmp_path):
    ckpt_dir = tmp_path / "ck"
    ck = L.pytorch.callbacks.ModelCheckpoint(dirpath=ckpt_dir, save_last=True, every_n_train_steps=5)
    ema = EMA(0.9)
    L.Trainer(max_steps=10, accelerator="cpu", logger=False, enable_progress_bar=False, enable_model_summary=False,
              default_root_dir=tmp_path, callbacks=[ema, ck]).fit(Line(), _loader(20))
    ema2, model = EMA(0.9), Line()
    ck2 = L.pytorch.callbacks.ModelCheckpoint(dirpath=ckpt_dir, save_last=True, every_n_train_steps=5)
    L.Trainer(max_steps=20, accelerator="cpu", logger=False, enable_progress_bar=False, enable_model_summary=False,
              default_root_dir=tmp_path, callbacks=[ema2, ck2]).fit(model, _loader(20),
                                                                   ckpt_path=str(ckpt_dir / "last.ckpt"))
    assert float(model.w.detach()) == pytest.approx(_expected(0.9, 20), abs=1e-6)


def test_bad_decay_and_other_trained_parameters_are_refused():
    with pytest.raises(ValueError, match=r"decay must be in \(0, 1\)"):
        EMA(1.0)
    ema = EMA(0.9)
    ema.load_state_dict({"decay": 0.9, "shadow": {"other": torch.zeros(())}})
    with pytest.raises(RuntimeError, match="differ from the model's trained ones"):
        ema.on_fit_end(None, Line())
