"""``topomesh-train`` / ``python train.py``: train a Topo-VAE from the Hydra configs in ``conf/``.

    python train.py                                   # procedural CAD shapes, res 64, wandb offline
    python train.py experiment=smoke                  # seconds on a CPU
    python train.py experiment=demo                   # the README's demo: train, test, report
    python train.py decoder=flexi data.res=128 trainer=gpu
    python train.py -m decoder=flexi,flexi_decoupled experiment=smoke
    python train.py hydra.run.dir=<run> ckpt_path=last    # resume an interrupted run

Checks the composed config, builds the data module, the LightningModule, callbacks, loggers and
trainer (``cli/common.py``), fits, tests the final weights and writes the evaluation report
(``<run>/test/report/report.md``) and ``<run>/metrics.json``; with ``eval_resolutions`` it also tests
at each listed resolution (``test_res<r>/*`` metrics), e.g. every stage of a progressive schedule.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from topomesh.cli import common

log = logging.getLogger("topomesh.train")


def run_train(cfg: DictConfig, extra_callbacks: list | None = None) -> dict[str, float]:
    """Fit (and test) as configured; returns the final metrics (``train/*``, ``val/*``, ``test/*``)."""
    from lightning.pytorch.utilities import rank_zero_only

    out = common.output_dir(cfg)
    # under DDP every rank runs this function (Lightning relaunches the command); rank 0 writes the files
    if rank_zero_only.rank == 0:
        OmegaConf.save(cfg, out / "config.yaml")
    datamodule, model, trainer = common.build(cfg, extra_callbacks)
    metrics: dict[str, float] = {}
    if cfg.get("train", True):
        trainer.fit(model, datamodule=datamodule, ckpt_path=cfg.get("ckpt_path"))
        metrics.update(common.scalars(trainer.callback_metrics))
    if cfg.get("test", False):
        results = trainer.test(model, datamodule=datamodule)  # every rank's meshes are exported when it returns
        for r in results:
            metrics.update(common.scalars(r))
        if trainer.is_global_zero:
            report = common.write_report(Path(trainer.default_root_dir), cfg.model)
            if report is not None:
                log.info("report: %s", report)
        ress = common.eval_resolutions(cfg, trainer)
        metrics.update(common.evaluate_at_resolutions(datamodule, model, trainer, ress))
    if trainer.is_global_zero:
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    return metrics


@hydra.main(version_base="1.3", config_path=common.CONF_DIR, config_name="train")
def main(cfg: DictConfig) -> float | None:
    """Console entry point (``topomesh-train``); returns the ``optimized_metric`` for sweepers."""
    try:
        metrics = run_train(cfg)
    except common.user_errors() as exc:
        common.fail("topomesh-train", exc)
    key = cfg.get("optimized_metric")
    return metrics.get(key) if key else None


if __name__ == "__main__":
    main()
