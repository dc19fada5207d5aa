"""The generator's weights file: plain tensors and dicts, read back only with
``torch.load(weights_only=True)`` (the format of ``topomesh.pretrained.weights``, whose loading,
checksum and plain-value helpers it uses).

    {"format": "topomesh.generation.weights", "format_version": 1,
     "dtype": "float16" | "float32",
     "state_dict": {name: tensor},        # LatentGenerator.state_dict()
     "state_sha256": hex,                 # corruption check
     "config": {"generator": LatentGenerator.spec(),           # networks, classes, latent statistics
                "vae": {"state_sha256": hex, "latent_sha256": hex,                   # the VAE whose latents it learnt
                        "decoder_sha256": hex, "file": name}},                     # (decoder_sha256: newer files)
     "provenance": {...}}                 # optional "sampling": stage 1's default solver (below)

The generator samples latents of one VAE: ``config["vae"]["state_sha256"]`` is that VAE's
``latent_cache.vae_digest``, ``latent_sha256`` its ``latent_space_digest`` (encoder and latent head) and
``decoder_sha256`` its ``decoder_digest``. ``check_vae`` passes a VAE with the same latent side (a
decoder-only fine-tune of that VAE) or the same decoder (an encoder-only fine-tune: the sampled latents
decode to the same meshes) and refuses any other. Files without ``latent_sha256`` accept only the exact VAE.

``provenance["sampling"]`` = ``{"structure_sampler": "euler" | "heun", "structure_steps": int}`` is the
stage-1 solver that ``topomesh-generate`` uses unless told otherwise (the setting the file's card
scores); files without it sample stage 1 with Euler at the run's ``--steps``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import torch

from topomesh.generation.flow import SAMPLERS
from topomesh.generation.generator import LatentGenerator, build_generator
from topomesh.generation.latent_cache import decoder_digest, latent_space_digest, latent_space_mismatch
from topomesh.pretrained.spec import SpecError, check_plain
from topomesh.pretrained.weights import (
    WeightsError,
    check_payload,
    checkpoint_meta,
    merged_provenance,
    resolve_device,
    state_digest,
    torch_load_safe,
    write_payload,
)

FORMAT = "topomesh.generation.weights"
FORMAT_VERSION = 1
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
# The shipped generators by the resolution they decode at: 32^3 is the default (the fastest on a CPU),
# 64^3 the target resolution (closer to the held-out shapes). Each has its model card beside it.
SHIPPED_GENERATORS = {32: WEIGHTS_DIR / "generator.pt", 64: WEIGHTS_DIR / "generator64.pt"}


def card_path(weights) -> Path:
    """The model card beside a generator file: ``MODEL_CARD<x>.md`` for ``generator<x>.pt`` (so the
    shipped files' cards do not overwrite each other), ``MODEL_CARD.md`` for any other name."""
    p = Path(weights)
    return p.with_name(f"MODEL_CARD{p.stem.removeprefix('generator')}.md" if p.stem.startswith("generator")
                       else "MODEL_CARD.md")


SHIPPED_CARDS = {res: card_path(p) for res, p in SHIPPED_GENERATORS.items()}
DEFAULT_GENERATOR = SHIPPED_GENERATORS[32]
# the image-conditioning option (generation.image_cond), 32^3: topomesh-generate --image uses it by default
SHIPPED_IMAGE_GENERATOR = WEIGHTS_DIR / "generator_image.pt"
CKPT_PREFIX = "generator."  # LatentFlowModule keeps the LatentGenerator as ``self.generator``
CKPT_KEY = "topomesh_generator"  # the checkpoint entry with the generator's spec and VAE (on_save_checkpoint)


@dataclass(frozen=True)
class GeneratorInfo:
    """What came with the generator: the file, dtype, config, provenance and parameter count."""

    path: Path
    dtype: str
    config: dict
    provenance: dict = field(default_factory=dict)
    num_params: int = 0

    @property
    def classes(self) -> list[str]:
        return list(self.config["generator"]["classes"])

    @property
    def vae_sha256(self) -> str:
        return str(self.config["vae"]["state_sha256"])

    @property
    def latent_sha256(self) -> str:
        return str(self.config["vae"].get("latent_sha256", ""))

    @property
    def decoder_sha256(self) -> str:
        return str(self.config["vae"].get("decoder_sha256", ""))

    @property
    def vae_file(self) -> str:
        return str(self.config["vae"].get("file", ""))

    @property
    def res(self) -> int:
        return int(self.config["generator"]["res"])

    @property
    def latent_res(self) -> int:
        return int(self.config["generator"]["latent_res"])

    @property
    def sampling(self) -> dict | None:
        """Stage 1's default solver, ``{"structure_sampler", "structure_steps"}``, or None (Euler at the
        caller's steps)."""
        s = self.provenance.get("sampling")
        return None if s is None else {"structure_sampler": s["structure_sampler"],
                                       "structure_steps": int(s["structure_steps"])}


def stage1_sampling(info: GeneratorInfo, sampler: str | None = None,
                    steps: int | None = None) -> tuple[str, int | None]:
    """Stage 1's (solver, steps) for a run of the generator ``info``: what the caller names, else the
    file's ``sampling``; steps None means the run's steps (Euler at them for a file without ``sampling``).
    The file's steps apply only with the file's solver."""
    default = info.sampling or {"structure_sampler": "euler", "structure_steps": None}
    sampler = default["structure_sampler"] if sampler is None else sampler
    if steps is None and sampler == default["structure_sampler"]:
        steps = default["structure_steps"]
    return sampler, steps


def check_sampling(sampling, where) -> None:
    """WeightsError naming ``where`` unless ``sampling`` is None or ``{"structure_sampler": one of
    SAMPLERS, "structure_steps": a positive int}``."""
    if sampling is None:
        return
    ok = (isinstance(sampling, dict) and set(sampling) == {"structure_sampler", "structure_steps"}
          and sampling["structure_sampler"] in SAMPLERS and isinstance(sampling["structure_steps"], int)
          and not isinstance(sampling["structure_steps"], bool) and sampling["structure_steps"] >= 1)
    if not ok:
        raise WeightsError(f"{where}: provenance 'sampling' must be {{'structure_sampler': one of {SAMPLERS}, "
                           f"'structure_steps': a positive int}}, got {sampling!r}")


def _check_config(config, where) -> dict:
    if not isinstance(config, dict) or not isinstance(config.get("generator"), dict) \
            or not isinstance(config.get("vae"), dict) or not config["vae"].get("state_sha256"):
        raise WeightsError(f"{where}: the config must hold 'generator' (its spec) and 'vae' (with state_sha256)")
    try:
        check_plain(config, "config")
    except SpecError as exc:
        raise WeightsError(f"{where}: {exc}") from exc
    return config


def save_generator(path, generator: LatentGenerator, vae: Mapping, provenance: Mapping | None = None, *,
                   fp16: bool = False) -> int:
    """Write the generator (float16 tensors with ``fp16``) with the VAE's identity ``vae``
    ({"state_sha256", "file"}) and a plain ``provenance`` dict, atomically; returns the bytes written."""
    config = _check_config({"generator": generator.spec(), "vae": dict(vae)}, path)
    provenance = dict(provenance or {})
    try:
        check_plain(provenance, "provenance")
    except SpecError as exc:
        raise WeightsError(f"cannot save {path}: {exc}") from exc
    state = {}
    for k, t in generator.state_dict().items():
        t = t.detach().cpu().clone()
        state[k] = t.half() if fp16 and t.is_floating_point() else t
    payload = {"format": FORMAT, "format_version": FORMAT_VERSION, "dtype": "float16" if fp16 else "float32",
               "state_dict": state, "state_sha256": state_digest(state), "config": config, "provenance": provenance}
    return write_payload(path, payload)


def read_generator(path) -> dict:
    """The checked contents of a generator weights file; WeightsError otherwise."""
    p = Path(path)
    return _checked_generator(torch_load_safe(p), p)


def _checked_generator(obj, p: Path) -> dict:
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        if isinstance(obj, dict) and obj.get("format") == "topomesh.pretrained.weights":
            raise WeightsError(f"{p}: a Topo-VAE weights file, not a generator (pass it as the VAE)")
        if isinstance(obj, dict) and "pytorch-lightning_version" in obj:
            raise WeightsError(f"{p}: a Lightning checkpoint; export it first "
                               f"(python -m topomesh.cli.export_generator {p} OUT.pt)")
        raise WeightsError(f"{p}: not a topomesh generator file (no format {FORMAT!r} marker)")
    check_payload(obj, p, "generator", FORMAT_VERSION)
    _check_config(obj.get("config"), p)
    try:
        check_plain(obj.get("provenance", {}), "provenance")
    except SpecError as exc:
        raise WeightsError(f"{p}: {exc}") from exc
    check_sampling(obj.get("provenance", {}).get("sampling"), p)
    return obj


def generator_from_state(spec: dict, state: Mapping, where) -> LatentGenerator:
    """A generator built from its spec with ``state`` loaded (strict, in float32); WeightsError naming ``where``."""
    try:
        gen = build_generator(spec)
    except (TypeError, ValueError) as exc:
        raise WeightsError(f"{where}: the generator config cannot be built: {exc}") from exc
    try:
        gen.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()}, strict=True)
    except RuntimeError as exc:
        first = " ".join(s.strip() for s in str(exc).splitlines()[:3])
        raise WeightsError(f"{where}: the weights do not fit the generator of the config: {first}") from exc
    return gen


