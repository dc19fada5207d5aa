"""Where a training set comes from: each source turns ``PrepareSettings`` (resolution, remesher
settings) into a prepared folder (``topomesh.data.manifest`` layout) that the data module reads.

``ProceduralSource``   CAD-like shapes generated in code (``procedural``), then prepared.
``MeshFolderSource``   any folder of meshes, prepared into a cache keyed by its files' SHA-256,
                       the resolution and the remesher settings.
``PreparedSource``     an existing prepared folder (``topomesh-prepare`` output), used as is.
``Thingi10KSource``    a LOCAL copy of Thingi10K through the ``thingi10k`` package (never downloads).

Preparation goes through ``prepare.prepare_dataset``, so caches are written atomically, verified by
checksum and resumed after a kill; a second run with the same inputs and settings does no remeshing.
"""

from __future__ import annotations

import hashlib
import json
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from topomesh.data import manifest as mf
from topomesh.data.prepare import PrepareSettings, mesh_files, prepare_dataset
from topomesh.data.procedural import DEFAULT_ROTATION
from topomesh.remesh.io import MESH_SUFFIXES
from topomesh.utils.files import sha256_file


class DataSourceError(ValueError):
    """A data source that cannot be used (missing folder, empty data set, absent local copy)."""


def folder_digest(folder: Path, include: Sequence[str] | None = None) -> str:
    """SHA-256 over the sorted relative paths and contents of every mesh file under ``folder`` (those
    matching ``include``)."""
    h = hashlib.sha256()
    files = mesh_files(folder, include)
    for p in files:
        h.update(str(p.relative_to(folder)).encode())
        h.update(sha256_file(p).encode())
    if not files:
        what = f"matching {list(include)}" if include is not None else f"({', '.join(MESH_SUFFIXES)})"
        raise DataSourceError(f"{folder} holds no mesh file {what}")
    return h.hexdigest()


def settings_digest(settings: PrepareSettings) -> str:
    """SHA-256 of everything that changes the prepared outputs (``PrepareSettings.identity``: every
    remesher setting included)."""
    return hashlib.sha256(json.dumps(settings.identity(), sort_keys=True).encode()).hexdigest()


def prepare_cached(folder: Path, settings: PrepareSettings, cache_dir: Path, name: str, *, workers: int = 0,
                   progress: bool = True, include: Sequence[str] | None = None,
                   select: Callable[[str], bool] | None = None) -> Path:
    """Prepare the meshes of ``folder`` (those matching the glob patterns ``include``; of them, the item
    ids that ``select`` accepts) into ``cache_dir/prepared/<name>-r<res>-<distance>-<key>`` (key: the
    selected files' content digest and the settings' identity, not ``select``: a later call with
    another ``select`` adds to the same folder) and return that folder."""
    key = hashlib.sha256((folder_digest(folder, include) + settings_digest(settings)).encode()).hexdigest()[:16]
    out = Path(cache_dir) / "prepared" / f"{name}-r{settings.res}-{settings.distance}-{key}"
    report = prepare_dataset(folder, out, settings, workers=workers, progress=progress, include=include,
                             select=select)
    if report.total and report.failed == report.total - report.skipped and not mf.read_manifest(out):
        failures = mf.current_failures(out, set())
        first = next(iter(failures.values()), {})
        raise DataSourceError(f"every mesh of {folder} failed to prepare (first: {first.get('source')}: "
                              f"{first.get('reason')}); see {out / mf.FAILURES}")
    return out


class DataSource(ABC):
    """Turns the data module's resolution and remesher settings into a prepared folder."""

    @abstractmethod
    def prepared_root(self, settings: PrepareSettings, cache_dir: Path, *, workers: int = 0,
                      progress: bool = True, select: Callable[[str], bool] | None = None) -> Path:
        """The prepared folder for ``settings`` (prepared now if needed). ``select``: prepare only the
        items whose id it accepts (None: all); the folder may still list others prepared earlier."""

    def describe(self) -> str:
        return type(self).__name__


