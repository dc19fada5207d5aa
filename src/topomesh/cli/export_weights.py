"""``topomesh-export-weights RUN_OR_CKPT OUT.pt``: a training run's checkpoint -> a shipped weights file.

RUN_OR_CKPT is a run folder (its ``checkpoints/last.ckpt`` is used) or a checkpoint file whose run
folder (the checkpoint's grandparent) holds the run's ``config.yaml`` (or ``.hydra/config.yaml``;
``--config`` names another). The checkpoint is read with ``torch.load(weights_only=True)``; the
network, data, remesher and metric settings come from the config, resolved to plain dicts here (the
only place that reads OmegaConf), and the training settings go into the file's provenance.
``--reference MESH`` (repeatable) reconstructs MESH with the written file and stores its metrics,
the regression reference of ``tests/pretrained``; ``--card`` writes the model card. Prints the size.
Bad input exits with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

PROG = "topomesh-export-weights"
DEFAULT_RESOLUTIONS = (64, 128)
# the Remesher settings that are chosen per call, not stored with the weights
PER_CALL_REMESHER = ("_target_", "res", "device")
CURRICULUM = ("teacher_forcing", "gt_guided_pruning", "progressive_resolution")


class RunConfigError(ValueError):
    """A run folder or config that cannot give the weights' config."""


def find_checkpoint(run_or_ckpt) -> Path:
    """The checkpoint of a run folder (``checkpoints/last.ckpt``) or the file itself."""
    p = Path(run_or_ckpt)
    if p.is_dir():
        last = p / "checkpoints" / "last.ckpt"
        if not last.is_file():
            raise RunConfigError(f"{p}: a folder without checkpoints/last.ckpt (pass a run folder or a .ckpt file)")
        return last
    if not p.is_file():
        raise RunConfigError(f"{p}: no such run folder or checkpoint file")
    return p


def run_config_path(ckpt: Path) -> Path | None:
    """The saved config of the run ``ckpt`` belongs to (``<run>/config.yaml`` or ``<run>/.hydra/config.yaml``,
    the run being the checkpoint's grandparent), if any."""
    run = ckpt.resolve().parent.parent
    return next((c for c in (run / "config.yaml", run / ".hydra" / "config.yaml") if c.is_file()), None)


_REQUIRED = object()


def _plain(cfg, key: str, default=_REQUIRED):
    """``cfg.<key>`` resolved to plain containers; ``default`` when absent or not resolvable outside
    the run (e.g. ``${hydra:...}``), RunConfigError when there is no default."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        node = OmegaConf.select(cfg, key, throw_on_missing=True)
        if node is None:
            if default is _REQUIRED:
                raise RunConfigError(f"the run config has no {key}")
            return default
        return OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node
    except (OmegaConfBaseException, ValueError) as exc:
        if default is not _REQUIRED:
            return default
        raise RunConfigError(f"{key} cannot be resolved outside the training run ({type(exc).__name__}: "
                             f"{exc})") from exc


def trained_resolutions(cfg) -> list[int]:
    """data.res and every stage and replay resolution of a progressive-resolution schedule."""
    ress = [int(_plain(cfg, "data.res"))]
    stages = _plain(cfg, "callbacks.progressive_resolution.stages", default=[])
    replay = _plain(cfg, "callbacks.progressive_resolution.replay", default=[])
    return sorted({*ress, *(int(r) for _, r in stages or []), *(int(r) for r in replay or [])})


def weights_config(cfg, resolutions=None, default_res: int | None = None) -> dict:
    """The plain config of ``pretrained.spec.check_config`` from a run's OmegaConf config."""
    from topomesh.pretrained.spec import DATA_KEYS

    network = {p: _plain(cfg, f"model.{p}") for p in ("encoder", "latent", "decoder")}
    missing = [p for p, v in network.items() if not isinstance(v, dict)]
    if missing:
        raise RunConfigError(f"the run config has no model.{missing[0]} section")
    data = {k: _plain(cfg, f"data.{k}", default=None) for k in DATA_KEYS}
    absent = [k for k in DATA_KEYS if data[k] is None and k != "num_points"]  # num_points: null = all points
    if absent:
        raise RunConfigError(f"the run config has no data.{absent[0]}")
    samples_res = _plain(cfg, "data.samples_res", default=None)
    if samples_res is not None:
        data["samples_res"] = samples_res
    remesher = {k: v for k, v in (_plain(cfg, "remesher", default={}) or {}).items() if k not in PER_CALL_REMESHER}
    if not remesher:
        remesher = {k: v for k, v in (_plain(cfg, "data.remesher", default={}) or {}).items()
                    if k not in PER_CALL_REMESHER}
    ress = sorted({*trained_resolutions(cfg), *(resolutions or DEFAULT_RESOLUTIONS)})
    if default_res is None:
        default_res = 64 if 64 in ress else max(trained_resolutions(cfg))
    return {"network": network, "data": data, "remesher": remesher,
            "metrics": _plain(cfg, "model.metrics", default={}) or {}, "resolutions": ress,
            "default_res": int(default_res)}