def shipped_generator(res: int) -> Path:
    """The shipped generator that decodes at ``res``³; ValueError naming the shipped resolutions otherwise."""
    if res not in SHIPPED_GENERATORS:
        raise ValueError(f"no generator is shipped for res {res}; shipped: {sorted(SHIPPED_GENERATORS)}")
    return SHIPPED_GENERATORS[res]


def load_generator(path=None, device="cpu") -> tuple[LatentGenerator, GeneratorInfo]:
    """The generator of a weights file (default: the shipped ``DEFAULT_GENERATOR``) in eval mode on
    ``device``, with its ``GeneratorInfo``. WeightsError for a missing, corrupt, unsafe or mismatched
    file; ValueError for a bad device."""
    dev = resolve_device(device)
    p = Path(DEFAULT_GENERATOR if path is None else path)
    obj = read_generator(p)
    gen = generator_from_state(obj["config"]["generator"], obj["state_dict"], p).to(dev).eval()
    n = sum(t.numel() for t in gen.parameters())
    return gen, GeneratorInfo(path=p, dtype=obj["dtype"], config=obj["config"],
                              provenance=dict(obj.get("provenance", {})), num_params=n)


def checkpoint_generator(path) -> tuple[LatentGenerator, dict, dict]:
    """(generator, config, checkpoint facts) of a Lightning checkpoint of ``LatentFlowModule``
    (read with ``weights_only=True``)."""
    p = Path(path)
    ckpt = torch_load_safe(p)
    state, config = _checkpoint_parts(ckpt, p)
    return generator_from_state(config["generator"], state, p), config, checkpoint_meta(ckpt)


