"""scripts/prepare_corpus.py prepares what the training run will read: the same cache key (data
settings, sources) as train.py with the same experiment."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from topomesh.cli.common import CONF_DIR

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
import prepare_corpus  # noqa: E402


def _identity(cfg, res):
    dm = instantiate(cfg.data)
    return dm.settings(res).identity(), {k: v["source"].describe() for k, v in dm.source.entries.items()}


@pytest.mark.parametrize("experiment", ["corpus_vae_cpu_64", "corpus_vae"])
def test_prepared_with_the_experiment_is_what_its_run_reads(experiment, tmp_path, shared_meshes):
    over = [f"paths.cache_dir={tmp_path}", f"paths.meshes_dir={shared_meshes}"]  # the corpus' held-out source
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        run = compose(config_name="train", overrides=[f"experiment={experiment}", f"paths.root_dir={REPO}", *over])
    ahead = prepare_corpus.compose_config(experiment, [*over, "data.prepare_workers=2"])
    assert _identity(ahead, 64) == _identity(run, 64)
    # without it the corpus defaults differ from these experiments' (samples per item), so a second
    # preparation would follow: the reason --experiment exists
    assert _identity(prepare_corpus.compose_config(None, over), 64) != _identity(run, 64)
