"""``topomesh-generate OUT_DIR``: sample new meshes from the latent generator (TopoMesh §4.4).

    topomesh-generate out/ --class box --num 8 --steps 25 --cfg 3.0 --seed 0

Samples ``--num`` latents of ``--class`` (unconditional without it) with the shipped generator of
``--res`` (32, the default: ``topomesh/generation/weights/generator.pt``; 64: ``generator64.pt``, closer
to the data, and slower) unless ``--weights`` names another, decodes them with
the Topo-VAE whose latents it learnt (the shipped one unless ``--vae``; another VAE is refused) into
watertight meshes, and writes ``OUT_DIR/<class>_<k>.obj`` (in [-1, 1]³), a grid of renders
``OUT_DIR/grid.png`` and ``OUT_DIR/samples.json`` (per mesh: voxels, faces, watertight; timings).
``--list-classes`` prints the generator's classes. ``--image FILE`` conditions every sample on the depth
image of FILE too (``generation.image_cond``; the shipped ``generator_image.pt`` unless ``--weights``
names another generator trained with the image option): a mesh, drawn as a training item's image, or a
depth PNG such as the ``OUT_DIR/condition.png`` that such a run writes. Bad arguments exit with status
2 and one line on stderr; a run whose every sample decodes to no surface exits with 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

PROG = "topomesh-generate"


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", nargs="?", help="output folder (created)")
    ap.add_argument("--class", dest="class_name", default=None, help="class to sample (default: unconditional)")
    ap.add_argument("--num", type=int, default=4, help="number of shapes (default 4)")
    ap.add_argument("--steps", type=int, default=25,
                    help="Euler steps of stage 2, and of stage 1 unless the generator file names its own (default 25)")
    ap.add_argument("--structure-sampler", choices=("euler", "heun"), default=None,
                    help="stage 1's ODE solver (default: the generator file's, else euler; heun takes two velocity "
                         "calls a step, so --structure-steps 13 costs about what 25 Euler steps do)")
    ap.add_argument("--structure-steps", type=int, default=None,
                    help="stage 1's steps (default: the file's for its solver, else --steps)")
    ap.add_argument("--cfg", type=float, default=3.0, help="classifier-free guidance scale (default 3.0; 1: none)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    ap.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N (default cpu)")
    ap.add_argument("--res", type=int, default=None,
                    help="resolution of the shipped generator to use: 32 (default) or 64; with --weights, "
                         "checked against the file's")
    ap.add_argument("--weights", default=None, help="generator weights file (default: the shipped one of --res)")
    ap.add_argument("--vae", default=None, help="Topo-VAE weights file (default: the shipped one)")
    ap.add_argument("--batch-size", type=int, default=64, help="shapes sampled and decoded per batch (default 64)")
    ap.add_argument("--threads", type=int, default=None,
                    help="torch CPU threads (default: torch's; 1 is much faster on a small or shared CPU)")
    ap.add_argument("--image", default=None,
                    help="condition on this mesh's depth image (or a depth PNG); image-conditioned generators only")
    ap.add_argument("--no-render", action="store_true", help="skip grid.png")
    ap.add_argument("--list-classes", action="store_true", help="print the generator's classes and exit")
    return ap.parse_args(argv)


def _fail(msg: str) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return 2


def _check_numbers(args) -> str | None:
    if args.num < 1:
        return f"--num must be >= 1, got {args.num}"
    if args.steps < 1:
        return f"--steps must be >= 1, got {args.steps}"
    if args.structure_steps is not None and args.structure_steps < 1:
        return f"--structure-steps must be >= 1, got {args.structure_steps}"
    if not math.isfinite(args.cfg) or args.cfg < 0:
        return f"--cfg must be a finite number >= 0, got {args.cfg}"
    if args.batch_size < 1:
        return f"--batch-size must be >= 1, got {args.batch_size}"
    if args.threads is not None and args.threads < 1:
        return f"--threads must be >= 1, got {args.threads}"
    for flag, path in (("--weights", args.weights), ("--vae", args.vae), ("--image", args.image)):
        if path is not None and not Path(path).is_file():
            return f"{flag}: file not found: {path}"
    return None


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.out_dir is None and not args.list_classes:
        return _fail("OUT_DIR is required (or --list-classes)")
    bad = _check_numbers(args)
    if bad:
        return _fail(bad)
    import torch

    from topomesh.generation.condition_input import condition_image, image_png
    from topomesh.generation.decode import decode_latents
    from topomesh.generation.evaluate import render_grid
    from topomesh.generation.generator import UnknownClassError
    from topomesh.generation.metrics import is_watertight
    from topomesh.generation.weights import (
        SHIPPED_IMAGE_GENERATOR,
        check_vae,
        load_generator,
        shipped_generator,
        stage1_sampling,
    )
    from topomesh.lit.artifacts import save_obj
    from topomesh.pretrained.weights import WeightsError, load_autoencoder, resolve_device
    from topomesh.render import png_bytes
    from topomesh.utils.files import atomic_write

    if args.threads is not None:
        torch.set_num_threads(args.threads)
    try:
        dev = resolve_device(args.device)
    except ValueError as exc:
        return _fail(str(exc))
    try:
        if args.weights is not None:
            weights = args.weights
        elif args.image is not None:  # the shipped generator with the image option
            if args.res not in (None, 32):
                raise ValueError(f"the shipped image-conditioned generator decodes at 32, not {args.res}: "
                                 "leave --res out or pass --weights")
            weights = SHIPPED_IMAGE_GENERATOR
        else:
            weights = shipped_generator(args.res) if args.res is not None else None
    except ValueError as exc:
        return _fail(f"--res: {exc}")
    try:
        gen, info = load_generator(weights, dev)
    except WeightsError as exc:
        return _fail(f"bad generator weights: {exc}")
    if args.res is not None and info.res != args.res:
        return _fail(f"--res {args.res}, but {info.path} decodes at res {info.res}")
    if args.list_classes:
        print("\n".join(info.classes))
        return 0
    try:
        gen.label_id(args.class_name)
    except UnknownClassError as exc:
        return _fail(str(exc))
    try:
        vae, vinfo = load_autoencoder(args.vae, dev)
        check_vae(info, vae, vinfo.path)
    except WeightsError as exc:
        return _fail(f"bad VAE weights: {exc}")
    except ValueError as exc:
        return _fail(str(exc))
    images = None
    if args.image is not None:
        if gen.image_size is None:
            return _fail(f"--image: the generator {info.path.name} was trained without image conditioning")
        try:
            image = condition_image(args.image, gen.image_size, vinfo, info.res)
        except ValueError as exc:  # MeshInputError too
            return _fail(f"--image: {exc}")
        images = image[None].expand(args.num, *image.shape)
    out = Path(args.out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _fail(f"cannot create {out}: {exc}")
    if images is not None:
        atomic_write(out / "condition.png", image_png(image))

    def sync():
        if dev.type == "cuda":
            torch.cuda.synchronize(dev)

    sampler, structure_steps = stage1_sampling(info, args.structure_sampler, args.structure_steps)
    t0 = time.perf_counter()
    latents = gen.sample(args.num, args.class_name, steps=args.steps, cfg=args.cfg, seed=args.seed,
                         batch_size=args.batch_size, images=images, structure_sampler=sampler,
                         structure_steps=structure_steps)
    sync()
    t1 = time.perf_counter()
    meshes = decode_latents(vae, latents, batch_size=args.batch_size)
    sync()
    t2 = time.perf_counter()
    stem = args.class_name or "uncond"
    rows = []
    for k, m in enumerate(meshes):
        name = f"{stem}_{k:03d}.obj"
        if not m.is_empty:
            save_obj(out / name, m.verts, m.faces)
        rows.append({"file": None if m.is_empty else name, "latent_voxels": m.latent_voxels,
                     "faces": int(m.faces.shape[0]), "watertight": is_watertight(m.faces),
                     "open_edges_closed": m.open_edges, "added_voxels": m.added_voxels})
    if not args.no_render:
        atomic_write(out / "grid.png", png_bytes(render_grid([(m.verts, m.faces) for m in meshes], cols=8)))
    t3 = time.perf_counter()
    summary = {"class": args.class_name, "image": args.image, "num": args.num, "steps": args.steps,
               "structure_sampler": sampler, "structure_steps": structure_steps or args.steps,
               "cfg": args.cfg, "seed": args.seed,
               "device": str(dev), "generator": str(info.path), "vae": str(vinfo.path), "res": info.res,
               "seconds": {"sample": t1 - t0, "decode": t2 - t1, "write": t3 - t2}, "samples": rows}
    atomic_write(out / "samples.json", json.dumps(summary, indent=2).encode())
    n_ok = sum(r["file"] is not None for r in rows)
    n_tight = sum(r["watertight"] for r in rows)
    print(f"wrote {n_ok} meshes ({n_tight} watertight) of class {args.class_name or '(unconditional)'} to {out}: "
          f"sampled in {t1 - t0:.2f} s, decoded at {info.res}^3 in {t2 - t1:.2f} s on {dev}")
    if n_ok == 0:
        print(f"{PROG}: every sample decoded to no surface; nothing but samples.json written", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
