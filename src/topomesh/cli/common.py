"""What ``topomesh-train`` and ``topomesh-evaluate`` share: the config folder, the checks of a composed
config, building (data module, model, trainer) from it, the multi-resolution test, the evaluation
report of a run and the one-paragraph error exit.

The config folder is ``$TOPOMESH_CONF_DIR`` if set, else ``conf/`` of the source checkout (the
package is installed editable from the repository root), else ``./conf``.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue

from topomesh.utils.resolution import MIN_RESOLUTION, check_resolution, is_power_of_two

log = logging.getLogger("topomesh.cli")


def conf_dir() -> Path:
    """The Hydra config folder: ``$TOPOMESH_CONF_DIR``, else the checkout's ``conf/`` (editable
    install), else ``./conf`` (a non-editable install run from a copy of the repository)."""
    env = os.environ.get("TOPOMESH_CONF_DIR")
    if env:
        return Path(env).resolve()
    repo = Path(__file__).resolve().parents[3] / "conf"
    if (repo / "train.yaml").is_file() or not (Path.cwd() / "conf" / "train.yaml").is_file():
        return repo
    return (Path.cwd() / "conf").resolve()


CONF_DIR = str(conf_dir())


class ConfigError(ValueError):
    """A composed config that cannot run; the message names the key and the fix."""


def check_eval_resolutions(want) -> None:
    """``eval_resolutions`` is null, "trained" or a list of powers of two >= 8."""
    if want is None or want == "trained":
        return
    ok = not isinstance(want, str) and hasattr(want, "__iter__")
    if not ok or not all(is_power_of_two(r) and r >= MIN_RESOLUTION for r in want):
        raise ConfigError(f"eval_resolutions must be null, \"trained\" or a list of powers of two >= 8, got {want}")


def check_config(cfg: DictConfig) -> None:
    """Fail fast, before anything heavy is built, on the mistakes that would fail late."""
    try:
        if is_generator(cfg):
            check_generator_config(cfg)
            return
        res = cfg.data.res
        check_resolution(res, "data.res", error=ConfigError)
        model = cfg.model
        for part in ("encoder", "latent", "decoder"):
            if part not in model or model[part] is None:
                raise ConfigError(f"model.{part} is missing: choose one with {part}=<option>")
        n_down = len(model.encoder.channels) - 1
        n_up = len(model.decoder.channels) - 1
        if n_down != n_up:
            raise ConfigError(f"the encoder downsamples {n_down} times (model.encoder.channels has {n_down + 1} "
                              f"entries) but the decoder upsamples {n_up} times (model.decoder.channels); they "
                              f"must match so that the output comes back at data.res")
        if res >> n_down < 2:
            raise ConfigError(f"data.res={res} is too small for {n_down} downsamplings (latent res < 2)")
        ratio = model.get("teacher_forcing_ratio", 1.0)
        if not 0.0 <= float(ratio) <= 1.0:
            raise ConfigError(f"model.teacher_forcing_ratio must be in [0, 1], got {ratio}")
        src = cfg.data.get("source")
        if src is not None and "root" in list(src.keys()):
            if OmegaConf.is_missing(src, "root"):
                raise ConfigError("missing mandatory value data.source.root: set it on the command line "
                                  "(data.source.root=...)")
            root = Path(str(src.root)).expanduser()
            if not root.is_dir():
                raise ConfigError(f"data.source.root: folder not found: {root}")
        check_eval_resolutions(cfg.get("eval_resolutions"))
        cbs = cfg.get("callbacks") or {}
        # the curriculum callbacks own the training switches: a fixed model value beside them would be ignored
        if cbs.get("teacher_forcing") is not None and float(ratio) != 1.0:
            raise ConfigError(f"model.teacher_forcing_ratio={ratio} would be overridden by callbacks.teacher_forcing; "
                              f"set callbacks.teacher_forcing.schedule (always / linear / off) or "
                              f"callbacks.teacher_forcing=null")
        if cbs.get("gt_guided_pruning") is not None and not model.get("gt_pruning", True):
            raise ConfigError("model.gt_pruning=false would be overridden by callbacks.gt_guided_pruning; set "
                              "callbacks.gt_guided_pruning=null to train with the model's own pruning heads")
        ckpt = cfg.get("ckpt_path")
        if ckpt not in (None, "last") and not Path(str(ckpt)).is_file():
            raise ConfigError(f"ckpt_path: checkpoint not found: {ckpt}")
    except MissingMandatoryValue as exc:
        raise ConfigError(f"missing mandatory value {exc.full_key}: set it on the command line "
                          f"({exc.full_key}=...)") from exc


# -- the latent generator's configs (model=latent_flow, data=latents) --------------------------------

GENERATOR_PACKAGE = "topomesh.generation."
LATENT_DATA = "topomesh.generation.datamodule.LatentDataModule"
VAE_ONLY_CALLBACKS = ("teacher_forcing", "gt_guided_pruning")  # they switch TopoVAE's training attributes


def is_generator(cfg: DictConfig) -> bool:
    """Whether the config trains a latent generator (its model is under ``topomesh.generation``)."""
    return str(OmegaConf.select(cfg, "model._target_", default="") or "").startswith(GENERATOR_PACKAGE)


def check_generator_config(cfg: DictConfig) -> None:
    """Fail fast on a generator config that would fail late; ConfigError names the key and the fix."""
    if str(cfg.data.get("_target_", "")) != LATENT_DATA:
        raise ConfigError("the generator (model=latent_flow) trains on latents: choose data=latents (the mesh data "
                          "set goes to data.meshes, e.g. data@data.meshes=corpus)")
    for part in ("encoder", "latent", "decoder", "loss"):
        if cfg.model.get(part) is not None:
            raise ConfigError(f"model.{part} belongs to the Topo-VAE, not the generator: remove it "
                              f"(override /{part}: null in the experiment, or ~{part} on the command line)")
    for part in ("structure", "dit"):
        if cfg.model.get(part) is None:
            raise ConfigError(f"model.{part} is missing: choose the networks with generator=<option> (conf/generator)")
    check_resolution(cfg.data.meshes.res, "data.meshes.res", error=ConfigError)
    vae = cfg.data.get("vae")
    if vae is not None and not Path(str(vae)).expanduser().is_file():
        raise ConfigError(f"data.vae: VAE weights file not found: {vae}")
    src = cfg.data.meshes.get("source")
    if src is not None and "root" in list(src.keys()):
        if OmegaConf.is_missing(src, "root"):
            raise ConfigError("missing mandatory value data.meshes.source.root: set it on the command line")
        if not Path(str(src.root)).expanduser().is_dir():
            raise ConfigError(f"data.meshes.source.root: folder not found: {src.root}")
    if cfg.get("eval_resolutions") is not None:
        raise ConfigError("eval_resolutions is for the Topo-VAE; the generator's test samples at its trained "
                          "resolution: leave it null")
    cbs = cfg.get("callbacks") or {}
    for name in VAE_ONLY_CALLBACKS:
        if cbs.get(name) is not None:
            raise ConfigError(f"callbacks.{name} drives the Topo-VAE's curriculum; set callbacks.{name}=null for the "
                              f"generator")
    ckpt = cfg.get("ckpt_path")
    if ckpt not in (None, "last") and not Path(str(ckpt)).is_file():
        raise ConfigError(f"ckpt_path: checkpoint not found: {ckpt}")


def instantiate_list(cfg: DictConfig | None, what: str) -> list:
    """Instantiate every non-null ``_target_`` entry of a dict-of-named-configs group."""
    out = []
    if not cfg:
        return out
    if not isinstance(cfg, DictConfig):
        raise ConfigError(f"{what} config must be a mapping of named entries")
    for name, conf in cfg.items():
        if conf is None:
            continue
        if not isinstance(conf, DictConfig) or "_target_" not in conf:
            raise ConfigError(f"{what}.{name} needs a _target_")
        out.append(hydra.utils.instantiate(conf))
    return out


def init_network(model, path: str, new: Sequence[str] = ()) -> None:
    """Start ``model``'s network (``TopoVAE.net``, or ``LatentFlowModule.generator``) from a weights
    file or a run's checkpoint: its shapes must match (ConfigError naming the first mismatch otherwise).
    ``shipped``: the package's weights. ``new`` (generators): modules of the model, by their dotted
    prefix (``structure.refine``, or a whole stage: ``structure``), that keep their fresh initialisation
    whether or not the file has them (a new module, or one of another size)."""
    from topomesh.pretrained.weights import DEFAULT_WEIGHTS, WeightsError, network_state

    if hasattr(model, "generator"):
        _init_generator(model, path, new)
        return
    if new:
        raise ConfigError("init_new applies to latent generators only")
    if path == "shipped":
        path = str(DEFAULT_WEIGHTS)
    try:
        state = network_state(path)
    except (WeightsError, FileNotFoundError) as exc:
        raise ConfigError(f"init_weights: {exc}") from exc
    bad = _first_mismatch(model.net.state_dict(), state)
    if bad:
        raise ConfigError(f"init_weights: {path} does not fit this model (first mismatch: {bad})")
    model.net.load_state_dict(state)
    log.info("network initialised from %s", path)


def _first_mismatch(own: dict, state: dict) -> str | None:
    """The first key that ``state`` lacks, has in another shape, or has beyond ``own``; None if they fit."""
    bad = [k for k in own if k not in state or state[k].shape != own[k].shape] + [k for k in state if k not in own]
    return bad[0] if bad else None


# the generator's latent statistics come from the data it now trains on, not from the file it starts from
_DATA_BUFFERS = ("latent_mean", "latent_std")


def _init_generator(model, path: str, new: Sequence[str] = ()) -> None:
    """``init_network`` for a latent generator: the same classes in the same order (the label embeddings
    are per class), the networks' shapes equal, but for the modules ``new`` (which keep their
    initialisation, whatever the file holds for them); the latent statistics stay the data's."""
    from topomesh.generation.weights import DEFAULT_GENERATOR, generator_state, shipped_generator
    from topomesh.pretrained.weights import WeightsError

    res = path.removeprefix("shipped")
    if path.startswith("shipped") and (res == "" or res.isdigit()):  # shipped: the default, shipped64: 64^3
        try:
            path = str(shipped_generator(int(res)) if res else DEFAULT_GENERATOR)
        except ValueError as exc:
            raise ConfigError(f"init_weights: {exc}") from exc
    try:
        state, config = generator_state(path)
    except (WeightsError, FileNotFoundError) as exc:
        raise ConfigError(f"init_weights: {exc}") from exc
    gen = model.generator
    _check_frozen_dit_latents(model, config, path)
    classes = list(config["generator"].get("classes", []))
    if classes != list(gen.classes):
        raise ConfigError(f"init_weights: {path} was trained on classes {classes}, this data has "
                          f"{list(gen.classes)} (same names in the same order needed)")
    own = {k: v for k, v in gen.state_dict().items() if k not in _DATA_BUFFERS}
    prefixes = tuple(f"{m}." for m in new)
    unknown = [m for m in new if not any(k.startswith(f"{m}.") for k in own)]
    if unknown:
        raise ConfigError(f"init_new: this generator has no module {unknown[0]!r}")
    fresh = {k for k in own if k.startswith(prefixes)}
    own = {k: v for k, v in own.items() if k not in fresh}
    state = {k: v for k, v in state.items() if k not in _DATA_BUFFERS and not k.startswith(prefixes)}
    bad = _first_mismatch(own, state)
    if bad:
        raise ConfigError(f"init_weights: {path} does not fit this generator (first mismatch: {bad})")
    gen.load_state_dict(state, strict=False)
    if fresh:
        log.info("kept the new modules %s at their initialisation (%d tensors)", list(new), len(fresh))
    log.info("generator initialised from %s (trained at res %s; now res %d)", path,
             config["generator"].get("res"), gen.res)