def _checkpoint_parts(ckpt, p: Path) -> tuple[dict, dict]:
    """(generator state, config) of a loaded ``LatentFlowModule`` checkpoint; where the run kept a moving
    average of its weights (``callbacks.ema.EMA``), the average's, as the run itself exports and tests."""
    if not isinstance(ckpt, dict) or "pytorch-lightning_version" not in ckpt or CKPT_KEY not in ckpt:
        raise WeightsError(f"{p}: not a Lightning checkpoint of a topomesh generator (no {CKPT_KEY!r} entry)")
    config = _check_config(ckpt[CKPT_KEY], p)
    merged = dict(ckpt.get("state_dict", {}))
    merged.update(_ema_shadow(ckpt))
    state = {k[len(CKPT_PREFIX):]: v for k, v in merged.items() if k.startswith(CKPT_PREFIX)}
    if not state:
        raise WeightsError(f"{p}: the checkpoint's state_dict has no {CKPT_PREFIX}* entries")
    return state, config


def _ema_shadow(ckpt: dict) -> dict:
    """The EMA callback's averaged parameters in a checkpoint (``{}`` without one)."""
    for key, st in (ckpt.get("callbacks") or {}).items():
        if str(key).split("{")[0] == "EMA" and isinstance(st, dict):
            return dict(st.get("shadow", {}))
    return {}


def generator_state(path) -> tuple[dict[str, torch.Tensor], dict]:
    """(state in float32, config) of a generator weights file or of a ``LatentFlowModule`` checkpoint,
    read with ``weights_only``: the starting point of a fine-tuning run (another resolution, more steps)."""
    p = Path(path)
    obj = torch_load_safe(p)
    if isinstance(obj, dict) and "pytorch-lightning_version" in obj:
        state, config = _checkpoint_parts(obj, p)
    else:
        obj = _checked_generator(obj, p)
        config, state = obj["config"], obj["state_dict"]
    return {k: v.float() if v.is_floating_point() else v for k, v in state.items()}, config


def record_decoder(path, vae) -> int:
    """Record ``vae``'s decoder (``latent_cache.decoder_digest``) in the generator file ``path`` as the one
    its samples decode through, so that encoder-only fine-tunes of ``vae`` pass ``check_vae`` too. For
    files written before the decoder was recorded; ``vae`` must have the latent side the generator was
    trained on (ValueError otherwise). Rewrites the file atomically; returns the bytes written."""
    p = Path(path)
    obj = read_generator(p)
    ident = obj["config"]["vae"]
    got = latent_space_digest(vae)
    if not ident.get("latent_sha256") or got != ident["latent_sha256"]:
        raise ValueError(f"{p.name} was not trained on the latents of this VAE (latent sha256 {got[:12]}, "
                         f"not {str(ident.get('latent_sha256') or '(unrecorded)')[:12]}): its decoder is not "
                         "the generator's to record")
    ident["decoder_sha256"] = decoder_digest(vae)
    return write_payload(p, obj)


def update_provenance(path, entries: Mapping) -> int:
    """Set the plain ``entries`` in the provenance of the generator file ``path`` (a later evaluation,
    say); the network and its config are kept as they are. Rewrites the file atomically; returns the
    bytes written."""
    p = Path(path)
    obj = read_generator(p)
    check_sampling(entries.get("sampling"), p)
    obj["provenance"] = merged_provenance(obj, entries, p)
    return write_payload(p, obj)


def check_vae(info: GeneratorInfo, vae, vae_path) -> None:
    """ValueError unless the VAE model ``vae`` fits the latents the generator was trained on: the same latent
    side or the same decoder (module docstring)."""
    bad = latent_space_mismatch(info.config["vae"], vae)
    if bad:
        raise ValueError(f"the generator {info.path.name} was trained on the latents of VAE "
                         f"{info.vae_sha256[:12]} ({info.vae_file or 'unnamed'}), but {vae_path} has {bad}: "
                         "pass the matching --vae, or retrain the generator on this VAE's latents")
