"""The report's pictures: per-mesh metric bar charts, dihedral-angle histograms (matplotlib, Agg) and
GT | prediction renders through one camera (the warp ray caster of ``topomesh.render``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from topomesh.metrics import gt_bbox_transform
from topomesh.render import frame_mesh, render_mesh, side_by_side

PLOT_KEYS = (("cd", "CD (lower is better)"), ("f1", "F1"), ("f1_sharp", "F1-Sharp"), ("anc", "ANC"))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    return plt


def bar_chart(path: Path, names: list[str], series: dict[str, list[dict]], keys=PLOT_KEYS, title: str = "") -> None:
    """One panel per metric of ``keys`` ((key, label) pairs), one bar group per mesh of ``names``, one bar
    per series (its rows: one dict per mesh, in the order of ``names``); None / NaN bars are left out."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(keys), 1, figsize=(max(6.0, 0.3 * len(names) * max(1, len(series))), 2.3 * len(keys)),
                             sharex=True, squeeze=False)
    x = np.arange(len(names))
    width = 0.8 / max(1, len(series))
    for ax, (key, label) in zip(axes[:, 0], keys, strict=True):
        for j, (sname, rows) in enumerate(series.items()):
            vals = np.array([r[key] if r[key] is not None else np.nan for r in rows], dtype=float)
            ax.bar(x + (j - (len(series) - 1) / 2) * width, vals, width, label=sname)
        ax.set_ylabel(label, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=7, ncol=max(1, len(series)))
    axes[-1, 0].set_xticks(x, names, rotation=60, ha="right", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def dihedral_histograms(path: Path, names: list[str], angles: list[dict[str, np.ndarray]], sharp_angle: float,
                        title: str = "") -> None:
    """Small multiples: per mesh, the density of edge angles (degrees between adjacent face normals, 0 = flat)
    of each labelled mesh (``angles[k]``: label -> angles of mesh ``names[k]``), log scale, with the sharp
    threshold marked."""
    plt = _pyplot()
    n = len(names)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.2 * rows), squeeze=False)
    bins = np.linspace(0, 180, 37)
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.axis("off")
            continue
        for j, (label, a) in enumerate(angles[k].items()):
            a = a[np.isfinite(a)]
            if a.size:
                ax.hist(a, bins=bins, density=True, histtype="step", linewidth=2.2 - 0.8 * min(j, 1),
                        linestyle="-" if j == 0 else "--", label=label)
        ax.axvline(sharp_angle, color="k", linestyle=":", linewidth=0.8)
        ax.set_yscale("log")
        ax.set_title(names[k], fontsize=8)
        ax.tick_params(which="both", labelsize=6)
        if k == 0:
            ax.legend(fontsize=6)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.supxlabel("angle between adjacent face normals (degrees)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def normalised(v: torch.Tensor, gt_v: torch.Tensor, gt_f: torch.Tensor) -> torch.Tensor:
    """Vertices (V, 3) in the metrics' frame of the GT mesh (its bounding box centred, longest side [-1, 1]),
    float64."""
    c, k = gt_bbox_transform(gt_v.double(), gt_f)
    return (v.double() - c) * k


def render_pair(gt: tuple[torch.Tensor, torch.Tensor], others: list[tuple[torch.Tensor, torch.Tensor]],
                size: int = 256) -> torch.Tensor:
    """GT | other meshes side by side, shaded, all through the camera that frames the GT; an image tensor."""
    cam = frame_mesh(gt[0].float(), width=size, height=size)
    imgs = [render_mesh(v.float(), f, cam).image for v, f in [gt, *others]]
    return side_by_side(imgs, gap=6)
