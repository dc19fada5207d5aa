"""What dataset preparation works on: an ``Item`` (one input mesh) and the ``PrepareSettings`` every
item of a prepared folder is made with (stored in its ``settings.json``).

The remesher settings are not listed here: they are the fields of
``topomesh.remesh.pipeline.Remesher``, read by introspection, so that a setting the Remesher gains
(a new keyword of the remesh) reaches the worker's remesh call, ``settings.json`` and the cache key
without a change here. ``distance`` and ``eps`` have fields of their own (the command line and the
cache folder names use them); every other setting goes in ``remesh_options``.
"""

from __future__ import annotations

import enum
import inspect
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import PurePath
from typing import Any

# Remesher fields that say how or where it runs, not what it makes: the resolution comes from the
# data module / --res, the device from --device or the Remesher, and neither enters the cache key.
NOT_OUTPUT = frozenset({"res", "device", "verbose"})


def remesher_class():
    from topomesh.remesh.pipeline import Remesher  # heavy (torch, warp): only when settings are built

    return Remesher


def output_fields() -> tuple[str, ...]:
    """Names of the Remesher's settings that change its output (all its constructor keywords but
    ``NOT_OUTPUT``), in declaration order."""
    return tuple(p for p in inspect.signature(remesher_class()).parameters if p not in NOT_OUTPUT)


def _plain(name: str, value: Any, default: Any) -> Any:
    """``value`` as JSON would store it, so that equal settings give equal identities (an int eps
    where the default is a float is a float; paths are strings; enums their values)."""
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, PurePath):
        value = str(value)
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    try:
        if json.loads(json.dumps(value)) != value:
            raise TypeError
    except (TypeError, ValueError) as exc:
        raise ValueError(f"remesher setting {name}={value!r} cannot be stored in settings.json (needs a plain "
                         f"JSON value: number, string, bool, null or a list of them)") from exc
    return value


@dataclass(frozen=True)
class Item:
    """One input of a preparation run: its id (file name in ``items/``) and mesh path."""

    id: str
    source: str


def samples_at(samples: int, res: int, samples_res: int | None = None) -> int:
    """Surface samples per item at grid ``res`` when ``samples`` is the count at ``samples_res``.

    The encoder builds its voxels from the samples, so a surface voxel that gets none is missing from
    the latent grid and its surface from the reconstruction. The number of surface voxels grows as
    res^2; scaling the samples by (res / samples_res)^2 above ``samples_res`` keeps the samples per
    voxel of that resolution. At or below it, and with ``samples_res`` None, ``samples`` unchanged.
    """
    if samples_res is None or res <= samples_res:
        return int(samples)
    return int(samples) * (int(res) // int(samples_res)) ** 2


@dataclass(frozen=True)
class PrepareSettings:
    """How every item of a prepared folder is made.

    Args:
        res: remesh resolution.
        distance: the remesher's envelope distance, ``"linf"`` or ``"l2"``.
        eps: envelope in voxels; None: the Remesher's default.
        samples: surface samples stored per item (encoder input / evaluation).
        device: where the remesh runs (not part of the identity: it does not change the outputs).
        seed: of the surface samples.
        remesh_options: every other Remesher setting by field name (e.g. ``{"crossing_iters": 2}``);
            absent ones take the Remesher's defaults. Stored as sorted (name, value) pairs.

    Bad settings (an unknown name, a value the Remesher refuses) raise ValueError here, before any
    worker starts.
    """

    res: int = 512
    distance: str = "linf"
    eps: float | None = None
    samples: int = 32768
    device: str = "cpu"
    seed: int = 0
    remesh_options: Mapping[str, Any] | tuple[tuple[str, Any], ...] = ()

    def __post_init__(self):
        opts = dict(self.remesh_options)
        for name in ("distance", "eps"):
            if name in opts:
                raise ValueError(f"remesh_options: {name} has a setting of its own (PrepareSettings.{name}, "
                                 f"topomesh-prepare --{name})")
        # a tuple of pairs keeps the frozen settings hashable and picklable (to process-pool / Ray workers)
        object.__setattr__(self, "remesh_options", tuple(sorted(opts.items())))
        self.make_remesher()  # validates every setting now, not once per item in the workers

    @classmethod
    def from_remesher(cls, remesher, *, res: int, samples: int = 32768, seed: int = 0) -> PrepareSettings:
        """Settings that remesh like ``remesher`` (a ``Remesher``; None: the default one) at ``res``
        (the remesher's own ``res`` is not used), on the remesher's device."""
        remesher = remesher_class()() if remesher is None else remesher
        missing = [f for f in (*output_fields(), "device") if not hasattr(remesher, f)]
        if missing:
            raise ValueError(f"the remesher ({type(remesher).__name__}) lacks the settings {missing} of "
                             f"topomesh.remesh.pipeline.Remesher")
        kw = {f: getattr(remesher, f) for f in output_fields()}
        return cls(res=res, distance=kw.pop("distance"), eps=kw.pop("eps"), samples=samples,
                   device=str(remesher.device), seed=seed, remesh_options=kw)

    @classmethod
    def from_identity(cls, stored: Mapping, device: str = "cpu") -> PrepareSettings:
        """The settings of a ``settings.json`` (``identity()``), of this version or an older one: before
        the remesher settings were stored in full, the distance was a ``remesher`` key and ``eps: null``
        meant the default. A remesher setting the folder does not record (added to the Remesher since)
        takes its default: new settings default to the old behaviour."""
        d = dict(stored)
        if "remesh" in d:
            remesh = dict(d["remesh"])
        elif "remesher" in d:  # format of the first release
            remesh = {"distance": d["remesher"], "eps": d.get("eps")}
        else:
            raise ValueError(f"not the settings of a prepared folder (no 'remesh' entry): {d}")
        missing = [k for k in ("res", "samples", "seed") if k not in d]
        if missing:
            raise ValueError(f"prepared-folder settings lack {missing}: {d}")
        unknown = sorted(set(remesh) - set(output_fields()))
        if unknown:
            raise ValueError(f"prepared with remesher settings {unknown} that this version's Remesher does not "
                             f"have (it has {list(output_fields())}): prepare the folder again")
        distance, eps = remesh.pop("distance", cls.distance), remesh.pop("eps", None)
        return cls(res=d["res"], distance=distance, eps=eps, samples=d["samples"], device=device, seed=d["seed"],
                   remesh_options=remesh)

    def make_remesher(self):
        """The ``Remesher`` that makes every item (at ``res``, on ``device``)."""
        kw = dict(self.remesh_options, distance=self.distance)
        if self.eps is not None:
            kw["eps"] = self.eps
        unknown = sorted(set(kw) - set(output_fields()))
        if unknown:
            raise ValueError(f"unknown remesher settings {unknown}; the Remesher's are {list(output_fields())}")
        return remesher_class()(res=self.res, device=self.device, **kw)

    def remesh_kwargs(self) -> dict[str, Any]:
        """Every output setting of the remesh (all of ``output_fields()``), defaults filled in, as JSON
        values: explicit defaults and omitted ones give the same dict."""
        r = self.make_remesher()
        defaults = {n: p.default for n, p in inspect.signature(type(r)).parameters.items()}
        return {f: _plain(f, getattr(r, f), defaults.get(f)) for f in output_fields()}

    def identity(self) -> dict:
        """The settings that change the outputs (not where they are computed): ``settings.json`` and
        the cache key."""
        return {"res": self.res, "samples": self.samples, "seed": self.seed, "remesh": self.remesh_kwargs()}
