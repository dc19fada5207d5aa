"""Dataset preparation: remesh a collection of meshes into a resumable prepared folder.

``prepare_dataset(src, out, settings, workers, backend)`` walks ``src`` (a folder, or a listing file:
``.txt`` one path per line, ``.csv`` with a ``path`` column and optional ``id``/``uid``/``file_id``,
``.json`` a list of paths or of {id, path}, or an {id: path} object as Objaverse's
``object-paths.json``), remeshes each mesh with Topo-Remesh, writes its ``.dmc`` record and surface
samples, and appends one manifest line per item (layout and guarantees in ``manifest``).

Failures (unreadable or broken files, remesh errors, a worker that died) go to the failures log with
their reason and never stop the run. A rerun skips the items whose outputs verify by checksum,
redoes the others, and retries the failed ones only with ``retry_failed``.
"""

from __future__ import annotations

import csv
import fnmatch
import json
import re
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from topomesh.data import manifest as mf
from topomesh.data.backends import run_items
from topomesh.data.prepare_types import Item, PrepareSettings
from topomesh.data.worker import prepare_item
from topomesh.remesh.io import MESH_SUFFIXES
from topomesh.utils.files import atomic_write, folder_lock

__all__ = ["Item", "PrepareReport", "PrepareSettings", "discover", "load_state", "mesh_files", "prepare_dataset",
           "prepare_item"]


def _safe_id(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "item"


def mesh_files(folder: Path, include: Sequence[str] | None = None) -> list[Path]:
    """Sorted mesh files under ``folder`` (recursively); with ``include``, only those whose path relative
    to ``folder`` matches one of the glob patterns (e.g. ``["fandisk.obj", "cad/*.stl"]``)."""
    files = [p for p in sorted(folder.rglob("*")) if p.is_file() and p.suffix.lower() in MESH_SUFFIXES]
    if include is not None:
        files = [p for p in files if any(fnmatch.fnmatch(p.relative_to(folder).as_posix(), g) for g in include)]
    return files


def discover(src, include: Sequence[str] | None = None) -> list[Item]:
    """Items of a folder (recursively, every file trimesh can read, or those matching ``include``) or a
    listing file, by id."""
    src = Path(src)
    if not src.exists():
        raise FileNotFoundError(f"{src}: no such folder or listing file")
    items: list[Item] = []
    if src.is_dir():
        for p in mesh_files(src, include):
            rel = p.relative_to(src).with_suffix("")
            items.append(Item(_safe_id("__".join(rel.parts)), str(p)))
    elif include is not None:
        raise ValueError(f"{src}: include patterns select files of a folder, not of a listing file")
    else:
        items = [Item(_safe_id(i), str(_resolve(src, p))) for i, p in _read_listing(src)]
    seen: dict[str, str] = {}
    for it in items:
        if it.id in seen:
            raise ValueError(f"{src}: two inputs map to the item id {it.id!r}: {seen[it.id]} and {it.source}")
        seen[it.id] = it.source
    return sorted(items, key=lambda it: it.id)


def _resolve(listing: Path, p: str) -> Path:
    q = Path(p).expanduser()
    return q if q.is_absolute() else listing.parent / q


def _read_listing(path: Path) -> Iterable[tuple[str, str]]:
    suffix = path.suffix.lower()
    if suffix == ".txt":
        for line in path.read_text().splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                yield Path(line).stem, line
    elif suffix == ".csv":
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            if not reader.fieldnames or "path" not in reader.fieldnames:
                raise ValueError(f"{path}: a CSV listing needs a 'path' column, got {reader.fieldnames}")
            key = next((k for k in ("id", "uid", "file_id") if k in reader.fieldnames), None)
            for row in reader:
                yield (row[key] if key else Path(row["path"]).stem), row["path"]
    elif suffix == ".json":
        data = json.loads(path.read_text())
        if isinstance(data, dict):
            yield from ((str(k), str(v)) for k, v in data.items())
        elif isinstance(data, list):
            for entry in data:
                if isinstance(entry, str):
                    yield Path(entry).stem, entry
                elif isinstance(entry, dict) and "path" in entry:
                    yield str(entry.get("id", Path(entry["path"]).stem)), str(entry["path"])
                else:
                    raise ValueError(f"{path}: listing entries must be paths or {{id, path}} objects, got {entry!r}")
        else:
            raise ValueError(f"{path}: a JSON listing must be a list or an object")
    else:
        raise ValueError(f"{path}: unknown listing type {suffix!r} (use a folder, .txt, .csv or .json)")


@dataclass
class PrepareReport:
    """What a run did."""

    total: int
    skipped: int
    done: int
    failed: int
    dropped: int  # manifest entries that failed verification and were redone
    seconds: float


def load_state(out: Path, settings: PrepareSettings) -> tuple[dict[str, dict], list[str]]:
    """Check the folder's settings (write them on first use) and return its verified entries,
    with the manifest compacted to exactly those (one line per item)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / mf.SETTINGS
    if path.exists():
        try:  # a settings.json of an older version is read in today's terms
            old = PrepareSettings.from_identity(json.loads(path.read_text())).identity()
        except (ValueError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path}: unreadable settings of a prepared folder ({exc}): use another output "
                             f"folder") from exc
        if old != settings.identity():
            raise ValueError(f"{out} was prepared with settings {old}, not {settings.identity()}: "
                             f"use another output folder")
    else:
        atomic_write(path, json.dumps(settings.identity(), indent=2, sort_keys=True).encode())
    for stale in out.rglob(".*.tmp-*"):  # partial files of a killed run
        stale.unlink(missing_ok=True)
    good, dropped = mf.verified_entries(out)
    mf.rewrite_manifest(out, good)
    return good, dropped


def prepare_dataset(src, out, settings: PrepareSettings, *, workers: int = 1, backend: str = "local",
                    retry_failed: bool = False, limit: int | None = None, progress: bool = True,
                    include: Sequence[str] | None = None,
                    select: Callable[[str], bool] | None = None) -> PrepareReport:
    """Prepare every item of ``src`` (those matching ``include``, see ``discover``; of them, those whose
    id ``select`` accepts) into ``out`` (see the module docstring). Items prepared earlier stay listed
    whatever ``select`` says, so a later run with a wider ``select`` only adds the rest."""
    out = Path(out)
    # a second run on the same folder waits, then finds the items done (and keeps its partial files)
    with folder_lock(out):
        return _prepare_locked(src, out, settings, workers=workers, backend=backend, retry_failed=retry_failed,
                               limit=limit, progress=progress, include=include, select=select)


def _prepare_locked(src, out: Path, settings: PrepareSettings, *, workers, backend, retry_failed, limit, progress,
                    include, select) -> PrepareReport:
    t0 = time.perf_counter()
    items = discover(src, include)
    if select is not None:
        items = [it for it in items if select(it.id)]
    if limit is not None:
        items = items[:limit]
    good, dropped = load_state(out, settings)
    failed_before = mf.current_failures(out, set(good))
    todo = [it for it in items if it.id not in good and (retry_failed or it.id not in failed_before)]
    done = failed = 0
    for rec in run_items(todo, str(out), settings, workers=workers, backend=backend, progress=progress):
        if rec.pop("failed", False):
            rec["time"] = time.time()
            mf.append_jsonl(out / mf.FAILURES, rec)
            failed += 1
        else:
            mf.append_jsonl(out / mf.MANIFEST, rec)
            done += 1
    return PrepareReport(total=len(items), skipped=len(items) - len(todo), done=done, failed=failed,
                         dropped=len(dropped), seconds=time.perf_counter() - t0)
