"""Composing the Hydra configs in tests: ``compose_cfg("train", tmp_path, [...])`` gives the config
with every path under ``tmp_path`` (and the shared procedural cache under the pytest base temp)."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from topomesh.cli.common import CONF_DIR


def path_overrides(tmp: Path, cache: Path | None = None) -> list[str]:
    cache = cache or tmp / "cache"
    return [f"paths.root_dir={tmp}", f"paths.output_dir={tmp / 'run'}", f"paths.cache_dir={cache}"]


def compose_cfg(name: str, tmp: Path, overrides: list[str] = (), cache: Path | None = None) -> DictConfig:
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name=name, overrides=[*path_overrides(tmp, cache), *overrides])


# overrides that keep a training run tiny and quiet (no wandb, no progress bars)
QUIET = ["logger=csv", "trainer.enable_progress_bar=false", "trainer.enable_model_summary=false",
         "data.progress=false"]