def _check_frozen_dit_latents(model, config: dict, path: str) -> None:
    """A frozen stage 2 (``model.trained_stages`` without ``latent``) keeps the latent statistics it was
    trained with only on the latents of the same VAE latent side: refuse data encoded by another."""
    if "latent" in getattr(model, "trained_stages", ("latent",)):
        return
    want = str(config.get("vae", {}).get("latent_sha256", ""))
    got = str(getattr(model, "vae_identity", {}).get("latent_sha256", ""))
    if want and got and want != got:
        raise ConfigError(f"init_weights: {path}'s stage 2 (frozen here) was trained on the latents of the VAE with "
                          f"latent side {want[:12]}, but data.vae encodes with {got[:12]}: pass data.vae=<that VAE>, "
                          "or train stage 2 too (model.trained_stages=[structure,latent])")


def build(cfg: DictConfig, extra_callbacks: list | None = None):
    """(datamodule, model, trainer) from a config, checked first; the trainer gets the callbacks of
    ``cfg.callbacks`` (none when it is null) and ``extra_callbacks``."""
    import lightning as L
    import torch

    check_config(cfg)
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    L.seed_everything(cfg.seed, workers=True)
    log.info("data: %s", OmegaConf.select(cfg, "data.source._target_")
             or OmegaConf.select(cfg, "data.meshes.source._target_", default="?"))
    datamodule = hydra.utils.instantiate(cfg.data)
    # a data module may supply model arguments only the data knows (the latent generator's classes,
    # latent statistics and VAE): LatentDataModule.model_kwargs, which encodes the latents first
    kwargs = datamodule.model_kwargs() if hasattr(datamodule, "model_kwargs") else {}
    model = hydra.utils.instantiate(cfg.model, **kwargs)
    if cfg.get("init_weights"):
        init_network(model, str(cfg.init_weights), list(cfg.get("init_new") or ()))
    elif cfg.get("init_new"):
        raise ConfigError("init_new names modules new to init_weights' file, but init_weights is not set")
    callbacks = instantiate_list(cfg.get("callbacks"), "callbacks") + list(extra_callbacks or [])
    loggers = instantiate_list(cfg.get("logger"), "logger")
    trainer = hydra.utils.instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False)
    for lg in loggers:
        lg.log_hyperparams(OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False))
    return datamodule, model, trainer