class ProceduralSource(DataSource):
    """``num_shapes`` CAD-like shapes of ``seed`` (see ``procedural.cad_shape``).

    Args:
        num_shapes: how many shapes (None: 16).  seed: their seed.  kinds: shape kinds to cycle through
            (default: all of ``procedural.KINDS``).
        flat: [lo, hi]: the same parts squashed to an aspect ratio in that range (``procedural.flatten``).
        rotation: the largest random rotation about each axis, in degrees (0: the parts as built, their
            flat faces on the axis planes).  quarter_turns: turn each part by random multiples of 90
            degrees first (``procedural.cad_shape``).
    """

    DEFAULT_SHAPES = 16

    def __init__(self, num_shapes: int | None = DEFAULT_SHAPES, seed: int = 0, kinds: Sequence[str] | None = None,
                 flat: Sequence[float] | None = None, rotation: float = DEFAULT_ROTATION, quarter_turns: bool = False):
        from topomesh.data.procedural import check_flat, check_kinds, check_rotation

        num_shapes = self.DEFAULT_SHAPES if num_shapes is None else num_shapes
        if num_shapes < 1:
            raise DataSourceError(f"data.source.num_shapes must be >= 1, got {num_shapes}")
        try:
            self.flat, self.rotation = check_flat(flat), check_rotation(rotation)
        except ValueError as exc:
            raise DataSourceError(f"data.source: {exc}") from None
        self.quarter_turns = bool(quarter_turns)
        self.num_shapes, self.seed, self.kinds = int(num_shapes), int(seed), check_kinds(kinds)

    def mesh_folder(self, cache_dir: Path) -> Path:
        """The shapes as OBJ files under ``cache_dir/procedural`` (written once; they are deterministic)."""
        from topomesh.data.procedural import write_cad_shapes

        kinds = hashlib.sha256(json.dumps(self.kinds).encode()).hexdigest()[:8]
        folder = Path(cache_dir) / "procedural" / f"seed{self.seed}-n{self.num_shapes}-{kinds}{self._variant}"
        write_cad_shapes(folder, self.num_shapes, self.seed, self.kinds, self.flat, self.rotation,
                         self.quarter_turns)
        return folder

    @property
    def _variant(self) -> str:
        """The folder names' mark of a non-default ``flat``, ``rotation`` or ``quarter_turns``."""
        flat = "" if self.flat is None else f"-flat{self.flat[0]:g}-{self.flat[1]:g}"
        rot = "" if self.rotation == DEFAULT_ROTATION else f"-rot{self.rotation:g}"
        return flat + rot + ("-qt" if self.quarter_turns else "")

    def prepared_root(self, settings, cache_dir, *, workers=0, progress=True, select=None) -> Path:
        return prepare_cached(self.mesh_folder(cache_dir), settings, cache_dir,
                              f"procedural-s{self.seed}-n{self.num_shapes}{self._variant}", workers=workers,
                              progress=progress, select=select)

    def describe(self) -> str:
        flat = "" if self.flat is None else f", flattened to aspect {self.flat[0]:g}-{self.flat[1]:g}"
        rot = "" if self.rotation == DEFAULT_ROTATION else f", rotated up to {self.rotation:g} degrees"
        rot += ", quarter-turned" if self.quarter_turns else ""
        return f"procedural ({self.num_shapes} shapes, seed {self.seed}{flat}{rot})"


class MeshFolderSource(DataSource):
    """Every mesh file under ``root`` (recursively), or those whose relative path matches one of the
    glob patterns ``include``, remeshed once per resolution and remesher settings into the cache."""

    def __init__(self, root: str, include: Sequence[str] | None = None):
        self.root = Path(root).expanduser()
        if not self.root.is_dir():
            raise DataSourceError(f"data.source.root: mesh folder not found: {self.root}")
        if isinstance(include, str):
            include = [include]
        self.include = None if include is None else [str(g) for g in include]

    def prepared_root(self, settings, cache_dir, *, workers=0, progress=True, select=None) -> Path:
        return prepare_cached(self.root, settings, cache_dir, f"folder-{self.root.name}", workers=workers,
                              progress=progress, include=self.include, select=select)

    def describe(self) -> str:
        return f"mesh folder {self.root}" + (f" ({', '.join(self.include)})" if self.include else "")


class PreparedSource(DataSource):
    """An existing prepared folder. Its ``settings.json`` must match the requested resolution and
    every remesher setting (a prepared folder holds one resolution); the number of samples stored
    per item and their seed may differ."""

    def __init__(self, root: str):
        self.root = Path(root).expanduser()
        if not self.root.is_dir():
            raise DataSourceError(f"data.source.root: prepared folder not found: {self.root}")
        if not (self.root / mf.MANIFEST).is_file():
            raise DataSourceError(f"data.source.root: {self.root} has no {mf.MANIFEST}; prepare it first with "
                                  f"topomesh-prepare, or use data=mesh_folder for a folder of meshes")

    def prepared_root(self, settings, cache_dir, *, workers=0, progress=True, select=None) -> Path:
        path = self.root / mf.SETTINGS
        if path.is_file():
            try:
                have = PrepareSettings.from_identity(json.loads(path.read_text())).identity()
            except ValueError as exc:
                raise DataSourceError(f"{path}: {exc}") from exc
            want = settings.identity()
            pairs = [("res", have["res"], want["res"])]
            pairs += [(f"remesher.{k}", have["remesh"].get(k), v) for k, v in want["remesh"].items()]
            for key, old, new in pairs:
                if old != new:
                    raise DataSourceError(f"{self.root} was prepared with {key}={old!r} but the run asks for "
                                          f"{key}={new!r}: set data.res / remesher to match, or prepare again")
        return self.root

    def describe(self) -> str:
        return f"prepared folder {self.root}"


