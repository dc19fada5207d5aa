"""The shipped weights format: one ``torch.save`` file of plain tensors and dicts, read back only
with ``torch.load(weights_only=True)``.

    {"format": "topomesh.pretrained.weights", "format_version": 1,
     "dtype": "float16" | "float32",           # of the floating tensors as stored
     "state_dict": {name: tensor},             # MeshAutoencoder.state_dict() (encoder, latent, decoder)
     "state_sha256": hex,                      # of the names, dtypes, shapes and bytes (corruption check)
     "config": {...},                          # spec.check_config: network spec, data, remesher, metrics, resolutions
     "provenance": {...}}                      # free-form plain dict: training run, export, reference metrics

``load_autoencoder(path, device)`` rebuilds the network from the config (classes under
``topomesh.`` only), loads the state in float32 and returns ``(model, WeightsInfo)``; it also takes
a Lightning ``.ckpt`` of ``TopoVAE`` together with the plain config of its run (a checkpoint holds
no architecture: ``TopoVAE`` keeps its parts out of the hyper-parameters). Nothing downloads,
nothing imports Hydra, and a file that would need code unpickled is refused with ``WeightsError``.
"""

from __future__ import annotations

import hashlib
import io
import pickle
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import torch

from topomesh.models.autoencoder import MeshAutoencoder
from topomesh.pretrained.spec import SpecError, build_autoencoder, check_config, check_plain
from topomesh.utils.files import atomic_write
from topomesh.utils.resolution import is_power_of_two

FORMAT = "topomesh.pretrained.weights"
FORMAT_VERSION = 1
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "topovae.pt"
NET_PREFIX = "net."  # TopoVAE keeps the MeshAutoencoder as ``self.net``


class WeightsError(ValueError):
    """A weights or checkpoint file that cannot be used (missing, corrupt, unsafe, mismatched)."""


@dataclass(frozen=True)
class WeightsInfo:
    """What came with the weights.

    Attributes:
        path: the file read.  source: "weights" (this format) or "lightning" (a ``.ckpt``).
        dtype: dtype of the stored floating tensors.  config: ``spec.check_config`` dict.
        provenance: plain dict (training run, export, ``reference`` metrics).  num_params: parameter count.
    """

    path: Path
    source: str
    dtype: str
    config: dict
    provenance: dict = field(default_factory=dict)
    num_params: int = 0

    @property
    def resolutions(self) -> list[int]:
        return [int(r) for r in self.config["resolutions"]]

    @property
    def default_res(self) -> int:
        return int(self.config["default_res"])

    @property
    def data(self) -> dict:
        return dict(self.config["data"])

    @property
    def remesher(self) -> dict:
        return dict(self.config["remesher"])

    @property
    def metrics(self) -> dict:
        return dict(self.config["metrics"])

    def check_res(self, res) -> int:
        """``res`` (default: ``default_res``) if the weights are offered at it, else ValueError."""
        if res is None:
            return self.default_res
        if not is_power_of_two(res):
            raise ValueError(f"res must be a power of two, got {res!r}")
        if res not in self.resolutions:
            raise ValueError(f"res {res} is not supported by {self.path.name} (supported: {self.resolutions})")
        return int(res)


def state_digest(state: Mapping[str, torch.Tensor]) -> str:
    """sha256 of a state dict's names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def _stored_state(model: torch.nn.Module, fp16: bool) -> dict[str, torch.Tensor]:
    out = {}
    for name, t in model.state_dict().items():
        t = t.detach().cpu().clone()
        out[name] = t.half() if fp16 and t.is_floating_point() else t
    return out


def _payload(state: dict, config: dict, provenance: dict, dtype: str) -> dict:
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "dtype": dtype, "state_dict": state,
            "state_sha256": state_digest(state), "config": config, "provenance": provenance}


def write_payload(path, payload: dict) -> int:
    """``torch.save`` of ``payload`` to ``path``, atomically; returns the bytes written."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    data = buf.getvalue()
    atomic_write(Path(path), data)
    return len(data)


def save_weights(path, model: MeshAutoencoder, config: Mapping, provenance: Mapping | None = None, *,
                 fp16: bool = False) -> int:
    """Write ``model``'s weights with their config (checked by ``spec.check_config``) and provenance
    (a plain dict) to ``path`` atomically; float tensors as float16 with ``fp16``. Returns the bytes written."""
    try:
        config = check_config(config)
        provenance = dict(provenance or {})
        check_plain(provenance, "provenance")
    except SpecError as exc:
        raise WeightsError(f"cannot save {path}: {exc}") from exc
    return write_payload(Path(path), _payload(_stored_state(model, fp16), config, provenance,
                                       "float16" if fp16 else "float32"))


