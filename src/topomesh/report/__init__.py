"""Evaluation reports: predicted meshes against ground-truth meshes, as a per-mesh CSV, a Markdown report
with tables, bar charts, dihedral-angle histograms and renders of the worst meshes.

    from topomesh.report import build_report
    build_report(pred_dir, gt_dir, out_dir, MetricSettings())   # -> out_dir/report.md

``inputs``: reading and pairing the mesh files; ``tables``: number formatting, Markdown tables, CSV;
``plots``: bar charts, histograms and side-by-side renders; ``build``: the folder report itself;
``shape_demo``: the geometry demo's meshes, checks and summary (``topomesh-demo``).
Metric definitions: docs/metrics.md. Layer: above ``metrics``, ``render`` and ``remesh`` (it reads mesh
files with ``remesh.io``), below ``cli``.
"""

from topomesh.report.build import TABLE_KEYS, build_report, evaluate_pairs
from topomesh.report.inputs import ReportError, load_mesh, mesh_files, pair_files
from topomesh.report.plots import PLOT_KEYS, bar_chart, dihedral_histograms, normalised, render_pair
from topomesh.report.tables import fmt, markdown_table, nanmean, write_csv

__all__ = [
    "PLOT_KEYS",
    "TABLE_KEYS",
    "ReportError",
    "bar_chart",
    "build_report",
    "dihedral_histograms",
    "evaluate_pairs",
    "fmt",
    "load_mesh",
    "markdown_table",
    "mesh_files",
    "nanmean",
    "normalised",
    "pair_files",
    "render_pair",
    "write_csv",
]
