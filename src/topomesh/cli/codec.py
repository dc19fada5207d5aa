"""``topomesh-codec``: write, read and inspect ``.dmc`` files (the DMC codec, ``topomesh.codec``).

    topomesh-codec encode IN OUT.dmc [--res 512] [--bits 10] [--stage zstd]   IN: any mesh (remeshed
                                                                              first) or a .dmc (re-encoded)
    topomesh-codec decode IN.dmc OUT.obj                                      the mesh, in the input's coordinates
    topomesh-codec info FILE.dmc                                              version, res, counts, sizes

Bad input exits with status 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from topomesh.codec import CodecError, decode, encode, info

STAGES = ("zstd", "zlib", "lzma", "none", "packed")


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="topomesh-codec", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    enc = sub.add_parser("encode", help="mesh or .dmc -> .dmc")
    enc.add_argument("input", help="a mesh file (remeshed with topomesh.remesh) or a .dmc file")
    enc.add_argument("output", help="the .dmc file to write")
    enc.add_argument("--res", type=int, default=512, help="remeshing resolution for a mesh input (default 512)")
    enc.add_argument("--bits", type=int, default=10, help="offset bits per vertex coordinate, 1..16 (default 10)")
    enc.add_argument("--stage", choices=STAGES, default="zstd",
                     help="lossless stage: Morton + zstd/zlib/lzma/none, or packed records (default zstd)")
    enc.add_argument("--levels", type=int, default=None, help="offset levels 2..65536 instead of 2**bits")
    enc.add_argument("--level", type=int, default=None, help="compressor level")
    enc.add_argument("--device", default="cpu", help="remeshing device (default cpu)")
    dec = sub.add_parser("decode", help=".dmc -> mesh file")
    dec.add_argument("input", help="the .dmc file")
    dec.add_argument("output", help="mesh file to write (.obj, .ply, .stl, .off)")
    inf = sub.add_parser("info", help="print the header of a .dmc file")
    inf.add_argument("input", help="the .dmc file")
    return ap.parse_args(argv)


def _read(path: Path) -> bytes:
    if not path.is_file():
        raise CodecError(f"{path}: no such file")
    return path.read_bytes()


def _grid_from_mesh(path: Path, res: int, device: str):
    from topomesh.remesh.io import load_mesh
    from topomesh.remesh.pipeline import remesh

    verts, faces = load_mesh(path)
    return remesh(verts, faces, res, device=device).dmc


def _encode(args) -> None:
    src, out = Path(args.input), Path(args.output)
    t0 = time.perf_counter()
    grid = decode(_read(src)) if src.suffix.lower() == ".dmc" else _grid_from_mesh(src, args.res, args.device)
    t1 = time.perf_counter()
    stage = False if args.stage == "packed" else args.stage
    data = encode(grid, offset_bits=args.bits, lossless_stage=stage, offset_levels=args.levels, level=args.level)
    t2 = time.perf_counter()
    out.write_bytes(data)
    print(f"{out}: {grid.num_voxels} voxels at res {grid.res}, {len(data)} bytes "
          f"({8 * len(data) / max(grid.num_voxels, 1):.2f} bits a voxel); read {t1 - t0:.2f} s, encode {t2 - t1:.3f} s")


def _decode(args) -> None:
    import trimesh

    out = Path(args.output)
    grid = decode(_read(Path(args.input)))
    mesh = grid.to_mesh(world=True)
    trimesh.Trimesh(mesh.verts.double().numpy(), mesh.faces.numpy(), process=False).export(str(out))
    print(f"{out}: {mesh.verts.shape[0]} vertices, {mesh.faces.shape[0]} faces")


def _info(args) -> None:
    i = info(_read(Path(args.input)))
    print(f"{args.input}: .dmc version {i.version}, layout {i.layout}, compressor {i.compressor}")
    print(f"  res {i.res}, offset levels {i.offset_levels} ({i.offset_bits:.3g} bits, "
          f"max error {i.max_error:.3g} voxel)")
    print(f"  voxels {i.num_voxels}, vertex rows {i.num_rows}, exact rows {i.num_exceptions}")
    print(f"  origin {i.origin}, voxel size {i.voxel_size}")
    print(f"  file {i.file_size} bytes ({8 * i.file_size / max(i.num_voxels, 1):.2f} bits a voxel)")
    for name, (raw, stored) in i.streams.items():
        print(f"    {name:<18} raw {raw:>12}  stored {stored:>12}")


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        {"encode": _encode, "decode": _decode, "info": _info}[args.command](args)
    except (CodecError, OSError) as exc:
        print(f"topomesh-codec: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:  # the remesher's MeshInputError and bad parameters
        print(f"topomesh-codec: {args.input}: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