def training_provenance(cfg, run: Path) -> dict:
    """What the run's config says about its training (plain values; unresolvable parts left out)."""
    data_keys = ("res", "limit", "holdout", "num_val", "num_test", "repeat", "batch_size", "points", "samples")
    out = {
        "run": run.name,
        "data": {"source": _plain(cfg, "data.source", default={}),
                 **{k: _plain(cfg, f"data.{k}", default=None) for k in data_keys}},
        "resolutions": trained_resolutions(cfg),
        "seed": _plain(cfg, "seed", default=None),
        "trainer": {k: _plain(cfg, f"trainer.{k}", default=None)
                    for k in ("accelerator", "devices", "num_nodes", "precision", "max_steps")},
        "optimizer": _plain(cfg, "model.optimizer", default={}),
        "scheduler": _plain(cfg, "model.scheduler", default=None),
        "loss": _plain(cfg, "model.loss", default={}),
        "curriculum": {k: _plain(cfg, f"callbacks.{k}", default=None) for k in CURRICULUM},
    }
    out["curriculum"] = {k: v for k, v in out["curriculum"].items() if v is not None}
    return out


def code_version() -> dict:
    """The git commit of the topomesh checkout (editable installs), when git can tell."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {}
    return {"commit": commit}


def load_run_config(ckpt: Path, config: str | None):
    from omegaconf import OmegaConf

    path = Path(config) if config else run_config_path(ckpt)
    if path is None or not path.is_file():
        raise RunConfigError(f"{ckpt}: no config.yaml of its run (looked in {ckpt.resolve().parent.parent}); "
                             f"pass --config")
    try:
        return OmegaConf.load(path), path
    except Exception as exc:  # yaml and OmegaConf raise many types
        raise RunConfigError(f"{path}: cannot read the run config ({type(exc).__name__}: {exc})") from exc


def checkpoint_weights_config(ckpt, config: str | None = None) -> dict:
    """The weights config of a Lightning checkpoint from its run's config.yaml (for
    ``load_autoencoder(ckpt, config=...)``)."""
    cfg, _ = load_run_config(Path(ckpt), config)
    return weights_config(cfg)


def _ints(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from exc


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a training run folder, or a checkpoint (.ckpt) of one")
    ap.add_argument("output", help="the weights file to write (.pt)")
    ap.add_argument("--fp16", action="store_true", help="store float tensors as float16 (half the size)")
    ap.add_argument("--config", help="the run's config.yaml (default: beside the run's checkpoints/ folder)")
    ap.add_argument("--resolutions", type=_ints, default=None,
                    help="resolutions the weights are offered at, besides the trained ones (default 64,128)")
    ap.add_argument("--default-res", type=int, default=None, help="resolution used when none is asked for")
    ap.add_argument("--reference", action="append", default=[], metavar="MESH",
                    help="reconstruct MESH and store its metrics as the regression reference (repeatable)")
    ap.add_argument("--reference-res", type=int, default=None, help="resolution of the references (default: default)")
    ap.add_argument("--device", default="cpu", help="where the references are reconstructed (default cpu)")
    ap.add_argument("--status", help="the model card's status paragraph (e.g. 'placeholder ...')")
    ap.add_argument("--extra", help="a JSON file of more provenance (its 'training' entries merge into training)")
    ap.add_argument("--card", help="also write the model card (Markdown) here")
    return ap.parse_args(argv)


def _fail(msg: str) -> int:
    print(f"{PROG}: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    args = parse_args(argv)
    if Path(args.output).suffix.lower() != ".pt":
        return _fail(f"the output must be a .pt file, got {args.output}")
    from topomesh.pretrained.export import export_checkpoint
    from topomesh.pretrained.model_card import write_model_card
    from topomesh.pretrained.spec import SpecError
    from topomesh.pretrained.weights import WeightsError
    from topomesh.remesh.errors import MeshInputError

    try:
        ckpt = find_checkpoint(args.run)
        cfg, cfg_path = load_run_config(ckpt, args.config)
        config = weights_config(cfg, args.resolutions, args.default_res)
        provenance = {"training": training_provenance(cfg, cfg_path.parent if cfg_path.parent.name != ".hydra"
                                                      else cfg_path.parent.parent),
                      "code": code_version()}
        if args.status:
            provenance["status"] = args.status
        if args.extra:
            extra = json.loads(Path(args.extra).read_text())
            if not isinstance(extra, dict):
                return _fail(f"{args.extra}: --extra must hold a JSON object")
            provenance["training"].update(extra.pop("training", {}))
            provenance.update(extra)
        result = export_checkpoint(ckpt, config, args.output, fp16=args.fp16, provenance=provenance,
                                   references=args.reference, reference_res=args.reference_res, device=args.device)
    except (RunConfigError, WeightsError, SpecError, MeshInputError, FileNotFoundError,
            json.JSONDecodeError) as exc:
        return _fail(str(exc))
    except ValueError as exc:
        return _fail(str(exc))
    print(f"wrote {result.path}: {result.bytes / 1e6:.3f} MB ({result.bytes} bytes), {result.info.num_params:,} "
          f"parameters as {result.info.dtype}, step {result.info.provenance['checkpoint'].get('global_step')}, "
          f"resolutions {result.info.resolutions}")
    for ref in result.references:
        m = ref["metrics"]
        print(f"reference {ref['mesh']} at {ref['res']}: " + ", ".join(f"{k} {v:.4g}" for k, v in m.items()))
    if args.card:
        print(f"wrote {write_model_card(result.path, args.card)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
