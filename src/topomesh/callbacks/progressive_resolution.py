"""``ProgressiveResolution``: the coarse-to-fine curriculum of TopoMesh §3.3, e.g. 32 -> 64 -> 128.

    ProgressiveResolution(stages=[[0, 32], [2000, 64], [6000, 128]])

Stage ``(step, res)`` trains steps ``[step, next stage's step)`` at ``res``: the data module serves
the same items at that resolution (``trainer.datamodule.set_resolution``, GT from the remesh cache,
prepared on first use) and the model decodes at the batch's resolution with the same weights (the
encoder and decoder are resolution-agnostic; the output grid is ``res`` because the input is).
Validation inside ``fit`` runs at the current stage's resolution; test follows the current one.

Replay: ``replay=[64, 32], replay_every=4`` trains every 4th step at 64, 32, 64, ... in turn instead of
the stage's resolution, so a stage at a finer grid does not wear away the coarser ones (a 32³-only
fine-tune lost 0.045 F1 at 64³; docs/results.md).

Exactness: Lightning fetches training batches one step ahead, so the batch of the first step of a
stage may have been collated at the previous resolution; ``on_train_batch_start`` then reloads the
same items at the stage's resolution (in place). The stage is a pure function of
``trainer.global_step``, so a run resumed from a checkpoint taken mid-curriculum trains every step at
the same resolution as an uninterrupted run; the checkpoint also stores the stages, and resuming
with a different schedule is refused.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import lightning as L

from topomesh.utils.resolution import check_resolution


def _check_stages(stages) -> list[tuple[int, int]]:
    try:
        out = [(int(s), int(r)) for s, r in stages]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"callbacks.progressive_resolution.stages must be a list of [step, res] pairs, "
                         f"got {stages!r}") from exc
    if not out or out[0][0] != 0:
        raise ValueError(f"callbacks.progressive_resolution.stages must start at step 0, got {stages!r}")
    for (s0, _), (s1, _) in itertools.pairwise(out):
        if s1 <= s0:
            raise ValueError(f"callbacks.progressive_resolution.stages: steps must increase, got {stages!r}")
    for _, r in out:
        check_resolution(r, "callbacks.progressive_resolution.stages: res")
    return out


class ProgressiveResolution(L.Callback):
    """Args:
        stages: ``[[step, res], ...]`` with increasing steps, the first at step 0.
        replay: resolutions that every ``replay_every``-th step trains at instead, in turn (module docstring).
        replay_every: the replay period in steps (at least 2; needed with ``replay``).
    """

    def __init__(self, stages: Sequence[Sequence[int]], replay: Sequence[int] = (), replay_every: int | None = None):
        self.stages = _check_stages(stages)
        self.replay = [check_resolution(int(r), "callbacks.progressive_resolution.replay") for r in replay or ()]
        if self.replay and (replay_every is None or int(replay_every) < 2):
            raise ValueError(f"callbacks.progressive_resolution.replay_every must be at least 2 with replay "
                             f"{self.replay}, got {replay_every!r}")
        self.replay_every = int(replay_every) if self.replay else 0

    @property
    def resolutions(self) -> list[int]:
        """Every resolution of the schedule, in order of first use (the ones to evaluate at)."""
        return list(dict.fromkeys([*(r for _, r in self.stages), *self.replay]))

    def res_at(self, step: int) -> int:
        """The resolution of optimisation step ``step``."""
        if self.replay and (step + 1) % self.replay_every == 0:
            return self.replay[((step + 1) // self.replay_every - 1) % len(self.replay)]
        return self.stage_res_at(step)

    def stage_res_at(self, step: int) -> int:
        """The resolution of the stage that step ``step`` is in (replay aside): validation's."""
        res = self.stages[0][1]
        for s, r in self.stages:
            if step >= s:
                res = r
        return res

    def _switch(self, trainer, res: int) -> None:
        dm = trainer.datamodule
        if dm is None or not hasattr(dm, "set_resolution"):
            raise ValueError("ProgressiveResolution needs a data module with set_resolution(res)")
        if dm.res != res:
            dm.set_resolution(res)

    def on_train_start(self, trainer, pl_module) -> None:
        self._switch(trainer, self.res_at(trainer.global_step))

    def on_validation_start(self, trainer, pl_module) -> None:
        if trainer.state.fn == "fit":  # a validation inside fit: at the stage's resolution, not a replay step's
            self._switch(trainer, self.stage_res_at(trainer.global_step))

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx: int) -> None:
        res = self.res_at(trainer.global_step)
        self._switch(trainer, res)
        if batch.res != res:  # fetched one step ahead, before the switch
            fresh = trainer.datamodule.train_batch(batch.ids).to(pl_module.device)
            batch.__dict__.update(fresh.__dict__)
        pl_module.log("curriculum/res", float(res), batch_size=len(batch))

    def state_dict(self) -> dict:
        return {"stages": [list(s) for s in self.stages], "replay": list(self.replay),
                "replay_every": self.replay_every}

    def load_state_dict(self, state_dict: dict) -> None:
        saved = [tuple(s) for s in state_dict.get("stages", self.stages)]
        if saved != self.stages:
            raise ValueError(f"the checkpoint was trained with progressive-resolution stages {saved}, this run "
                             f"has {self.stages}; resume with the same schedule")
        replay = (list(state_dict.get("replay", [])), int(state_dict.get("replay_every", 0)))
        if replay != (self.replay, self.replay_every):
            raise ValueError(f"the checkpoint was trained with replay {replay[0]} every {replay[1]} steps, this "
                             f"run has {self.replay} every {self.replay_every}; resume with the same schedule")
