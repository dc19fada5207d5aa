"""``topomesh-evaluate`` / ``python eval.py ckpt_path=...``: test a trained Topo-VAE checkpoint or
the shipped weights.

    python eval.py ckpt_path=outputs/demo/<run>/checkpoints/last.ckpt
    python eval.py experiment=smoke ckpt_path=<a smoke run>/checkpoints/last.ckpt
    python eval.py ckpt_path=... data=mesh_folder data.source.root=/my/meshes data.holdout=false
    python eval.py ckpt_path=src/topomesh/pretrained/weights/topovae.pt data=mesh_folder data.source.root=DIR

The model, data and remesher settings (and the seed) come from the training run's saved config
(``<run>/config.yaml`` or ``<run>/.hydra/config.yaml``, the run folder being the checkpoint's
grandparent) when ``use_train_config`` is true and the file exists. This command line still applies on
top: its ``key=value`` overrides of those sections, a ``remesher=<option>`` (this command's remesher),
and a ``data=<option>`` (or ``data/source=<option>``), which replaces the run's data source by the
option's while the run's other data settings (resolution, samples, ...) stay. The model comes from the
checkpoint, so picking a model part (``decoder=...`` etc.) is an error; override single keys instead.

On a corpus (``data=corpus``) only the items that the test loader serves are remeshed
(``data.source.prepare_splits=[test]`` unless given): scoring the held-out split never prepares the
training set.

It scores the decoder's own meshes, open where its pruning dropped a cell of a crossing edge
(``model.close_holes=true``: with those holes closed, as ``topomesh-reconstruct`` writes them).

Runs ``trainer.test`` from the checkpoint (no training callbacks) and writes ``<out>/metrics.json``
and the evaluation report ``<out>/test/report/report.md`` (renders, bar charts, per-mesh CSV).
``eval_resolutions=[32,64]`` (or ``trained``: every stage of the run's progressive schedule) also
tests the same weights at those resolutions (``test_res<r>/*``).

A shipped weights file (``topomesh.pretrained``, read with ``weights_only``) brings its own network,
data settings (resolution: its default), remesher and metric settings; ``key=value`` overrides of
those still apply, and ``data=<option>`` picks the meshes.
"""

from __future__ import annotations

import copy
import json
import logging
from pathlib import Path

import hydra
from omegaconf import DictConfig, ListConfig, OmegaConf, open_dict

from topomesh.cli.common import (
    CONF_DIR,
    ConfigError,
    build,
    check_eval_resolutions,
    evaluate_at_resolutions,
    fail,
    output_dir,
    scalars,
    user_errors,
    write_report,
)

log = logging.getLogger("topomesh.eval")
# the sections of the config that the training run's saved config supplies
TRAIN_SECTIONS = ("model", "data", "remesher", "seed")
# config groups that fill model.*: the checkpoint's weights belong to the run's choice
MODEL_GROUPS = ("model", "encoder", "latent", "decoder", "loss")
SOURCE_GROUPS = ("data", "data/source")
CORPUS_TARGET = "topomesh.data.corpus.CorpusSource"


def train_config_of(ckpt: Path) -> Path | None:
    """The saved config of the run a checkpoint belongs to, if any."""
    run = ckpt.resolve().parent.parent
    for p in (run / "config.yaml", run / ".hydra" / "config.yaml"):
        if p.is_file():
            return p
    return None


def override_key(o: str) -> str:
    """The config key that a ``key=value`` / ``+key=...`` / ``~key`` override sets."""
    return o.split("=", 1)[0].lstrip("+~")


def split_overrides(overrides: list[str]) -> tuple[set[str], list[str]]:
    """(config groups picked, e.g. {"data", "experiment"}; the other overrides, as written) of Hydra's
    command-line overrides. A key is a group when ``conf/`` has a folder of that name."""
    groups, values = set(), []
    for o in overrides:
        key = override_key(o).split("@", 1)[0]
        if "." not in key and (Path(CONF_DIR) / key).is_dir():
            groups.add(key)
        else:
            values.append(o)
    return groups, values


def _raw(cfg: DictConfig, key: str):
    """The value at dotted ``key`` as composed, interpolations left unresolved."""
    parent_key, _, leaf = key.rpartition(".")
    parent = OmegaConf.select(cfg, parent_key) if parent_key else cfg
    container = OmegaConf.to_container(parent, resolve=False)
    return container[int(leaf)] if isinstance(parent, ListConfig) else container[leaf]


