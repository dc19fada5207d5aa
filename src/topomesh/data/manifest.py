"""The prepared-dataset folder: manifest, failures log, settings and atomic writes.

Layout of a prepared folder ``OUT``::

    OUT/settings.json        the settings every item was made with (``PrepareSettings.identity``)
    OUT/manifest.jsonl       one JSON line per finished item (see ``worker.prepare_item``)
    OUT/failures.jsonl       one JSON line per failed attempt: id, source, error, reason, time
    OUT/items/<id>.dmc       the item's DMC record (``topomesh.codec`` container)
    OUT/items/<id>.npz       surface samples of the remeshed mesh: points (P, 3), normals (P, 3)

Every file is written under a temporary name and renamed when complete, and manifest lines are
appended (flushed and fsynced) only after the item's files are in place, so a run killed at any
moment leaves at worst a torn last line, which ``read_jsonl`` ignores. ``verified_entries`` keeps
the entries whose files exist with the recorded SHA-256; a resumed run redoes the others.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from topomesh.utils.files import atomic_write, sha256_file

MANIFEST = "manifest.jsonl"
FAILURES = "failures.jsonl"
SETTINGS = "settings.json"
ITEMS = "items"



def append_jsonl(path: Path, record: dict) -> None:
    """Append one JSON line durably (a kill leaves at most a torn last line)."""
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(record, sort_keys=True) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def read_jsonl(path: Path) -> list[dict]:
    """Records of a JSON-lines file; lines that do not parse (a torn write) are skipped."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and "id" in rec:
            out.append(rec)
    return out


def verify_entry(root: Path, entry: dict) -> bool:
    """True when every output file of a manifest entry exists with its recorded checksum."""
    for key in ("dmc", "samples"):
        rel, digest = entry.get(key), entry.get(f"{key}_sha256")
        if not rel or not digest:
            return False
        p = root / rel
        if not p.is_file() or sha256_file(p) != digest:
            return False
    return True


def verified_entries(root: Path) -> tuple[dict[str, dict], list[str]]:
    """Valid manifest entries by id (the last valid line of an id wins) and the ids dropped."""
    latest: dict[str, dict] = {}
    for rec in read_jsonl(root / MANIFEST):
        latest[rec["id"]] = rec
    good, dropped = {}, []
    for key, rec in latest.items():
        (good.__setitem__(key, rec) if verify_entry(root, rec) else dropped.append(key))
    return good, dropped


def rewrite_manifest(root: Path, entries: dict[str, dict]) -> None:
    """Replace the manifest by exactly ``entries`` (one line each, sorted by id), atomically."""
    data = "".join(json.dumps(entries[k], sort_keys=True) + "\n" for k in sorted(entries))
    atomic_write(root / MANIFEST, data.encode())


def read_manifest(root) -> list[dict]:
    """The verified items of a prepared folder, sorted by id (what the data module reads)."""
    root = Path(root)
    if not (root / MANIFEST).exists():
        raise FileNotFoundError(f"{root}: no {MANIFEST} (run topomesh-prepare first)")
    good, _ = verified_entries(root)
    return [good[k] for k in sorted(good)]


def current_failures(root: Path, done: set[str]) -> dict[str, dict]:
    """Latest failure record of every id that is not done."""
    out: dict[str, dict] = {}
    for rec in read_jsonl(root / FAILURES):
        if rec["id"] not in done:
            out[rec["id"]] = rec
    return out
