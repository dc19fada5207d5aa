"""``topomesh-demo``: extract DMC meshes of the built-in shapes and save them with a summary
(``topomesh.report.shape_demo``).

    topomesh-demo --out outputs/demo --res 64

For each analytic shape it builds the sparse surface band, extracts the mesh with FlexiCubes
placement and, for comparison, with QEF placement on exact Hermite data (sharp corners), checks
watertightness and the Euler characteristic, and writes OBJ files, a picture and summary.md.
Exits with an error naming the meshes that failed a check.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from topomesh.report.shape_demo import passed, summary_markdown, write_shape_demo


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="topomesh-demo", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="outputs/demo", help="output folder")
    ap.add_argument("--res", type=int, default=64, help="grid resolution")
    ap.add_argument("--device", default="cpu", help="cpu or cuda")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rows = write_shape_demo(out, args.res, torch.device(args.device))
    print(summary_markdown(rows, args.res))
    bad = [(r["shape"], r["method"]) for r in rows if not passed(r)]
    if bad:
        raise SystemExit(f"topomesh-demo: {len(bad)} mesh(es) failed the checks: {bad}")
    print(f"wrote {len(rows)} meshes, shapes.png and summary.md to {out}")


if __name__ == "__main__":
    main()