def output_dir(cfg: DictConfig) -> Path:
    """``paths.output_dir``, created."""
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    return out


def scalars(metrics: dict) -> dict[str, float]:
    return {k: float(v) for k, v in metrics.items()}


def write_report(root: Path, model_cfg: DictConfig, worst: int = 4) -> Path | None:
    """The evaluation report (``root/test/report/report.md``) of the test meshes the module exported
    under ``root/test/{pred,gt}``, with the model's metric settings; None when nothing was exported."""
    from topomesh.metrics import MetricSettings
    from topomesh.report import build_report

    pred, gt = root / "test" / "pred", root / "test" / "gt"
    if not pred.is_dir():
        return None
    settings = MetricSettings(**OmegaConf.to_container(model_cfg.get("metrics") or {}, resolve=True))
    return build_report(pred, gt, root / "test" / "report", settings, worst=worst, progress=False)


def eval_resolutions(cfg: DictConfig, trainer) -> list[int]:
    """The resolutions of the multi-resolution test: ``eval_resolutions`` as a list, or "trained" (every
    stage of the trainer's ``ProgressiveResolution`` callback, else ``data.res``); [] when null."""
    from topomesh.callbacks import ProgressiveResolution

    want = cfg.get("eval_resolutions")
    if want is None:
        return []
    if want == "trained":
        for cb in trainer.callbacks:
            if isinstance(cb, ProgressiveResolution):
                return cb.resolutions
        return [int(cfg.data.res)]
    check_eval_resolutions(want)
    return [int(r) for r in want]


