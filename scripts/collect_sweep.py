"""Gather the test metrics of a sweep's runs into one table (Markdown + CSV) and a bar chart.

    python scripts/collect_sweep.py outputs/decoder_ablation/multirun/<date_time> [--out DIR]

Every run folder under SWEEP_DIR that holds a ``metrics.json`` (written by the train CLI after the
test step) is a row. A run is named by the overrides (``.hydra/overrides.yaml``) that differ between
the runs of the sweep (the swept parameters), e.g. ``decoder=flexi``. Writes ``sweep.md``,
``sweep.csv`` and ``sweep.png`` into ``--out`` (default: SWEEP_DIR); ``--mean-over seed`` also writes
``sweep_mean.md`` / ``.csv`` / ``.png``: each setting of the other swept overrides averaged over the seeds.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

# the columns of the paper's tables (CD x 1e3 as printed there is left to the reader: raw values here)
DEFAULT_METRICS = ("test/cd", "test/f1", "test/f1_sharp", "test/anc")


class SweepError(ValueError):
    """A sweep folder without usable runs."""


# overrides that continue a run or set how fast it runs rather than define a variant
IGNORED_OVERRIDES = ("ckpt_path", "torch_threads")


def read_overrides(run: Path, sweep_dir: Path | None = None) -> dict[str, str]:
    """``key=value`` overrides of a run from Hydra's ``.hydra/overrides.yaml`` (a YAML list of strings):
    the run folder's, else the nearest parent's below ``sweep_dir`` (an evaluation written inside its
    training run, as scripts/ablations.sh does, is named by that run's overrides)."""
    f = run / ".hydra" / "overrides.yaml"
    while not f.is_file():
        if sweep_dir is None or run == sweep_dir or sweep_dir not in run.parents:
            return {}
        run = run.parent
        f = run / ".hydra" / "overrides.yaml"
    out = {}
    for line in f.read_text().splitlines():
        item = line.strip()
        if not item.startswith("- "):
            continue
        item = item[2:].strip().strip("'\"")
        if "=" in item:
            k, v = item.split("=", 1)
            if k not in IGNORED_OVERRIDES:
                out[k.lstrip("+~")] = v
    return out


def find_runs(sweep_dir: Path) -> list[Path]:
    """Run folders (with a ``metrics.json``) under ``sweep_dir``, in natural job order."""
    def key(p: Path):
        rel = p.relative_to(sweep_dir).parts
        return [(0, int(s)) if s.isdigit() else (1, s) for s in rel]

    return sorted((m.parent for m in sweep_dir.rglob("metrics.json")), key=key)


def collect(sweep_dir: Path, metrics: tuple[str, ...] = DEFAULT_METRICS) -> tuple[list[str], list[dict]]:
    """(variant columns, rows); each row has ``run``, the variant columns and the metrics (None if missing)."""
    if not sweep_dir.is_dir():
        raise SweepError(f"{sweep_dir}: not a folder")
    runs = find_runs(sweep_dir)
    if not runs:
        raise SweepError(f"{sweep_dir}: no run folder with a metrics.json (did the runs finish their test step?)")
    overrides = [read_overrides(r, sweep_dir) for r in runs]
    keys = sorted({k for o in overrides for k in o})
    varying = [k for k in keys if len({o.get(k) for o in overrides}) > 1] or keys
    rows = []
    for run, ov in zip(runs, overrides, strict=True):
        values = json.loads((run / "metrics.json").read_text())
        row = {"run": str(run.relative_to(sweep_dir)) or "."}
        row.update({k: ov.get(k, "") for k in varying})
        row.update({m: (float(values[m]) if m in values else None) for m in metrics})
        rows.append(row)
    # a training run's own metrics.json beside the evaluation inside it (scripts/ablations.sh) holds
    # none of the test metrics: only the evaluation is a row
    scored = [r for r in rows if any(r[m] is not None for m in metrics)]
    return varying, scored or rows


def mean_over(varying: list[str], rows: list[dict], metrics: tuple[str, ...], keys: list[str]):
    """Rows averaged over the values of ``keys`` (e.g. the seed): one row per setting of the other varying
    overrides, in first-seen order; each metric is its mean over the runs that have it, ``<metric> ±``
    half its range (max - min) / 2, and ``n`` the number of runs. Returns (columns, rows)."""
    unknown = [k for k in keys if k not in varying]
    if unknown:
        raise SweepError(f"--mean-over {' '.join(unknown)}: not a varying override (varying: {', '.join(varying)})")
    rest = [k for k in varying if k not in keys]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in rest), []).append(r)
    out = []
    for setting, runs in groups.items():
        row = {"run": f"mean of {len(runs)}", **dict(zip(rest, setting, strict=True)), "n": len(runs)}
        for m in metrics:
            vals = [r[m] for r in runs if r[m] is not None]
            row[m] = sum(vals) / len(vals) if vals else None
            row[f"{m} ±"] = (max(vals) - min(vals)) / 2 if vals else None
        out.append(row)
    return rest, out


