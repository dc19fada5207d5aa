"""``topomesh-prepare SRC OUT``: remesh a mesh collection into a resumable prepared folder.

    topomesh-prepare ../shared/meshes data/shared256 --res 256 --workers 2
    topomesh-prepare objaverse/object-paths.json data/obj512 --res 512 --device cuda --backend ray

    topomesh-prepare meshes/ data/l2_64 --res 64 --distance l2 --remesh-option crossing_iters=8

Writes OUT/items/<id>.dmc + .npz, OUT/manifest.jsonl (one line per item), OUT/failures.jsonl and
OUT/settings.json (every remesher setting). Rerunning the same command resumes: finished items
(verified by checksum) are skipped, failed ones are retried only with --retry-failed.
"""

from __future__ import annotations

import argparse
import json
import sys

from topomesh.data.prepare import PrepareSettings, prepare_dataset


def remesh_option(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` of a ``Remesher`` setting; VALUE is read as JSON (``8``, ``true``), else a string."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return name.strip(), json.loads(value)
    except json.JSONDecodeError:
        return name.strip(), value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="topomesh-prepare", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src", help="folder of meshes, or a .txt / .csv / .json listing")
    ap.add_argument("out", help="output folder")
    ap.add_argument("--res", type=int, default=512)
    ap.add_argument("--distance", choices=["linf", "l2"], default=None,
                    help="envelope distance: linf (sharp, the paper's; default) or l2")
    ap.add_argument("--remesher", choices=["linf", "l2"], default=None, help="deprecated name of --distance")
    ap.add_argument("--eps", type=float, default=None, help="envelope in voxels (default: the remesher's)")
    ap.add_argument("--remesh-option", type=remesh_option, action="append", default=[], metavar="NAME=VALUE",
                    help="any other setting of topomesh.remesh.pipeline.Remesher, e.g. crossing_iters=8 (repeatable)")
    ap.add_argument("--samples", type=int, default=32768, help="surface samples stored per item")
    ap.add_argument("--workers", type=int, default=1, help="worker processes (0 = in this process)")
    ap.add_argument("--device", default="cpu", help="cpu or cuda")
    ap.add_argument("--backend", choices=["local", "ray"], default="local")
    ap.add_argument("--retry-failed", action="store_true", help="retry the items of the failures log")
    ap.add_argument("--limit", type=int, default=None, help="only the first N items (by id)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    distance = args.distance
    if args.remesher is not None:
        print("topomesh-prepare: --remesher is deprecated: use --distance (the old name goes away in the next "
              "release)", file=sys.stderr)
        if distance is not None and distance != args.remesher:
            ap.error(f"--remesher {args.remesher} contradicts --distance {distance}")
        distance = args.remesher
    try:
        settings = PrepareSettings(res=args.res, distance=distance or "linf", eps=args.eps, samples=args.samples,
                                   device=args.device, remesh_options=dict(args.remesh_option))
        rep = prepare_dataset(args.src, args.out, settings, workers=args.workers, backend=args.backend,
                              retry_failed=args.retry_failed, limit=args.limit, progress=not args.quiet)
    except (FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"topomesh-prepare: {exc}", file=sys.stderr)
        return 2
    rate = rep.done / rep.seconds * 60 if rep.seconds > 0 else 0.0
    print(f"{rep.total} items: {rep.done} done, {rep.failed} failed, {rep.skipped} skipped "
          f"({rep.dropped} unverified outputs redone) in {rep.seconds:.1f} s ({rate:.1f} meshes/min)")
    if rep.failed:
        print(f"failures and their reasons: {args.out}/failures.jsonl")
    return 0


if __name__ == "__main__":
    sys.exit(main())
