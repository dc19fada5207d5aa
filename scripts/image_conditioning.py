"""Does the image condition carry the shape? Every held-out shape of an image-conditioned generator's
test split is sampled twice with the same noise: conditioned on its class and its depth image
(``generation.image_cond``), and on its class alone. Both are decoded through the VAE and compared
with the shape (Chamfer distance, as the generation metrics measure it). Also: how often the nearest
held-out shape of the class to an image-conditioned sample is the shape whose image it got (retrieval
top-1; chance is one over the class's held-out shapes), and each set's 1-NNA and COV against the
held-out shapes (``generation.metrics.evaluate_sets``), as the generator's test scores class samples.

    python scripts/image_conditioning.py --run outputs/generator_procedural_image --vae stage3.pt \\
        --out docs/generation/image32

Writes ``image_conditioning.json`` (per class and overall) and ``image_conditioning.png`` (per row:
the conditioning image, the image-conditioned sample, the class-only sample, as depth images) to --out.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch

from topomesh.generation.decode import decode_latents
from topomesh.generation.image_cond import depth_image, depth_images
from topomesh.generation.metrics import chamfer_distance, evaluate_sets, pairwise_chamfer, point_cloud
from topomesh.generation.weights import check_vae, load_generator
from topomesh.pretrained.weights import load_autoencoder


def test_items(run: Path) -> list[dict]:
    """The latent cache items of the run's test split (its saved config rebuilds the data module)."""
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(run / "config.yaml")
    # the run's paths, which its file keeps as Hydra interpolations
    cfg.paths.root_dir, cfg.paths.output_dir = str(Path(__file__).resolve().parents[1]), str(run)
    dm = instantiate(cfg.data)
    dm.setup("test")
    return dm.splits["test"].items


def decoded(vae, latents, points: int, seed: int) -> tuple[list, list[torch.Tensor]]:
    """The decoded latents' meshes (verts, faces) in [-1, 1]³ and their (points, 3) surface clouds
    ((0, 3) for an empty decode)."""
    meshes = [(m.verts, m.faces) for m in decode_latents(vae, latents)]
    return meshes, [point_cloud(v, f, points, seed) for v, f in meshes]


def tile(points: torch.Tensor, size: int) -> torch.Tensor:
    """(size, size, 3) uint8 grey depth image of a cloud (white background)."""
    d = depth_image(points, size)[0]
    grey = torch.where(d > 0, 40 + 200 * (1 - d), torch.full_like(d, 255.0))
    return grey.round().to(torch.uint8)[:, :, None].expand(size, size, 3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", type=Path, required=True, help="the training run (config.yaml, generator.pt)")
    ap.add_argument("--weights", type=Path, default=None, help="generator file (default: the run's generator.pt)")
    ap.add_argument("--vae", default=None, help="the VAE to decode with (default: the shipped one)")
    ap.add_argument("--points", type=int, default=2048)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--cfg", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rows", type=int, default=4, help="picture rows per class")
    ap.add_argument("--per-class", type=int, default=None, help="at most this many held-out shapes a class")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    from topomesh.render import png_bytes, side_by_side

    gen, info = load_generator(args.weights or args.run / "generator.pt")
    if gen.image_size is None:
        raise SystemExit(f"{info.path} was trained without image conditioning")
    vae, vinfo = load_autoencoder(args.vae)
    check_vae(info, vae, vinfo.path)
    by_class: dict[str, list[dict]] = {}
    for it in test_items(args.run):
        if it["label"] in gen.classes and len(by_class.get(it["label"], [])) < (args.per_class or math.inf):
            by_class.setdefault(it["label"], []).append(it)
    result, rows = {"classes": {}}, []
    for name, items in by_class.items():
        refs = [it["ref_points"].float() for it in items]
        imgs = depth_images(refs, gen.image_size)
        kw = dict(steps=args.steps, cfg=args.cfg, seed=args.seed)
        img_meshes, with_img = decoded(vae, gen.sample(len(items), name, images=imgs, **kw), args.points, args.seed)
        cls_meshes, class_only = decoded(vae, gen.sample(len(items), name, **kw), args.points, args.seed)
        sets = {tag: evaluate_sets(ms, refs, points=args.points, seed=args.seed)
                for tag, ms in (("image", img_meshes), ("class_only", cls_meshes))}
        cd_img = [chamfer_distance(s, r) if len(s) else math.inf for s, r in zip(with_img, refs, strict=True)]
        cd_cls = [chamfer_distance(s, r) if len(s) else math.inf for s, r in zip(class_only, refs, strict=True)]
        hit_img = pairwise_chamfer(with_img, refs).argmin(dim=1) == torch.arange(len(items))
        hit_cls = pairwise_chamfer(class_only, refs).argmin(dim=1) == torch.arange(len(items))
        m = {"items": len(items), "cd_image": sum(cd_img) / len(items), "cd_class_only": sum(cd_cls) / len(items),
             "image_closer": sum(a < b for a, b in zip(cd_img, cd_cls, strict=True)) / len(items),
             "retrieval_image": float(hit_img.float().mean()), "retrieval_class_only": float(hit_cls.float().mean()),
             "retrieval_chance": 1.0 / len(items),
             **{f"{k}_{tag}": float(sets[tag][k]) for tag in sets for k in ("1nna", "cov")}}
        result["classes"][name] = m
        print(name, json.dumps({k: round(v, 4) for k, v in m.items()}), flush=True)
        for k in range(min(args.rows, len(items))):
            rows.append(side_by_side([tile(refs[k], 96), tile(with_img[k], 96), tile(class_only[k], 96)]))
    cls = list(result["classes"].values())
    n = sum(c["items"] for c in cls)
    result["mean"] = {k: sum(c[k] * c["items"] for c in cls) / n for k in cls[0] if k != "items"}
    result.update(weights=str(info.path), vae=str(vinfo.path), steps=args.steps, cfg=args.cfg, seed=args.seed,
                  points=args.points, items=n)
    print("mean", json.dumps({k: round(v, 4) for k, v in result["mean"].items()}))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "image_conditioning.json").write_text(json.dumps(result, indent=1) + "\n")
    width = max(r.shape[1] for r in rows)
    grid = torch.cat([torch.nn.functional.pad(r, (0, 0, 0, width - r.shape[1]), value=255) for r in rows])
    (args.out / "image_conditioning.png").write_bytes(png_bytes(grid))


if __name__ == "__main__":
    main()
