"""One procedural CAD item of every kind, ray-cast and shaded, in a labelled grid (PNG).

    python scripts/render_cad_families.py                          # -> docs/cad_families.png
    python scripts/render_cad_families.py --round 3 --size 160 --out /tmp/cad_round3.png

Tile ``k`` shows item ``k + round * len(KINDS)`` of the seed, i.e. the item a data set of that seed
really contains for kind ``k`` (kinds cycle with the item index). The caption is the item's class
label read back from its name with ``family_of``.
"""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import torch

from topomesh.data.procedural import KINDS, cad_shape, family_of
from topomesh.render import frame_mesh, render_mesh

REPO = Path(__file__).resolve().parents[1]


def tile(index: int, seed: int, size: int) -> tuple[str, torch.Tensor]:
    name, v, f = cad_shape(index, seed)
    verts, faces = torch.from_numpy(v).float(), torch.from_numpy(f)
    cam = frame_mesh(verts, width=size, height=size, margin=1.0)
    return name, render_mesh(verts, faces, cam).image


def grid(tiles: list[tuple[str, torch.Tensor]], cols: int, label_h: int = 16, gap: int = 4) -> bytes:
    """Tiles in rows of ``cols``, each captioned underneath; PNG bytes (PIL, palette-quantised to stay small)."""
    from PIL import Image, ImageDraw

    size = tiles[0][1].shape[0]
    rows = (len(tiles) + cols - 1) // cols
    canvas = Image.new("RGB", (cols * (size + gap) + gap, rows * (size + label_h + gap) + gap), "white")
    draw = ImageDraw.Draw(canvas)
    for k, (name, img) in enumerate(tiles):
        x, y = gap + (k % cols) * (size + gap), gap + (k // cols) * (size + label_h + gap)
        canvas.paste(Image.fromarray(img.cpu().numpy()), (x, y))
        label = f"{family_of(name)} (#{int(name.split('_', 1)[0])})"
        w = draw.textlength(label)
        draw.text((x + (size - w) / 2, y + size + 2), label, fill=(0, 0, 0))
    buf = io.BytesIO()
    canvas.quantize(colors=64, method=Image.Quantize.MEDIANCUT).save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--round", type=int, default=0, help="which item of each kind: index = kind + round * kinds")
    ap.add_argument("--size", type=int, default=200, help="tile size in pixels")
    ap.add_argument("--cols", type=int, default=8)
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "cad_families.png")
    a = ap.parse_args(argv)
    if a.round < 0 or a.size < 16 or a.cols < 1:
        ap.error("--round must be >= 0, --size >= 16 and --cols >= 1")
    tiles = [tile(k + a.round * len(KINDS), a.seed, a.size) for k in range(len(KINDS))]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_bytes(grid(tiles, a.cols))
    print(f"{len(tiles)} kinds -> {a.out} ({a.out.stat().st_size / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
