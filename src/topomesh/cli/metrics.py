"""Metrics of one predicted mesh against its ground truth.

    topomesh-metrics PRED GT [--json] [--points 100000] [--tau 0.02] [--seed 0] [--sharp-angle 30]

Prints CD, CD-L2, F1, F1-Sharp and ANC (docs/metrics.md defines them), or with ``--json`` one JSON object
with those keys, the rest of the metrics and the settings used. F1-Sharp is ``null`` when the GT has no
sharp edge. Exit status 2 on unreadable input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import torch

from topomesh.metrics import MetricSettings, evaluate
from topomesh.report import load_mesh


def json_safe(d: dict) -> dict:
    """NaN / inf -> None so that the output is strict JSON."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def add_metric_options(ap: argparse.ArgumentParser) -> None:
    """The metric settings' options (shared with ``topomesh-report``)."""
    d = MetricSettings()
    ap.add_argument("--points", type=int, default=d.points, help="surface samples per mesh (default %(default)s)")
    ap.add_argument("--tau", type=float, default=d.tau, help="F1 threshold in the [-1,1] frame (default %(default)s)")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--sharp-angle", type=float, default=d.sharp_angle, help="degrees (default %(default)s)")
    ap.add_argument("--sharp-points", type=int, default=d.sharp_points)
    ap.add_argument("--no-normalize", action="store_true", help="evaluate in input coordinates")
    ap.add_argument("--device", default="cpu", help="torch device (cpu: cKDTree; cuda: chunked torch)")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="topomesh-metrics", description=__doc__.split("\n\n")[0])
    ap.add_argument("pred", help="predicted mesh (obj/ply/stl/off/glb)")
    ap.add_argument("gt", help="ground-truth mesh")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    add_metric_options(ap)
    return ap


def settings_from_args(a: argparse.Namespace) -> MetricSettings:
    return MetricSettings(points=a.points, tau=a.tau, seed=a.seed, sharp_angle=a.sharp_angle,
                          sharp_points=a.sharp_points, normalize=None if a.no_normalize else "gt_bbox")


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    try:
        s = settings_from_args(a)
        pv, pf = load_mesh(a.pred, allow_empty=True)
        gv, gf = load_mesh(a.gt)
        dev = torch.device(a.device)
        t0 = time.perf_counter()
        m = evaluate(pv.to(dev), pf.to(dev), gv.to(dev), gf.to(dev), s)
        seconds = time.perf_counter() - t0
    except (OSError, ValueError) as e:
        print(f"topomesh-metrics: error: {e}", file=sys.stderr)
        return 2
    out = {**m, "seconds": seconds, "pred": str(a.pred), "gt": str(a.gt), "settings": s.to_dict()}
    if a.json:
        print(json.dumps(json_safe(out) | {"settings": json_safe(s.to_dict())}, indent=2))
    else:
        fs = "n/a (GT has no sharp edge)" if math.isnan(m["f1_sharp"]) else f"{m['f1_sharp']:.4f}"
        print(f"CD {m['cd']:.6f}  CD-L2 {m['cd_l2']:.3e} (x1e5 {m['cd_l2'] * 1e5:.3f})  F1@{s.tau:g} {m['f1']:.4f}  "
              f"F1-Sharp {fs}  ANC {m['anc']:.4f}   [{seconds:.2f} s, {s.points} points]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
