"""``topomesh-reconstruct IN OUT``: reconstruct a mesh through the Topo-VAE (remesh -> encode -> decode).

Uses the shipped weights (``topomesh/pretrained/weights/topovae.pt``) unless ``--ckpt`` names a weights
file or a Lightning checkpoint of a training run (its model settings are read from the run's
``config.yaml``; the checkpoint is loaded with ``weights_only=True``). OUT ending in .obj / .ply /
.stl / .off / .glb / .gltf gets the mesh in the input's coordinates, .dmc the decoded DMC record.
``--metrics`` prints CD, F1, F1-Sharp and ANC against the input (and against the remeshed input, the
network's own error), ``--json`` prints them as one JSON object; ``--latent FILE`` saves the sparse
latent (coords + mean features). ``--turn X Y Z`` reconstructs the input turned by those angles and
writes the mesh turned back (the latent and the remeshed-input metrics stay in the turned frame; a .dmc
output refuses it). ``--poses K`` tries the input as it lies and K - 1 fixed turns
(``pretrained.reconstruct.POSE_TURNS``) and keeps the reconstruction closest to the input (K times the
time; mesh outputs only). Bad input exits with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

PROG = "topomesh-reconstruct"
SHOWN = ("cd", "f1", "f1_sharp", "anc")


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("input", help="input mesh (obj, ply, stl, off, glb, gltf, ...)")
    ap.add_argument("output", help="output: .obj/.ply/.stl/.off/.glb/.gltf mesh or .dmc record")
    ap.add_argument("--ckpt", help="weights file (.pt) or Lightning checkpoint (.ckpt); default: the shipped weights")
    ap.add_argument("--config", help="for a .ckpt: its run's config.yaml (default: beside checkpoints/)")
    ap.add_argument("--res", type=int, default=None, help="grid resolution, e.g. 64 or 128 (default: the weights')")
    ap.add_argument("--samples", type=int, default=None,
                    help="surface samples the encoder reads (default: the weights' training count, scaled "
                         "as res^2 above the weights' samples_res: 32768 at 64, 131072 at 128 for the shipped weights)")
    ap.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default cpu)")
    ap.add_argument("--metrics", action="store_true", help="print CD, F1, F1-Sharp and ANC against the input")
    ap.add_argument("--json", action="store_true", help="print the metrics as JSON (implies --metrics)")
    ap.add_argument("--latent", metavar="FILE", help="save the sparse latent here (torch.save of plain tensors)")
    ap.add_argument("--turn", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                    help="reconstruct the input turned by these angles (degrees about x, y, z) and turn the mesh "
                         "back; the shipped weights score flat faces on the axis planes far better this way, "
                         "e.g. --turn 17 23 11 (mesh outputs only)")
    ap.add_argument("--poses", type=int, default=1,
                    help="try the input as it lies and POSES - 1 fixed turns, and keep the reconstruction "
                         "closest to the input (Chamfer distance); POSES times the time (default 1: as it "
                         "lies; mesh outputs only)")
    return ap.parse_args(argv)


def _fail(msg: str) -> int:
    print(f"{PROG}: {msg}", file=sys.stderr)
    return 2


def load_model(ckpt: str | None, config: str | None, device: str):
    """(model, info) of the shipped weights, a weights file or a run's Lightning checkpoint (whose
    model settings come from its run's config.yaml, or ``config``)."""
    from topomesh.cli.export_weights import checkpoint_weights_config
    from topomesh.pretrained.weights import load_autoencoder

    return load_autoencoder(ckpt, device, config=lambda path: checkpoint_weights_config(path, config))


