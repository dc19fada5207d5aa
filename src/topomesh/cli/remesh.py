"""``topomesh-remesh IN OUT``: remesh any mesh file into a watertight DMC mesh.

OUT ending in a mesh suffix (``topomesh.remesh.io.MESH_SUFFIXES``: .obj .ply .stl .off .glb .gltf)
gets the mesh (in the input's coordinates, written by trimesh); OUT ending in .dmc gets the DMC
record encoded by ``topomesh.codec.encode``. Bad input exits with status 2 and one line on stderr; a
resolution whose band would not fit in the free memory (CPU) exits with status 1 and one line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from topomesh.remesh.errors import MeshInputError
from topomesh.remesh.io import MESH_SUFFIXES


def parse_args(argv=None) -> argparse.Namespace:
    from topomesh.remesh.pipeline import DEFAULT_EPS

    ap = argparse.ArgumentParser(prog="topomesh-remesh", description=__doc__.splitlines()[0])
    ap.add_argument("input", help="input mesh (any format trimesh reads)")
    ap.add_argument("output", help=f"output: {'/'.join(MESH_SUFFIXES)} mesh or .dmc record")
    ap.add_argument("--res", type=int, default=512, help="grid resolution (default 512)")
    ap.add_argument("--distance", choices=("linf", "l2"), default="linf", help="envelope distance (default linf)")
    ap.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default cpu)")
    ap.add_argument("--eps", type=float, default=DEFAULT_EPS, help=f"envelope offset in voxels (default {DEFAULT_EPS})")
    ap.add_argument("--verbose", action="store_true", help="print the time of each stage")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix != ".dmc" and suffix not in MESH_SUFFIXES:
        print(f"topomesh-remesh: unsupported output format {suffix or '(none)'!r} for {out}; "
              f"use one of {[*MESH_SUFFIXES, '.dmc']}", file=sys.stderr)
        return 2
    import torch

    from topomesh.remesh.io import load_mesh
    from topomesh.remesh.pipeline import remesh

    if torch.device(args.device).type == "cuda" and not torch.cuda.is_available():
        print(f"topomesh-remesh: --device {args.device} requested but no CUDA device is available", file=sys.stderr)
        return 2
    try:
        verts, faces = load_mesh(args.input)
        result = remesh(verts, faces, res=args.res, distance=args.distance, eps=args.eps, device=args.device,
                        verbose=args.verbose)
    except MeshInputError as exc:
        print(f"topomesh-remesh: bad input: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"topomesh-remesh: {exc}", file=sys.stderr)
        return 2
    except MemoryError as exc:  # RemeshMemoryError: refused before the heavy stages
        print(f"topomesh-remesh: {exc}", file=sys.stderr)
        return 1
    if suffix == ".dmc":
        from topomesh.codec import encode

        out.write_bytes(encode(result.dmc.to("cpu")))
        n_faces = None
    else:
        import trimesh

        mesh = result.dmc.to_mesh(world=True)
        tm = trimesh.Trimesh(mesh.verts.double().cpu().numpy(), mesh.faces.cpu().numpy(), process=False)
        tm.export(str(out))
        n_faces = int(mesh.faces.shape[0])
    if args.verbose:
        s = result.stats
        print(f"[remesh] {s['surface_voxels']} surface voxels, {s['quads']} quads, {s['flood_rounds']} flood rounds; "
              f"total {result.timings['total']:.3f} s" + ("" if n_faces is None else f", {n_faces} triangles"))
        print(f"[remesh] wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
