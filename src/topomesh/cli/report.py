"""``topomesh-report``: the evaluation report of a folder of predicted meshes against a folder of
ground-truth meshes, paired by file stem (``topomesh.report.build_report``).

    topomesh-report PRED_DIR GT_DIR --out REPORT_DIR [--points N] [--tau T] [--seed S] [--worst K]

Writes REPORT_DIR/metrics.csv (one row per mesh), REPORT_DIR/report.md (settings, means, per-mesh table,
pictures), bars.png (per-mesh CD / F1 / F1-Sharp / ANC), dihedral.png (histograms of the angle between
adjacent face normals, pred vs GT, per mesh) and renders/<stem>.png (GT | pred, same camera) for the
K worst meshes by F1. Metric definitions: docs/metrics.md. (Its old name ``topomesh-eval`` still works
for one release.) A trained checkpoint is tested by ``topomesh-evaluate``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from topomesh.cli.metrics import add_metric_options, settings_from_args
from topomesh.report import ReportError, build_report


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="topomesh-report", description=__doc__.split("\n\n")[0])
    ap.add_argument("pred_dir", type=Path)
    ap.add_argument("gt_dir", type=Path)
    ap.add_argument("--out", type=Path, required=True, help="report folder (created)")
    ap.add_argument("--worst", type=int, default=4, help="render the K worst meshes by F1 (default %(default)s)")
    ap.add_argument("--skip-unmatched", action="store_true", help="evaluate common stems only")
    ap.add_argument("--render-size", type=int, default=256)
    add_metric_options(ap)
    return ap


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    try:
        report = build_report(a.pred_dir, a.gt_dir, a.out, settings_from_args(a), worst=a.worst, device=a.device,
                              skip_unmatched=a.skip_unmatched, render_size=a.render_size)
    except (ReportError, OSError, ValueError) as e:
        print(f"topomesh-report: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