def main(argv=None) -> int:
    args = parse_args(argv)
    want_metrics = args.metrics or args.json
    import torch

    from topomesh.cli.export_weights import RunConfigError
    from topomesh.pretrained.reconstruct import (
        POSE_TURNS,
        check_output_suffix,
        reconstruct,
        reconstruct_best_pose,
        save_latent,
        write_mesh,
    )
    from topomesh.pretrained.weights import WeightsError
    from topomesh.remesh.errors import MeshInputError
    from topomesh.remesh.io import MESH_SUFFIXES
    from topomesh.utils.resolution import is_power_of_two

    try:
        check_output_suffix(args.output)
    except ValueError as exc:
        return _fail(str(exc))
    src = Path(args.input)
    if not src.is_file():
        return _fail(f"bad input: {src}: file not found" if not src.exists() else f"bad input: {src}: not a file")
    if src.suffix.lower() not in MESH_SUFFIXES:
        return _fail(f"bad input: {src}: unsupported mesh format {src.suffix or '(none)'!r}; use one of "
                     f"{list(MESH_SUFFIXES)}")
    if args.res is not None and not is_power_of_two(args.res):
        return _fail(f"--res must be a power of two, got {args.res}")
    if args.samples is not None and args.samples < 1:
        return _fail(f"--samples must be a positive integer, got {args.samples}")
    if args.turn is not None and Path(args.output).suffix.lower() == ".dmc":
        return _fail("--turn writes a mesh turned back into the input's frame, which is not on a grid: "
                     "use a mesh output (.obj, .ply, ...) or leave --turn out for a .dmc record")
    if not 1 <= args.poses <= len(POSE_TURNS):
        return _fail(f"--poses must be from 1 to {len(POSE_TURNS)}, got {args.poses}")
    if args.poses > 1 and args.turn is not None:
        return _fail("--poses chooses the turn itself: pass --turn or --poses, not both")
    if args.poses > 1 and Path(args.output).suffix.lower() == ".dmc":
        return _fail("--poses may write a mesh turned back into the input's frame, which is not on a grid: "
                     "use a mesh output (.obj, .ply, ...) for --poses")
    try:
        dev = torch.device(args.device)
    except RuntimeError:
        return _fail(f"unknown --device {args.device!r}: use cpu, cuda or cuda:N")
    if dev.type == "cuda" and not torch.cuda.is_available():
        return _fail(f"--device {args.device} requested but no CUDA device is available")
    try:
        model, info = load_model(args.ckpt, args.config, args.device)
        res = info.check_res(args.res)
        if args.poses > 1:
            rec = reconstruct_best_pose(src, model, info, args.poses, res=res, device=args.device,
                                        metrics=want_metrics, samples=args.samples)
        else:
            rec = reconstruct(src, model, info, res=res, device=args.device, metrics=want_metrics,
                              samples=args.samples, turn=args.turn)
    except MeshInputError as exc:
        return _fail(f"bad input: {exc}")
    except (WeightsError, RunConfigError) as exc:
        return _fail(f"bad weights: {exc}")
    except ValueError as exc:
        return _fail(str(exc))
    if rec.is_empty:  # the input was fine; the network gave nothing to write
        print(f"{PROG}: the network decoded no surface for {src} at res {rec.res} "
              f"({rec.latent_coords.shape[0]} latent voxels); nothing written", file=sys.stderr)
        return 1
    try:
        write_mesh(args.output, rec)
        if args.latent:
            save_latent(args.latent, rec)
    except OSError as exc:
        return _fail(f"cannot write the output: {exc}")
    summary = {"input": str(src), "output": args.output, "weights": str(info.path), "res": rec.res,
               "samples": rec.encoder_points, "device": str(args.device),
               "verts": int(rec.verts.shape[0]), "faces": int(rec.faces.shape[0]),
               "latent_voxels": int(rec.latent_coords.shape[0]), "open_edges": rec.open_edges,
               "added_voxels": rec.added_voxels, "turn": rec.turn, "seconds": rec.timings,
               **({"poses": rec.pose_scores} if rec.pose_scores else {})}
    if args.json:
        print(json.dumps({**summary, "metrics": rec.metrics, "metrics_remeshed": rec.metrics_remeshed,
                          "remesh_fidelity": rec.remesh_fidelity, **({"latent": args.latent} if args.latent else {})},
                         indent=2, sort_keys=True))
        return 0
    closed = f", {rec.open_edges} open edges closed with {rec.added_voxels} voxels" if rec.open_edges else ""
    print(f"wrote {args.output}: {summary['faces']} triangles at res {rec.res} from {info.path.name} "
          f"({rec.timings['total']:.2f} s{closed})" + (f"; latent ({summary['latent_voxels']} voxels) in {args.latent}"
                                                       if args.latent else ""))
    if want_metrics:
        for label, m in (("vs input", rec.metrics), ("vs remeshed", rec.metrics_remeshed)):
            print(f"{label:<12s} " + "  ".join(f"{k} {m[k]:.5g}" for k in SHOWN))
    return 0


if __name__ == "__main__":
    sys.exit(main())