def torch_load_safe(path) -> object:
    """``torch.load(path, weights_only=True)`` onto the CPU, with every failure a one-line WeightsError."""
    p = Path(path)
    if not p.is_file():
        raise WeightsError(f"{p}: weights file not found")
    try:
        return torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        why = _unpickler_reason(str(exc))
        if "Unsupported global" in why:  # a class or function the file would have us import and call
            raise WeightsError(f"{p}: refused: it holds pickled objects other than tensors and plain containers "
                               f"(topomesh loads weights only with weights_only=True; {why})") from exc
        raise WeightsError(f"{p}: not a readable weights file (UnpicklingError: {why})") from exc
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError, KeyError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise WeightsError(f"{p}: not a readable weights file ({type(exc).__name__}: {first})") from exc


def _unpickler_reason(message: str) -> str:
    """The line of torch's weights-only unpickling message that says what failed (its first otherwise)."""
    lines = [ln.strip() for ln in message.splitlines() if ln.strip()]
    for i, ln in enumerate(lines):
        if "Unsupported global" in ln:
            return ln[ln.index("Unsupported global"):].split(" was not an allowed global")[0]
        if ln.endswith("WeightsUnpickler error:") and i + 1 < len(lines):
            return lines[i + 1]
    return lines[0] if lines else "unknown error"


def is_weights_file(path) -> bool:
    """Whether ``path`` is a file of this format (not a Lightning checkpoint or anything else)."""
    try:
        obj = torch_load_safe(path)
    except WeightsError:
        return False
    return isinstance(obj, dict) and obj.get("format") == FORMAT


def read_weights(path) -> dict:
    """The checked contents of a weights file (module docstring); WeightsError otherwise."""
    return _checked(torch_load_safe(path), Path(path))


def _checked(obj, p: Path) -> dict:
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        if isinstance(obj, dict) and "pytorch-lightning_version" in obj:
            raise WeightsError(f"{p}: a Lightning checkpoint, not a topomesh weights file (load it with its run's "
                               f"config, or convert it with topomesh-export-weights)")
        raise WeightsError(f"{p}: not a topomesh weights file (no format {FORMAT!r} marker)")
    check_payload(obj, p, "weights", FORMAT_VERSION)
    try:
        obj["config"] = check_config(obj.get("config"))
        check_plain(obj.get("provenance", {}), "provenance")
    except SpecError as exc:
        raise WeightsError(f"{p}: {exc}") from exc
    return obj


def check_payload(obj: dict, p: Path, what: str, version: int) -> None:
    """The checks that every topomesh weights payload shares: the format ``version`` (``what`` names the
    format in the message) and a non-empty state dict of tensors that matches its checksum."""
    if obj.get("format_version") != version:
        raise WeightsError(f"{p}: {what} format version {obj.get('format_version')!r}; this topomesh reads "
                           f"version {version}")
    state = obj.get("state_dict")
    if not isinstance(state, dict) or not state or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise WeightsError(f"{p}: the state_dict entry is missing or not a dict of tensors")
    if obj.get("state_sha256") != state_digest(state):
        raise WeightsError(f"{p}: the weights do not match their checksum (the file is corrupt)")


def checkpoint_state(ckpt: Mapping, path) -> dict[str, torch.Tensor]:
    """The ``MeshAutoencoder`` state of a loaded Lightning checkpoint of ``TopoVAE`` (``net.*`` keys,
    with ``torch.compile``'s ``_orig_mod.`` removed)."""
    sd = ckpt.get("state_dict") if isinstance(ckpt, Mapping) else None
    if not isinstance(sd, Mapping):
        raise WeightsError(f"{path}: not a Lightning checkpoint (no state_dict)")
    state = {k[len(NET_PREFIX):].replace("_orig_mod.", ""): v for k, v in sd.items() if k.startswith(NET_PREFIX)}
    if not state:
        raise WeightsError(f"{path}: the checkpoint's state_dict has no {NET_PREFIX}* entries (not a TopoVAE)")
    return state


def network_state(path) -> dict[str, torch.Tensor]:
    """The ``MeshAutoencoder`` state (float32) of a weights file or of a Lightning checkpoint of
    ``TopoVAE``, read with ``weights_only``: the starting point of a fine-tuning run."""
    p = Path(path)
    obj = torch_load_safe(p)
    if isinstance(obj, dict) and obj.get("format") == FORMAT:
        state = _checked(obj, p)["state_dict"]
    elif isinstance(obj, dict) and "pytorch-lightning_version" in obj:
        state = checkpoint_state(obj, p)
    else:
        raise WeightsError(f"{p}: neither a topomesh weights file nor a Lightning checkpoint")
    return {k: v.float() if v.is_floating_point() else v for k, v in state.items()}


def checkpoint_meta(ckpt: Mapping) -> dict:
    """Plain facts of a Lightning checkpoint: steps, epoch, Lightning version, module hyper-parameters."""
    meta = {"global_step": ckpt.get("global_step"), "epoch": ckpt.get("epoch"),
            "lightning_version": ckpt.get("pytorch-lightning_version")}
    hp = ckpt.get("hyper_parameters")
    try:
        check_plain(hp, "hyper_parameters")
        meta["hyper_parameters"] = hp
    except SpecError:
        pass
    return {k: v for k, v in meta.items() if v is not None}