def _delete(cfg: DictConfig, key: str) -> None:
    parent_key, _, leaf = key.rpartition(".")
    parent = OmegaConf.select(cfg, parent_key) if parent_key else cfg
    if parent is not None and leaf in parent:
        with open_dict(parent):
            parent.pop(leaf)


def apply_train_config(cfg: DictConfig, overrides: list[str]) -> DictConfig:
    """``cfg`` with the model / data / remesher sections (and the seed) of the training run, then this
    command's picks on top: its ``key=value`` overrides of those sections (the values as Hydra
    composed them), ``remesher=<option>`` (this command's section) and ``data=<option>`` (this
    command's ``data.source`` replaces the run's; the run's other data settings stay)."""
    path = train_config_of(Path(str(cfg.ckpt_path)))
    if path is None:
        log.warning("no training config beside %s: using this command's model and data settings", cfg.ckpt_path)
        return cfg
    groups, values = split_overrides(overrides)
    picked = sorted(g for g in groups if g in MODEL_GROUPS)
    if picked:
        raise ConfigError(f"{', '.join(f'{g}=...' for g in picked)}: the model comes from the training run "
                          f"({path}); override single keys (e.g. model.metrics.points=...) or pass "
                          f"use_train_config=false to build the model from this command's config")
    train = OmegaConf.load(path)
    composed = copy.deepcopy(cfg)  # the values as composed, before the run's replace them
    with open_dict(cfg):
        for key in TRAIN_SECTIONS:
            if key not in train or (key in groups and key != "data"):
                continue  # a group picked on this command line (remesher=...) keeps this command's section
            cfg[key] = train[key]
            if key == "data" and groups & set(SOURCE_GROUPS):
                cfg.data.source = composed.data.source  # another kind of source: replaced, never merged
        for o in values:
            key = override_key(o)
            if key.split(".", 1)[0] not in TRAIN_SECTIONS:
                continue
            if o.startswith("~"):
                _delete(cfg, key)
            else:
                OmegaConf.update(cfg, key, _raw(composed, key), merge=False)
    log.info("model and data settings from %s", path)
    return cfg


def checkpoint_eval_resolutions(cfg: DictConfig, ckpt: Path) -> list[int]:
    """``eval_resolutions`` as a list; "trained": the stages of the training run's
    ``callbacks.progressive_resolution`` (else its ``data.res``); [] when null."""
    want = cfg.get("eval_resolutions")
    check_eval_resolutions(want)
    if want is None:
        return []
    if want != "trained":
        return [int(r) for r in want]
    path = train_config_of(ckpt)
    train = OmegaConf.load(path) if path is not None else cfg
    stages = OmegaConf.select(train, "callbacks.progressive_resolution.stages", default=None)
    if stages:
        return list(dict.fromkeys(int(r) for _, r in stages))
    return [int(OmegaConf.select(train, "data.res"))]


def score_every_item(cfg: DictConfig, overrides: list[str]) -> None:
    """A data source picked on this command line (``data=<option>``: meshes to evaluate, not the
    run's held-out split) is tested whole: data.holdout=false, data.num_test=null, unless either key
    is given. A corpus keeps its own hash splits either way."""
    groups, values = split_overrides(overrides)
    given = {override_key(o) for o in values}
    if groups & set(SOURCE_GROUPS) and not given & {"data.holdout", "data.num_test"}:
        with open_dict(cfg):
            cfg.data.holdout = False
            cfg.data.num_test = None


def prepare_scored_split(cfg: DictConfig, overrides: list[str]) -> None:
    """A corpus remeshes only the items that the test loader serves (``data.source.prepare_splits``:
    [test], unless given): scoring the held-out items never prepares the training set."""
    source = cfg.data.get("source")
    given = {override_key(o) for o in split_overrides(overrides)[1]}
    if source is not None and source.get("_target_") == CORPUS_TARGET and "data.source.prepare_splits" not in given:
        with open_dict(cfg):
            cfg.data.source.prepare_splits = ["test"]


def eval_config(cfg: DictConfig, overrides: list[str]) -> DictConfig:
    """The config that evaluating ``cfg.ckpt_path`` runs: the training run's settings applied (when
    ``use_train_config``), ``eval_resolutions`` resolved to a list of resolutions (or null), and no
    callbacks (they act on training steps; a training experiment's callback settings compose here so
    that every experiment evaluates with the overrides it trained with)."""
    ress = checkpoint_eval_resolutions(cfg, Path(str(cfg.ckpt_path)))
    if cfg.get("use_train_config", True):
        cfg = apply_train_config(cfg, overrides)
    score_every_item(cfg, overrides)
    prepare_scored_split(cfg, overrides)
    with open_dict(cfg):
        cfg.eval_resolutions = ress or None
        cfg.callbacks = None
    return cfg