_RANGE_FILTERS = ("num_vertices", "num_facets", "num_components", "num_boundary_edges", "euler")


def _plain(value):
    if hasattr(value, "items"):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)) or (hasattr(value, "__iter__") and not isinstance(value, (str, bytes))):
        return [_plain(v) for v in value]
    return value


def thingi10k_filters(filters: Mapping | None) -> dict:
    """Plain keyword filters for ``thingi10k.dataset``; [lo, hi] ranges (YAML lists) become tuples."""
    out = _plain(dict(filters or {}))
    for k in _RANGE_FILTERS:
        if isinstance(out.get(k), list):
            if len(out[k]) != 2:
                raise DataSourceError(f"data.source.filters.{k} must be a number or a [min, max] pair, got {out[k]}")
            out[k] = tuple(out[k])
    return out


class Thingi10KSource(DataSource):
    """Thingi10K from a local copy made beforehand with the ``thingi10k`` package.

    Args:
        cache_dir: the ``cache_dir`` the copy was made with (``thingi10k.init(cache_dir=...)``);
            None: the Hugging Face datasets cache.
        variant: "npz" (default), "raw" or "tetwild".
        limit: use the first ``limit`` models (by file id) that pass the filters.
        filters: keyword filters of ``thingi10k.dataset`` (e.g. ``{closed: true, num_vertices: [null, 5000]}``).

    The hub is switched to offline mode before the package is used, so a missing copy is an error,
    never a download.
    """

    def __init__(self, cache_dir: str | None = None, variant: str = "npz", limit: int | None = 64,
                 filters: Mapping | None = None):
        try:
            import thingi10k  # noqa: F401
        except ImportError as exc:
            raise DataSourceError("data=thingi10k needs the thingi10k package: pip install thingi10k "
                                  "(and a local copy of the data set; topomesh never downloads it)") from exc
        from thingi10k._builder import DatasetConfig

        if variant not in DatasetConfig.ARCHIVES:
            raise DataSourceError(f"data.source.variant must be one of {sorted(DatasetConfig.ARCHIVES)}, "
                                  f"got {variant!r}")
        self.variant, self.limit, self.filters = variant, limit, thingi10k_filters(filters)
        self.cache_dir = None if cache_dir is None else str(Path(cache_dir).expanduser())
        self.extract_dir = self._extract_dir()
        subdir = DatasetConfig.ARCHIVES[variant][1]
        if not (self.extract_dir / ".complete").is_file() or not (self.extract_dir / subdir).is_dir():
            raise DataSourceError(
                f"no local Thingi10K copy ({variant}) at {self.extract_dir}; topomesh does not download data. "
                f"Make one once with: python -c \"import thingi10k; thingi10k.init(variant='{variant}'"
                + (f", cache_dir='{self.cache_dir}'" if self.cache_dir else "")
                + ")\" and set data.source.cache_dir to that cache_dir")

    def _extract_dir(self) -> Path:
        import datasets

        base = Path(self.cache_dir) if self.cache_dir else Path(datasets.config.HF_DATASETS_CACHE)
        return base / f"thingi10k_{self.variant}_extracted"

    def mesh_folder(self, cache_dir: Path) -> Path:
        os.environ["HF_HUB_OFFLINE"] = "1"  # never download, whatever the environment says
        os.environ["HF_DATASETS_OFFLINE"] = "1"
        import thingi10k

        from topomesh.data.procedural import write_obj

        thingi10k.init(variant=self.variant, cache_dir=self.cache_dir)
        entries = sorted(thingi10k.dataset(**self.filters), key=lambda e: int(e["file_id"]))
        if self.limit is not None:
            entries = entries[: self.limit]
        if not entries:
            raise DataSourceError(f"no Thingi10K model passes the filters {self.filters}")
        key = hashlib.sha256(json.dumps([self.variant, self.limit, self.filters], sort_keys=True,
                                        default=str).encode()).hexdigest()[:12]
        folder = Path(cache_dir) / "thingi10k" / f"{self.variant}-{key}"
        for e in entries:
            p = folder / f"{int(e['file_id'])}.obj"
            if not p.exists():
                v, f = thingi10k.load_file(e["file_path"])
                write_obj(p, v, f)
        return folder

    def prepared_root(self, settings, cache_dir, *, workers=0, progress=True, select=None) -> Path:
        return prepare_cached(self.mesh_folder(cache_dir), settings, cache_dir, f"thingi10k-{self.variant}",
                              workers=workers, progress=progress, select=select)

    def describe(self) -> str:
        return f"Thingi10K ({self.variant}, local copy {self.extract_dir})"