def write_mean_markdown(path: Path, rest: list[str], rows: list[dict], metrics: tuple[str, ...], title: str) -> None:
    head = [*rest, "n", *metrics]
    lines = [f"# {title}", "", "Mean over the runs, ± half their range.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [f"{_fmt(r[m])} ± {_fmt(r[f'{m} ±'])}" if r[m] is not None else "-" for m in metrics]
        lines.append("| " + " | ".join([*(str(r[k]) for k in rest), str(r["n"]), *cells]) + " |")
    path.write_text("\n".join(lines) + "\n")


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.4f}"


def write_markdown(path: Path, varying: list[str], rows: list[dict], metrics: tuple[str, ...], title: str) -> None:
    head = ["run", *varying, *metrics]
    lines = [f"# {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append("| " + " | ".join([r["run"], *(str(r[k]) for k in varying), *(_fmt(r[m]) for m in metrics)])
                     + " |")
    path.write_text("\n".join(lines) + "\n")


def write_csv(path: Path, varying: list[str], rows: list[dict], metrics: tuple[str, ...]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["run", *varying, *metrics])
        for r in rows:
            w.writerow([r["run"], *(r[k] for k in varying), *("" if r[m] is None else r[m] for m in metrics)])


def write_chart(path: Path, varying: list[str], rows: list[dict], metrics: tuple[str, ...], title: str,
                errors: bool = False) -> None:
    """One panel per metric, one bar per run, labelled by the values of the varying overrides (their
    names are in the title); ``errors``: rows of ``mean_over`` with their ± as error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [" ".join(str(r[k]) for k in varying if str(r[k])) or r["run"] for r in rows]
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.2 * len(metrics), 3.2 + 0.06 * max(map(len, labels))),
                             squeeze=False)
    for ax, m in zip(axes[0], metrics, strict=True):
        vals = [r[m] if r[m] is not None else 0.0 for r in rows]
        yerr = [r[f"{m} ±"] or 0.0 for r in rows] if errors else None
        ax.bar(range(len(rows)), vals, yerr=yerr, capsize=3, color=[f"C{i % 10}" for i in range(len(rows))])
        ax.set_title(m)
        ax.set_xticks(range(len(rows)), labels, rotation=35, ha="right", fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_dir", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: SWEEP_DIR)")
    ap.add_argument("--metrics", default=",".join(DEFAULT_METRICS), help="comma-separated metric keys")
    ap.add_argument("--mean-over", nargs="+", default=None, metavar="KEY",
                    help="also average over these overrides (e.g. seed): sweep_mean.md / .csv")
    args = ap.parse_args(argv)
    metrics = tuple(m.strip() for m in args.metrics.split(",") if m.strip())
    try:
        varying, rows = collect(args.sweep_dir, metrics)
        means = mean_over(varying, rows, metrics, args.mean_over) if args.mean_over else None
    except SweepError as exc:
        print(f"collect_sweep: error: {exc}", file=sys.stderr)
        return 2
    out = args.out or args.sweep_dir
    out.mkdir(parents=True, exist_ok=True)
    title = f"sweep {args.sweep_dir.name}: " + (", ".join(varying) or "runs")
    write_markdown(out / "sweep.md", varying, rows, metrics, title)
    write_csv(out / "sweep.csv", varying, rows, metrics)
    write_chart(out / "sweep.png", varying, rows, metrics, title)
    print(f"{len(rows)} runs -> {out / 'sweep.md'}, {out / 'sweep.csv'}, {out / 'sweep.png'}")
    if means is not None:
        rest, mrows = means
        mtitle = f"{title}, mean over {' '.join(args.mean_over)}"
        write_mean_markdown(out / "sweep_mean.md", rest, mrows, metrics, mtitle)
        write_chart(out / "sweep_mean.png", rest, mrows, metrics, mtitle, errors=True)
        cols = ["run", *rest, "n", *(c for m in metrics for c in (m, f"{m} ±"))]
        with (out / "sweep_mean.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            w.writerows({c: ("" if r[c] is None else r[c]) for c in cols} for r in mrows)
        print(f"{len(mrows)} settings -> {out / 'sweep_mean.md'}, {out / 'sweep_mean.csv'}, {out / 'sweep_mean.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