def weights_eval_config(cfg: DictConfig, overrides: list[str], info) -> DictConfig:
    """The config that evaluating a shipped weights file runs: the data settings (resolution: the
    file's default), remesher and metric settings that came with the weights, under this command's
    ``key=value`` overrides of them; no callbacks."""
    groups, values = split_overrides(overrides)
    given = {override_key(o) for o in values}
    picked = sorted(g for g in groups if g in MODEL_GROUPS)
    if picked:
        raise ConfigError(f"{', '.join(f'{g}=...' for g in picked)}: the network comes from the weights file "
                          f"{cfg.ckpt_path}; override single keys of data / remesher / model.metrics instead")
    with open_dict(cfg):
        settings = {"data": {**info.data, "res": info.default_res}, "model.metrics": info.metrics}
        if "remesher" not in groups:
            settings["remesher"] = info.remesher
        for section, values_ in settings.items():
            for k, v in values_.items():
                if f"{section}.{k}" not in given and OmegaConf.select(cfg, section) is not None:
                    OmegaConf.update(cfg, f"{section}.{k}", v, merge=False)
        info.check_res(int(cfg.data.res))
        want = cfg.get("eval_resolutions")
        check_eval_resolutions(want)
        ress = info.resolutions if want == "trained" else [info.check_res(r) for r in want or []]
        cfg.eval_resolutions = ress or None
        cfg.callbacks = None
    score_every_item(cfg, overrides)
    prepare_scored_split(cfg, overrides)
    return cfg


def weights_model(cfg: DictConfig, net):
    """A ``TopoVAE`` around a loaded network, with this config's loss and metric settings."""
    from topomesh.lit import TopoVAE

    return TopoVAE(net.encoder, net.latent, net.decoder, loss=hydra.utils.instantiate(cfg.model.loss),
                   metrics=OmegaConf.to_container(cfg.model.metrics, resolve=True), num_renders=0,
                   export_glb=False, seed=int(cfg.seed), close_holes=bool(cfg.model.get("close_holes", False)))


def run_eval(cfg: DictConfig, overrides: list[str] | None = None) -> dict[str, float]:
    """Test ``cfg.ckpt_path`` (a Lightning checkpoint of a run, or a shipped ``topomesh.pretrained``
    weights file); returns the ``test/*`` metrics and writes metrics.json and the report.
    ``overrides``: this command line's Hydra overrides (see :func:`apply_train_config`)."""
    from topomesh.pretrained.weights import is_weights_file, load_autoencoder

    ckpt = Path(str(cfg.ckpt_path))
    if not ckpt.is_file():
        raise ConfigError(f"ckpt_path: checkpoint not found: {ckpt}")
    if is_weights_file(ckpt):
        net, info = load_autoencoder(ckpt, "cpu")
        cfg = weights_eval_config(cfg, overrides or [], info)
        restore = None  # the weights are in the model already
    else:
        cfg, restore = eval_config(cfg, overrides or []), str(ckpt)
    out = output_dir(cfg)
    OmegaConf.save(cfg, out / "config.yaml")
    datamodule, model, trainer = build(cfg)
    if restore is None:
        model = weights_model(cfg, net)
    metrics: dict[str, float] = {}
    for r in trainer.test(model, datamodule=datamodule, ckpt_path=restore):
        metrics.update(scalars(r))
    # the weights were loaded by the test above
    metrics.update(evaluate_at_resolutions(datamodule, model, trainer, list(cfg.eval_resolutions or [])))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    report = write_report(Path(trainer.default_root_dir), cfg.model, worst=int(cfg.get("report_worst", 4)))
    if report is not None:
        log.info("report: %s", report)
    return metrics


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="eval")
def main(cfg: DictConfig) -> None:
    """Console entry point (``topomesh-evaluate``)."""
    from hydra.core.hydra_config import HydraConfig

    try:
        run_eval(cfg, list(HydraConfig.get().overrides.task))
    except user_errors() as exc:
        fail("topomesh-evaluate", exc)


if __name__ == "__main__":
    main()
