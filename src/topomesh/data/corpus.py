"""The training corpus: the pybullet wheel's random objects and a weighted mixture of sources with
deterministic train / val / test splits.

``PyBulletSource``   the 1,000 random objects inside the ``pybullet`` wheel
                     (``pybullet_data/random_urdfs/NNN/NNN.obj``; zlib licence, as pybullet), or the same
                     layout under ``root`` (a copy on a machine without the wheel).
``CorpusSource``     several named sources, each prepared on its own (its own cache), joined into one
                     prepared folder whose manifest records say where each item came from (``corpus``),
                     its class label (``label``) and its split (``split``).

Splits are fixed by a hash of the item id, so adding items or sources never moves an item between
splits. A source given ``split: test`` (the shared real meshes: "Topo-Bench-mini") is held out whole;
no item of it ever enters training. ``weight`` oversamples a source's training items: each is listed
``floor(weight)`` times per epoch, plus once more for a hash-chosen ``weight - floor(weight)`` of them
(0 leaves a source out of training but keeps its val / test items).

    CorpusSource({"cad": {"source": ProceduralSource(2000), "weight": 1.0},
                  "pybullet": {"source": PyBulletSource(), "weight": 1.0},
                  "shared": {"source": MeshFolderSource("../shared/meshes"), "split": "test"}})
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from topomesh.data import manifest as mf
from topomesh.data.prepare_types import PrepareSettings
from topomesh.data.procedural import family_of
from topomesh.data.sources import DataSource, DataSourceError, ProceduralSource, prepare_cached
from topomesh.utils.files import atomic_write

SPLITS = ("train", "val", "test")


def unit_hash(text: str) -> float:
    """A number in [0, 1) fixed by ``text`` (the same on every machine and Python run)."""
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little") / 2.0**64


def hash_split(item_id: str, val_fraction: float, test_fraction: float) -> str:
    """"test" for a ``test_fraction`` of ids, "val" for a ``val_fraction``, else "train"."""
    u = unit_hash(f"split:{item_id}")
    return "test" if u < test_fraction else "val" if u < test_fraction + val_fraction else "train"


def pybullet_objects_dir() -> Path:
    """The ``random_urdfs`` folder of the installed pybullet wheel."""
    try:
        import pybullet_data
    except ImportError as exc:
        raise DataSourceError("data.source=pybullet needs the pybullet wheel: pip install 'topomesh[pybullet]' "
                              "(or set data.source.root to a copy of pybullet_data/random_urdfs)") from exc
    return Path(pybullet_data.getDataPath()) / "random_urdfs"


class PyBulletSource(DataSource):
    """The random objects of the pybullet wheel (closed, faceted, rock-like solids of a few hundred
    faces), prepared into the cache.

    Args:
        root: a folder in the ``random_urdfs`` layout (``NNN/NNN.obj``); None: the installed wheel's.
        limit: the first ``limit`` objects by number (None: all 1,000).
    """

    def __init__(self, root: str | None = None, limit: int | None = None):
        self.root = pybullet_objects_dir() if root is None else Path(root).expanduser()
        if not self.root.is_dir():
            raise DataSourceError(f"data.source.root: pybullet objects folder not found: {self.root}")
        files = sorted(p.relative_to(self.root).as_posix() for p in self.root.glob("*/*.obj"))
        if not files:
            raise DataSourceError(f"{self.root} holds no NNN/NNN.obj object (the pybullet_data/random_urdfs layout)")
        if limit is not None:
            if limit < 1:
                raise DataSourceError(f"data.source.limit must be >= 1 or null, got {limit}")
            files = files[:limit]
        self.files = files

    def prepared_root(self, settings, cache_dir, *, workers=0, progress=True, select=None) -> Path:
        return prepare_cached(self.root, settings, cache_dir, f"pybullet-n{len(self.files)}", workers=workers,
                              progress=progress, include=self.files, select=select)

    def describe(self) -> str:
        return f"pybullet random objects ({len(self.files)})"


def label_of(name: str, source: DataSource, item_id: str) -> str:
    """An item's class label: the family for procedural CAD parts, else the corpus entry's name."""
    if isinstance(source, ProceduralSource):
        return family_of(item_id)
    return name


class CorpusSource(DataSource):
    """A weighted mixture of sources with hash splits (module docstring).

    Args:
        sources: name -> {source: a DataSource, weight: float >= 0 (default 1), split: null | "test"
            (hold the whole source out) | "train" (train on all of it)}.
        val_fraction, test_fraction: of each source's items (by hash of the corpus id).
        test_split: the split that the data module's test loader serves: "test" (the held-out items),
            or "train" / "val" to score a model on those (the train / held-out gap). Such a corpus is for
            evaluation only: its records say so (``eval_only``), it lists only that split's items (as
            "test"), and the held-out items (the shared meshes among them) are left out altogether.
        prepare_splits: None (every split), or the splits (as served: "train", "val", "test") whose
            items are remeshed and listed; the others are neither. Without "train" the corpus is for
            evaluation only (``eval_only`` records): ``eval.py`` passes ["test"], so scoring the held-out
            items never remeshes the training set.
    """

    def __init__(self, sources: Mapping, val_fraction: float = 0.02, test_fraction: float = 0.05,
                 test_split: str = "test", prepare_splits: Sequence[str] | None = None):
        if not sources:
            raise DataSourceError("data.source.sources: a corpus needs at least one source")
        if not (0 <= val_fraction < 1 and 0 <= test_fraction < 1 and val_fraction + test_fraction < 1):
            raise DataSourceError(f"data.source: val_fraction {val_fraction} and test_fraction {test_fraction} "
                                  "must be in [0, 1) with a sum below 1")
        self.entries: dict[str, dict] = {}
        for name, spec in sources.items():
            if not isinstance(name, str) or not name or "/" in name:
                raise DataSourceError(f"data.source.sources: bad source name {name!r} (a non-empty word)")
            if spec is None:  # nulled in a config override: left out
                continue
            src = spec.get("source") if hasattr(spec, "get") else None
            if not isinstance(src, DataSource):
                raise DataSourceError(f"data.source.sources.{name}.source must be a DataSource, got "
                                      f"{type(src).__name__}")
            weight = float(spec.get("weight", 1.0))
            split = spec.get("split")
            if weight < 0 or not math.isfinite(weight):
                raise DataSourceError(f"data.source.sources.{name}.weight must be a finite number >= 0, got {weight}")
            if split not in (None, "train", "test"):
                raise DataSourceError(f"data.source.sources.{name}.split must be null, 'train' or 'test', "
                                      f"got {split!r}")
            self.entries[name] = {"source": src, "weight": weight, "split": split}
        if not self.entries:
            raise DataSourceError("data.source.sources: every source was left out")
        if test_split not in SPLITS:
            raise DataSourceError(f"data.source.test_split must be one of {SPLITS}, got {test_split!r}")
        self.test_split = test_split
        if prepare_splits is not None:
            prepare_splits = [prepare_splits] if isinstance(prepare_splits, str) else list(prepare_splits)
            bad = [s for s in prepare_splits if s not in SPLITS]
            if bad or not prepare_splits:
                raise DataSourceError(f"data.source.prepare_splits must be null or a non-empty list of {SPLITS}, "
                                      f"got {prepare_splits!r}")
            if "train" not in prepare_splits and "test" not in prepare_splits:
                raise DataSourceError(f"data.source.prepare_splits={prepare_splits!r}: without 'train' the corpus "
                                      "is for evaluation and serves its 'test' items, so list 'test'")
            prepare_splits = sorted(set(prepare_splits), key=SPLITS.index)
        self.prepare_splits = prepare_splits
        self.val_fraction, self.test_fraction = float(val_fraction), float(test_fraction)

    def split_of(self, name: str, item_id: str) -> str:
        fixed = self.entries[name]["split"]
        split = fixed if fixed is not None else hash_split(item_id, self.val_fraction, self.test_fraction)
        if self.test_split == "test":
            return split
        return "test" if split == self.test_split else None  # evaluation only: that split alone

    def wanted(self, name: str, item_id: str) -> bool:
        """Whether source ``name``'s item ``item_id`` (its own id) is prepared and listed."""
        split = self.split_of(name, f"{name}/{item_id}")
        return split is not None and (self.prepare_splits is None or split in self.prepare_splits)

    @property
    def eval_only(self) -> bool:
        """Nothing may train on this corpus: it serves another split as "test", or leaves "train" out."""
        return self.test_split != "test" or (self.prepare_splits is not None and "train" not in self.prepare_splits)

    def copies(self, name: str, item_id: str) -> int:
        """How many times a training item of source ``name`` is listed per epoch (its weight)."""
        w = self.entries[name]["weight"]
        return int(w) + (unit_hash(f"weight:{item_id}") < w - int(w))

    def prepared_root(self, settings: PrepareSettings, cache_dir, *, workers=0, progress=True, select=None) -> Path:
        """Prepare every source, then write ``cache_dir/prepared/corpus-<key>/manifest.jsonl`` whose
        records point into the sources' folders (relative paths, so the cache can move as a whole)."""
        if select is not None:
            raise DataSourceError("a corpus picks its items by split (data.source.prepare_splits), not by an id filter")
        cache_dir = Path(cache_dir)
        prepared = []
        for name, e in self.entries.items():
            root = Path(e["source"].prepared_root(settings, cache_dir, workers=workers, progress=progress,
                                                  select=functools.partial(self.wanted, name)))
            prepared.append((name, root, [r for r in mf.read_manifest(root) if self.wanted(name, str(r["id"]))]))
        key = hashlib.sha256(json.dumps([[n, r.name, len(recs)] for n, r, recs in prepared], sort_keys=True).encode()
                             + json.dumps([self.val_fraction, self.test_fraction, self.test_split,
                                           {n: [e["weight"], e["split"]] for n, e in self.entries.items()}]
                                          + ([self.prepare_splits] if self.prepare_splits is not None else []),
                                          sort_keys=True).encode()).hexdigest()[:16]
        out = cache_dir / "prepared" / "corpus" / f"r{settings.res}-{key}"
        out_records = []
        for name, root, records in prepared:
            src = self.entries[name]["source"]
            for r in records:
                cid = f"{name}/{r['id']}"
                rec = dict(r, id=cid, corpus=name, label=label_of(name, src, str(r["id"])),
                           split=self.split_of(name, cid), copies=self.copies(name, cid))
                if self.eval_only:
                    rec["eval_only"] = True
                for k in ("dmc", "samples"):
                    rec[k] = os.path.relpath(root / r[k], out)
                out_records.append(rec)
        if not out_records:
            raise DataSourceError(f"{self.describe()}: no source gave a usable item")
        atomic_write(out / mf.SETTINGS, json.dumps(settings.identity(), indent=2, sort_keys=True).encode())
        atomic_write(out / mf.MANIFEST, "".join(json.dumps(r, sort_keys=True) + "\n" for r in out_records).encode())
        return out

    def describe(self) -> str:
        return "corpus (" + ", ".join(f"{n}: {e['source'].describe()}" for n, e in self.entries.items()) + ")"


def split_by_field(records: list[dict]) -> dict[str, list[dict]]:
    """The splits of a corpus manifest: by each record's ``split``, training items repeated by ``copies``.
    An evaluation-only corpus (``CorpusSource.eval_only``) serves its "test" items as every split:
    nothing trains on it, and the loaders of a Lightning test run need some item in each."""
    parts: dict[str, list[dict]] = {s: [] for s in SPLITS}
    for r in records:
        split = r.get("split")
        if split not in parts:
            raise DataSourceError(f"manifest record {r.get('id')!r} has no valid split ({split!r})")
        parts[split].extend([r] * (int(r.get("copies", 1)) if split == "train" else 1))
    if records and all(r.get("eval_only") for r in records):
        parts = {s: parts["test"] for s in SPLITS}
    return parts
