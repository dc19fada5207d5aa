"""Plain-dict specs of the network and what the shipped weights need besides it.

A network spec is ``{"encoder": {...}, "latent": {...}, "decoder": {...}}``, each part the resolved
keyword arguments of its class plus ``_target_``, exactly as ``conf/encoder|latent|decoder`` write
them into ``model.*`` (``encoder`` / ``latent`` / ``decoder`` of a training run's ``config.yaml``).
``build_autoencoder`` imports only classes under ``topomesh.`` that are ``torch.nn.Module``s, so a
weights file cannot name arbitrary code to run; nothing here reads Hydra or OmegaConf objects (the
CLI turns a run's config into these dicts).

The full config stored beside the state dict (``check_config``):

    network     the three part specs above
    data        res (training resolution), points ("samples" | "vertices"), num_points, samples,
                eval_points, seed: how a mesh becomes the encoder's input (``data.*`` of the run);
                optional samples_res (``data.prepare_types.samples_at``: more samples on finer grids)
    remesher    the Remesher settings but res and device (distance, eps, crossing_iters, ...: ``remesher.*``
                of the run; resolution and device are chosen per call)
    metrics     keyword arguments of ``metrics.MetricSettings`` (``model.metrics`` of the run)
    resolutions the grid resolutions the weights are offered at (powers of two)
    default_res the one used when the caller names none
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping

from torch import nn

from topomesh.models.autoencoder import MeshAutoencoder
from topomesh.utils.resolution import is_power_of_two

PARTS = ("encoder", "latent", "decoder")
TARGET_PREFIX = "topomesh."
DATA_KEYS = ("res", "points", "num_points", "samples", "eval_points", "seed")
REMESHER_KEYS = ("distance", "eps")  # and any other Remesher setting but res and device


class SpecError(ValueError):
    """A network spec or weights config that cannot be used; the message names the key."""


def check_plain(value, where: str = "config") -> None:
    """SpecError unless ``value`` is made of dicts with str keys, lists, str, int, finite float, bool
    and None only (what ``torch.load(weights_only=True)`` and JSON both carry)."""
    # exact types: subclasses (torch's TorchVersion is a str) are refused by weights_only loading
    kind = type(value)
    if value is None or kind in (str, bool, int):
        return
    if kind is float:
        if not math.isfinite(value):
            raise SpecError(f"{where}: non-finite number {value}")
        return
    if kind in (list, tuple):
        for i, v in enumerate(value):
            check_plain(v, f"{where}[{i}]")
        return
    if kind is dict:
        for k, v in value.items():
            if not isinstance(k, str):
                raise SpecError(f"{where}: key {k!r} is not a string")
            check_plain(v, f"{where}.{k}")
        return
    raise SpecError(f"{where}: {type(value).__name__} is not a plain value (dict, list, str, number, bool, None)")


def resolve_target(target) -> type:
    """The class named by ``target``: a ``torch.nn.Module`` subclass under ``topomesh.``."""
    if not isinstance(target, str) or not target.startswith(TARGET_PREFIX) or target.count(".") < 2:
        raise SpecError(f"_target_ must name a class under {TARGET_PREFIX!r} (module.Class), got {target!r}")
    module, _, name = target.rpartition(".")
    try:
        cls = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as exc:
        raise SpecError(f"_target_ {target!r} does not exist in this topomesh ({exc})") from exc
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise SpecError(f"_target_ {target!r} is not a torch.nn.Module class")
    return cls


def instantiate_part(spec: Mapping, where: str) -> nn.Module:
    """``cls(**kwargs)`` of one part spec (no nested targets: the parts take plain arguments)."""
    if not isinstance(spec, Mapping) or "_target_" not in spec:
        raise SpecError(f"network.{where} must be a dict with a _target_, got {type(spec).__name__}")
    check_plain(spec, f"network.{where}")
    kwargs = {k: v for k, v in spec.items() if k != "_target_"}
    for k, v in kwargs.items():
        if k.startswith("_"):
            raise SpecError(f"network.{where}.{k}: only _target_ is understood among underscore keys")
        if isinstance(v, Mapping) and "_target_" in v:
            raise SpecError(f"network.{where}.{k}: nested _target_ entries are not supported")
    cls = resolve_target(spec["_target_"])
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"network.{where}: {spec['_target_']} cannot be built from {sorted(kwargs)}: {exc}") from exc


def build_autoencoder(network: Mapping) -> MeshAutoencoder:
    """A freshly initialised ``MeshAutoencoder`` from a network spec (module docstring)."""
    if not isinstance(network, Mapping) or set(network) != set(PARTS):
        got = sorted(network) if isinstance(network, Mapping) else type(network).__name__
        raise SpecError(f"network must have exactly the parts {list(PARTS)}, got {got}")
    parts = {p: instantiate_part(network[p], p) for p in PARTS}
    try:
        return MeshAutoencoder(parts["encoder"], parts["latent"], parts["decoder"])
    except (TypeError, ValueError, AttributeError) as exc:
        raise SpecError(f"network: the parts do not fit together: {exc}") from exc


def check_config(config) -> dict:
    """``config`` (module docstring) checked; returns it. SpecError names the first problem."""
    if not isinstance(config, Mapping):
        raise SpecError(f"config must be a dict, got {type(config).__name__}")
    check_plain(config)
    for key in ("network", "data", "remesher", "metrics", "resolutions", "default_res"):
        if key not in config:
            raise SpecError(f"config has no {key!r} entry")
    for section, keys in (("data", DATA_KEYS), ("remesher", REMESHER_KEYS)):
        if not isinstance(config[section], Mapping):
            raise SpecError(f"config.{section} must be a dict")
        missing = [k for k in keys if k not in config[section]]
        if missing:
            raise SpecError(f"config.{section} lacks {missing}")
    if not isinstance(config["metrics"], Mapping):
        raise SpecError("config.metrics must be a dict")
    ress = config["resolutions"]
    if not isinstance(ress, (list, tuple)) or not ress or not all(is_power_of_two(r) and r >= 8 for r in ress):
        raise SpecError(f"config.resolutions must be a non-empty list of powers of two >= 8, got {ress!r}")
    if config["default_res"] not in ress:
        raise SpecError(f"config.default_res {config['default_res']!r} is not one of config.resolutions {list(ress)}")
    if not is_power_of_two(config["data"]["res"]):
        raise SpecError(f"config.data.res must be a power of two, got {config['data']['res']!r}")
    sres = config["data"].get("samples_res")
    if sres is not None and not is_power_of_two(sres):
        raise SpecError(f"config.data.samples_res must be null or a power of two, got {sres!r}")
    return dict(config)
