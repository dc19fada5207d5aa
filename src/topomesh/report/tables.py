"""Numbers as the reports print them: formatted cells, NaN-aware means, Markdown tables and CSV files."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np


def fmt(x, digits: int = 4) -> str:
    """A table cell: NaN / None as "n/a", small floats in ``g`` notation, others fixed-point."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{digits}g}" if abs(x) < 1e-3 and x != 0 else f"{x:.{digits}f}"
    return str(x)


def nanmean(values) -> float:
    """Mean of the values that are neither None nor NaN; NaN when none is left."""
    v = [x for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.mean(v)) if v else math.nan


def markdown_table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def write_csv(path: Path, rows: list[dict]) -> None:
    """One row per dict, the first row's keys as the header; NaN as an empty cell."""
    keys = list(rows[0])
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()})
