"""Dihedral-angle histograms of the input vs the L∞ and L2 remeshings (PNG).

    python scripts/remesh_histogram.py                       # featuretype + fandisk at res 128
    python scripts/remesh_histogram.py --res 64 --meshes fandisk.obj --out docs/remesh_dihedral.png
    python scripts/remesh_histogram.py --render docs/remesh_render.png --render-res 48   # shaded views too

Sharp CAD edges show up as a peak near 90°; the L∞ envelope keeps it, the L2 envelope rounds it
into a spread of smaller angles. Counts are weighted by edge length so that the three meshes
(very different tessellations) compare by length of feature, not by number of edges.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch

from topomesh.metrics import edge_angles as metric_edge_angles
from topomesh.remesh.io import load_mesh
from topomesh.remesh.pipeline import remesh

REPO = Path(__file__).resolve().parents[1]


def edge_angles(verts: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dihedral angles (deg) and lengths of the edges shared by two faces, after welding (STL seams)."""
    ea = metric_edge_angles(torch.as_tensor(np.asarray(verts), dtype=torch.float64),
                            torch.as_tensor(np.asarray(faces), dtype=torch.long))
    two = ea.face_count == 2
    e = ea.edges[two]
    return ea.angles[two].numpy(), (ea.verts[e[:, 0]] - ea.verts[e[:, 1]]).norm(dim=1).numpy()


def render(path: Path, meshes: dict[str, tuple[np.ndarray, np.ndarray]], title: str) -> None:
    """Flat-shaded views of several meshes side by side (matplotlib, no OpenGL)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(5 * len(meshes), 5))
    light = np.array([0.4, -0.5, 0.75]) / np.linalg.norm([0.4, -0.5, 0.75])
    for k, (label, (v, f)) in enumerate(meshes.items()):
        ax = fig.add_subplot(1, len(meshes), k + 1, projection="3d")
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        shade = 0.25 + 0.75 * np.clip(n @ light, 0, 1)
        ax.add_collection3d(Poly3DCollection(tri, facecolors=plt.cm.Greys(0.2 + 0.7 * shade), edgecolor="none"))
        lo, hi = v.min(0), v.max(0)
        c, r = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r))
        ax.view_init(elev=25, azim=-60)
        ax.set_axis_off()
        ax.set_title(f"{label} ({len(f)} triangles)")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", nargs="+", default=["featuretype.stl", "fandisk.obj"])
    ap.add_argument("--mesh-dir", type=Path, default=REPO.parent / "shared" / "meshes")
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "remesh_dihedral.png")
    ap.add_argument("--render", type=Path, default=None, help="also write shaded views of the first mesh here")
    ap.add_argument("--render-res", type=int, default=48, help="resolution of the rendered remeshings")
    args = ap.parse_args(argv)
    if args.render is not None:
        v, f = load_mesh(args.mesh_dir / args.meshes[0])
        views = {"input": (v, f)}
        for distance in ("linf", "l2"):
            mesh = remesh(v, f, res=args.render_res, distance=distance, device=args.device,
                          surface="envelope").dmc.to_mesh(world=True)
            views[distance] = (mesh.verts.double().cpu().numpy(), mesh.faces.cpu().numpy())
        render(args.render, views, f"{args.meshes[0]}: Topo-Remesh at res {args.render_res}")

    bins = np.arange(5, 181, 5)  # skip the flat 0-5° bin that dominates every mesh
    fig, axes = plt.subplots(1, len(args.meshes), figsize=(6 * len(args.meshes), 4), squeeze=False)
    for ax, name in zip(axes[0], args.meshes, strict=True):
        v, f = load_mesh(args.mesh_dir / name)
        curves = {"input": (v, f)}
        for distance in ("linf", "l2"):
            mesh = remesh(v, f, res=args.res, distance=distance, device=args.device,
                          surface="envelope").dmc.to_mesh(world=True)
            curves[distance] = (mesh.verts.double().cpu().numpy(), mesh.faces.cpu().numpy())
        for label, (cv, cf) in curves.items():
            ang, length = edge_angles(cv, cf)
            hist, _ = np.histogram(ang, bins=bins, weights=length)
            total = length.sum()
            frac = float(length[ang >= 60].sum() / total)
            ax.step(bins[:-1], hist / total, where="post", label=f"{label} (≥60°: {100 * frac:.1f}% of length)")
            print(f"{name} {label}: {100 * frac:.2f}% of edge length at dihedral >= 60°")
        ax.set_yscale("log")
        ax.set_xlabel("dihedral angle (degrees)")
        ax.set_ylabel("fraction of edge length")
        ax.set_title(f"{name}, res {args.res}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
