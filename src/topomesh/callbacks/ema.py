"""``EMA``: an exponential moving average of the trained weights, for validation, testing and export.

Flow and diffusion models sample better from an average of their recent weights than from the last
step's (the average smooths the optimiser's noise around a minimum). After every training step

    shadow <- d * shadow + (1 - d) * weights,   d = min(decay, (1 + step) / (10 + step))

over the parameters that train (``requires_grad``; frozen stages are left alone). The warm-up of d lets
the average forget its starting point early on. Validation runs on the average (swapped in and out),
and at the end of fitting the average replaces the weights, so whatever the module exports or tests
then (the generator's ``generator.pt``, ``trainer.test``) uses it. Checkpoints keep the raw weights
in their ``state_dict`` and the average in this callback's state, so a resumed run continues both.
A generator read from a checkpoint (``init_weights=RUN/checkpoints/last.ckpt``,
``topomesh-export-generator RUN``) gets the average (``generation.weights``).
"""

from __future__ import annotations

import lightning as L
import torch


class EMA(L.Callback):
    """Args:
        decay: the average's decay per step, in (0, 1) (0.999: a horizon of about 1,000 steps).
    """

    def __init__(self, decay: float = 0.999):
        if not 0.0 < float(decay) < 1.0:
            raise ValueError(f"callbacks.ema.decay must be in (0, 1), got {decay}")
        self.decay = float(decay)
        self.shadow: dict[str, torch.Tensor] = {}
        self._swapped = False

    @staticmethod
    def _trained(pl_module) -> dict[str, torch.nn.Parameter]:
        return {n: p for n, p in pl_module.named_parameters() if p.requires_grad}

    def _check(self, params: dict) -> None:
        if set(params) != set(self.shadow):
            missing = sorted(set(params) ^ set(self.shadow))
            raise RuntimeError(f"the EMA's parameters differ from the model's trained ones (first: {missing[0]}); "
                               "a run resumed with other frozen stages cannot continue its average")

    def decay_at(self, step: int) -> float:
        """d of training step ``step`` (0-based)."""
        return min(self.decay, (1.0 + step) / (10.0 + step))

    @torch.no_grad()
    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx: int) -> None:
        params = self._trained(pl_module)
        if not self.shadow:
            self.shadow = {n: p.detach().clone() for n, p in params.items()}
            return
        self._check(params)
        w = 1.0 - self.decay_at(trainer.global_step - 1)
        for n, p in params.items():
            s = self.shadow[n]
            if s.device != p.device:
                s = self.shadow[n] = s.to(p.device)
            s.lerp_(p.detach(), w)

    @torch.no_grad()
    def _swap(self, pl_module) -> None:
        params = self._trained(pl_module)
        self._check(params)
        for n, p in params.items():
            s = self.shadow[n].to(p.device)
            tmp = p.detach().clone()
            p.copy_(s)
            self.shadow[n] = tmp

    def on_validation_start(self, trainer, pl_module) -> None:
        if self.shadow and not self._swapped:
            self._swap(pl_module)
            self._swapped = True

    def on_validation_end(self, trainer, pl_module) -> None:
        if self._swapped:
            self._swap(pl_module)
            self._swapped = False

    @torch.no_grad()
    def on_fit_end(self, trainer, pl_module) -> None:
        # callbacks' on_fit_end runs before the module's, so the module exports the average
        if self.shadow:
            params = self._trained(pl_module)
            self._check(params)
            for n, p in params.items():
                p.copy_(self.shadow[n].to(p.device))

    def state_dict(self) -> dict:
        return {"decay": self.decay, "shadow": {n: s.detach().cpu() for n, s in self.shadow.items()}}

    def load_state_dict(self, state: dict) -> None:
        self.shadow = {n: s.clone() for n, s in state.get("shadow", {}).items()}