def evaluate_at_resolutions(datamodule, model, trainer, ress: list[int]) -> dict[str, float]:
    """Test the model's current weights at each resolution of ``ress``: metrics ``test_res<r>/<metric>``
    and the exported meshes under ``<run>/test_res<r>`` (the same weights decode at every resolution).
    The data module and the model are back at their own resolution and test prefix afterwards."""
    out: dict[str, float] = {}
    if not ress:
        return out
    final = datamodule.res
    for r in ress:
        datamodule.set_resolution(r)
        model.test_prefix = f"test_res{r}"
        for res in trainer.test(model, datamodule=datamodule):
            out.update(scalars(res))
    model.test_prefix = "test"
    datamodule.set_resolution(final)
    return out


def user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that mean bad input or a bad config (not a bug): the entry points print them as one
    paragraph with :func:`fail` instead of a traceback."""
    from hydra.errors import InstantiationException

    from topomesh.data.sources import DataSourceError

    return (ConfigError, DataSourceError, MissingMandatoryValue, InstantiationException, FileNotFoundError)


def fail(prog: str, exc: BaseException) -> None:
    """Print a one-paragraph error (no traceback) and exit with status 2."""
    print(f"{prog}: error: {exc}", file=sys.stderr)
    raise SystemExit(2) from exc