def resolve_device(device) -> torch.device:
    """``device`` as a torch.device; ValueError for a CUDA device on a machine without one."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"unknown device {device!r}: use cpu, cuda or cuda:N") from exc
    if dev.type not in ("cpu", "cuda"):
        raise ValueError(f"device must be cpu or cuda[:N], got {device!r}")
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} requested but CUDA is not available")
    return dev


def network_from_state(state: Mapping, config: dict, path) -> MeshAutoencoder:
    """The network of ``config["network"]`` with ``state`` loaded (strict); WeightsError naming
    ``path`` when the config cannot be built or the tensors do not fit it."""
    try:
        model = build_autoencoder(config["network"])
    except SpecError as exc:
        raise WeightsError(f"{path}: {exc}") from exc
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()
        raise WeightsError(f"{path}: the weights do not fit the network of the config: "
                           f"{' '.join(s.strip() for s in first[:3])}") from exc
    return model


def load_autoencoder(path=None, device="cpu", *,
                     config: Mapping | Callable[[Path], Mapping] | None = None) -> tuple[MeshAutoencoder, WeightsInfo]:
    """The network of a weights file (default: the shipped ``DEFAULT_WEIGHTS``), in eval mode on
    ``device``, with its ``WeightsInfo``.

    Args:
        path: a file of this format, or a Lightning ``.ckpt`` of ``TopoVAE`` (then ``config`` is needed).
        device: where the model goes ("cpu", "cuda", "cuda:1"); tensors are read onto the CPU first.
        config: for a ``.ckpt``: the ``spec.check_config`` dict of its run, or a function of the
            checkpoint's path that returns it (called only for a checkpoint; the CLI reads the run's
            ``config.yaml``); ignored for weights files, which carry their own.
    Raises:
        WeightsError for a missing, corrupt, unsafe or mismatched file; ValueError for a bad device.
    """
    dev = resolve_device(device)
    p = Path(DEFAULT_WEIGHTS if path is None else path)
    obj = torch_load_safe(p)
    if isinstance(obj, dict) and obj.get("format") == FORMAT:
        obj = _checked(obj, p)
        config, provenance, dtype, source = obj["config"], dict(obj.get("provenance", {})), obj["dtype"], "weights"
        state = obj["state_dict"]
    elif isinstance(obj, dict) and "pytorch-lightning_version" in obj:
        if config is None:
            raise WeightsError(f"{p}: a Lightning checkpoint carries no architecture; pass the config of its run "
                               f"(topomesh-reconstruct reads <run>/config.yaml beside checkpoints/)")
        try:
            config = check_config(config(p) if callable(config) else config)
        except SpecError as exc:
            raise WeightsError(f"{p}: {exc}") from exc
        state = checkpoint_state(obj, p)
        dtypes = {str(t.dtype).removeprefix("torch.") for t in state.values() if t.is_floating_point()}
        dtype, provenance, source = ",".join(sorted(dtypes)), {"checkpoint": checkpoint_meta(obj)}, "lightning"
    else:
        raise WeightsError(f"{p}: neither a topomesh weights file nor a Lightning checkpoint")
    model = network_from_state(state, config, p).to(dev).eval()
    n = sum(t.numel() for t in model.parameters())
    return model, WeightsInfo(path=p, source=source, dtype=dtype, config=config, provenance=provenance, num_params=n)


def merged_provenance(obj: Mapping, changes: Mapping, path) -> dict:
    """A weights payload's provenance with ``changes`` merged in, checked to be plain (WeightsError
    naming ``path`` otherwise); shared by the VAE and generator files."""
    prov = {**obj.get("provenance", {}), **dict(changes)}
    try:
        check_plain(prov, "provenance")
    except SpecError as exc:
        raise WeightsError(f"cannot update {path}: {exc}") from exc
    return prov


def update_provenance(path, changes: Mapping) -> int:
    """Merge ``changes`` (a plain dict) into a weights file's provenance, keeping its tensors bit for
    bit; returns the bytes written (the lead adds GPU time, held-out metrics, ... this way)."""
    obj = read_weights(path)
    prov = merged_provenance(obj, changes, path)
    return write_payload(Path(path), _payload(obj["state_dict"], obj["config"], prov, obj["dtype"]))


def update_data_settings(path, changes: Mapping) -> int:
    """Merge ``changes`` into a weights file's ``config.data`` (how a mesh becomes the encoder's input,
    e.g. ``{"samples_res": 64}``), checked as a config, keeping its tensors bit for bit; returns the
    bytes written."""
    obj = read_weights(path)
    config = {**obj["config"], "data": {**obj["config"]["data"], **dict(changes)}}
    try:
        check_config(config)
    except SpecError as exc:
        raise WeightsError(f"cannot update {path}: {exc}") from exc
    return write_payload(Path(path), _payload(obj["state_dict"], config, obj.get("provenance", {}), obj["dtype"]))
