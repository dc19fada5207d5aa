"""The report's inputs: mesh files read as tensors, and a prediction folder paired with a ground-truth
folder by file stem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from topomesh.remesh.io import MESH_SUFFIXES, MeshInputError
from topomesh.remesh.io import load_mesh as read_mesh


class ReportError(Exception):
    """Unusable input folders (missing, empty, unmatched or ambiguous files)."""


def load_mesh(path: str | Path, allow_empty: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """(verts (V, 3) float64, faces (F, 3) int64) of a mesh file, read and checked by ``remesh.io``
    (scenes are concatenated; no processing, the metrics weld seams themselves).

    ``allow_empty``: a file without triangles (a model that predicted nothing) gives an empty mesh, which
    the metrics score with their documented worst values, instead of an error."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such mesh file: {p}")
    try:
        v, f = read_mesh(p)
    except MeshInputError as exc:
        if allow_empty and ("no triangles" in str(exc) or "empty file" in str(exc)):
            return torch.zeros((0, 3), dtype=torch.float64), torch.zeros((0, 3), dtype=torch.int64)
        raise
    v = torch.as_tensor(np.asarray(v), dtype=torch.float64)
    f = torch.as_tensor(np.asarray(f), dtype=torch.int64).reshape(-1, 3)
    return v, f


def mesh_files(folder: Path, what: str) -> dict[str, Path]:
    """stem -> mesh file of a folder (non-recursive); ReportError if missing or a stem appears twice."""
    if not folder.is_dir():
        raise ReportError(f"{what} directory not found: {folder}")
    out: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in MESH_SUFFIXES:
            if p.stem in out:
                raise ReportError(f"{what}: two meshes share the stem {p.stem!r}: {out[p.stem].name}, {p.name}")
            out[p.stem] = p
    if not out:
        raise ReportError(f"{what} directory {folder} holds no mesh ({', '.join(MESH_SUFFIXES)})")
    return out


def pair_files(pred_dir: Path, gt_dir: Path, skip_unmatched: bool = False) -> list[tuple[str, Path, Path]]:
    """(stem, pred, gt) for every stem in both folders. Unmatched files raise ReportError unless skipped."""
    pred, gt = mesh_files(pred_dir, "prediction"), mesh_files(gt_dir, "ground-truth")
    only_pred, only_gt = sorted(set(pred) - set(gt)), sorted(set(gt) - set(pred))
    if (only_pred or only_gt) and not skip_unmatched:
        lines = []
        if only_pred:
            lines.append(f"predictions without ground truth: {', '.join(only_pred)}")
        if only_gt:
            lines.append(f"ground truths without prediction: {', '.join(only_gt)}")
        hint = "unmatched files (pass --skip-unmatched to evaluate the pairs only):\n  "
        raise ReportError(hint + "\n  ".join(lines))
    pairs = [(s, pred[s], gt[s]) for s in sorted(set(pred) & set(gt))]
    if not pairs:
        raise ReportError(f"no file stem is common to {pred_dir} and {gt_dir}")
    return pairs
