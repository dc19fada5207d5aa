"""The geometry demo: every built-in analytic shape (``geometry.shapes``) extracted from its sparse
surface band with FlexiCubes placement and, for comparison, with QEF placement on exact Hermite data
(sharp corners); each mesh checked (watertight, edge-manifold, oriented, Euler characteristic) and
written as OBJ, with ``summary.json``, ``summary.md`` and ``shapes.png``."""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from topomesh.geometry import mesh_ops, shapes
from topomesh.geometry.dmc import dmc_topology
from topomesh.geometry.flexicubes import DMCMesh, assemble_mesh, flexicubes
from topomesh.geometry.grid import SparseGrid
from topomesh.geometry.qef import bisect_crossings, field_normals, solve_qef


def qef_mesh(grid: SparseGrid, field) -> DMCMesh:
    """DMC mesh of the signed ``field`` (grid units -> values, < 0 inside) with QEF vertices from
    bisected crossings and field gradients (grid units)."""
    topo = dmc_topology(grid, field(grid.corners.double()) < 0)
    vert, points = bisect_crossings(topo, field)
    lo = grid.coords[topo.vert_voxel].double()
    verts = solve_qef(points, field_normals(field, points), vert, topo.num_verts, lo=lo, hi=lo + 1)
    return assemble_mesh(topo, verts, torch.zeros(topo.num_verts, dtype=verts.dtype), training=False)


def summarize(name: str, method: str, mesh: DMCMesh, res: int, seconds: float) -> dict:
    """One summary row: counts, the mesh checks, the expected Euler characteristic, area and volume in
    the shape's world frame."""
    stats = mesh_ops.edge_stats(mesh.faces)
    verts = shapes.grid_to_world(mesh.verts.double(), res)
    return {
        "shape": name, "method": method, "res": res, "verts": mesh.verts.shape[0], "faces": mesh.faces.shape[0],
        "watertight": stats.watertight, "edge_manifold": stats.edge_manifold, "oriented": stats.consistent,
        "euler": mesh_ops.euler_characteristic(mesh.verts.shape[0], mesh.faces), "expected_euler": shapes.EULER[name],
        "area": float(mesh_ops.surface_area(verts, mesh.faces)),
        "volume": float(mesh_ops.signed_volume(verts, mesh.faces)),
        "seconds": seconds,
    }


def passed(row: dict) -> bool:
    """The row's mesh is watertight, edge-manifold and has its shape's Euler characteristic."""
    return bool(row["watertight"] and row["edge_manifold"] and row["euler"] == row["expected_euler"])


def save_picture(meshes: dict[str, DMCMesh], res: int, path: Path) -> None:
    """One shaded 3D panel per mesh (title -> mesh in grid units at ``res``), matplotlib, PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(4 * len(meshes), 4))
    light = np.array([0.4, 0.5, 0.75])
    for i, (title, mesh) in enumerate(meshes.items()):
        ax = fig.add_subplot(1, len(meshes), i + 1, projection="3d")
        v = shapes.grid_to_world(mesh.verts.double(), res).numpy()
        f = mesh.faces.numpy()
        n = mesh_ops.face_normals(torch.from_numpy(v), mesh.faces).numpy()
        shade = 0.25 + 0.75 * np.clip(n @ (light / np.linalg.norm(light)), 0, 1)
        ax.add_collection3d(Poly3DCollection(v[f], facecolors=plt.cm.Greys(0.3 + 0.6 * shade), edgecolor="none"))
        ax.set_xlim(-1, 1), ax.set_ylim(-1, 1), ax.set_zlim(-1, 1)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cpu(mesh: DMCMesh) -> DMCMesh:
    return replace(mesh, verts=mesh.verts.detach().cpu(), faces=mesh.faces.cpu())


def _write_obj(mesh: DMCMesh, res: int, path: Path) -> None:
    import trimesh

    trimesh.Trimesh(shapes.grid_to_world(mesh.verts, res).numpy(), mesh.faces.numpy(), process=False).export(path)


def summary_markdown(rows: list[dict], res: int) -> str:
    lines = [f"# Geometry demo at res {res}", "", "| shape | method | verts | faces | watertight | manifold | "
             "euler (expected) | area | seconds |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['shape']} | {r['method']} | {r['verts']} | {r['faces']} | {r['watertight']} | "
                     f"{r['edge_manifold']} | {r['euler']} ({r['expected_euler']}) | {r['area']:.4f} | "
                     f"{r['seconds']:.3f} |")
    lines += ["", f"Sphere area reference 4πr² = {4 * math.pi * 0.36:.4f}.", "", "![shapes](shapes.png)", ""]
    return "\n".join(lines)


def write_shape_demo(out: Path, res: int, device: torch.device) -> list[dict]:
    """Extract, check and write every built-in shape into ``out`` (created); returns the summary rows."""
    out.mkdir(parents=True, exist_ok=True)
    rows, pictures = [], {}
    for name, sdf in shapes.SHAPES.items():
        t0 = time.perf_counter()
        grid = SparseGrid.from_coords(shapes.band_coords(sdf, res, width=1.0, device=device), res)
        mesh = _cpu(flexicubes(grid, shapes.sample_corners(grid, sdf, torch.float64)))
        rows.append(summarize(name, "flexicubes", mesh, res, time.perf_counter() - t0))
        pictures[f"{name} (FlexiCubes)"] = mesh
        _write_obj(mesh, res, out / f"{name}_flexicubes.obj")
        t0 = time.perf_counter()

        def field(p, sdf=sdf):
            return sdf(shapes.grid_to_world(p, res))

        qmesh = _cpu(qef_mesh(grid, field))
        rows.append(summarize(name, "qef", qmesh, res, time.perf_counter() - t0))
        _write_obj(qmesh, res, out / f"{name}_qef.obj")
        if name == "box":
            pictures["box (QEF)"] = qmesh
    save_picture(pictures, res, out / "shapes.png")
    (out / "summary.json").write_text(json.dumps(rows, indent=2))
    (out / "summary.md").write_text(summary_markdown(rows, res))
    return rows
