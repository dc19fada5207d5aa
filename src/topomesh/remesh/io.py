"""Reading input meshes for the remesher (the one place in ``remesh`` that touches files).

``load_mesh(path)`` reads anything trimesh reads (scenes are concatenated into one mesh) and checks
it, raising ``MeshInputError`` naming the file and the reason for: a missing, empty or unreadable
file, a file without triangles, NaN/inf vertices, face indices out of range and a mesh whose faces
all have zero area. Documented repairs: polygons with more than 3 corners are triangulated (by
trimesh, as a fan); vertices are returned unmerged (the remesher welds them); a single triangle or
any open sheet is accepted (the remesher closes it into a thin shell).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from topomesh.remesh.clean import check_arrays
from topomesh.remesh.errors import MeshInputError

__all__ = ["MESH_SUFFIXES", "MeshInputError", "load_mesh"]

# The mesh file types topomesh reads (``load_mesh``) and writes (through trimesh, with the project's
# dependencies; a .gltf gets its buffers in .bin files beside it): the one list that folder scans,
# listings and output checks use.
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def load_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh. Returns verts (V, 3) float64 and faces (F, 3) int64."""
    import trimesh  # heavy import, only where files are read

    p = Path(path)
    if not p.exists():
        raise MeshInputError(f"{p}: file not found")
    if p.is_dir():
        raise MeshInputError(f"{p}: is a directory, not a mesh file")
    if p.stat().st_size == 0:
        raise MeshInputError(f"{p}: empty file")
    try:
        mesh = trimesh.load(str(p), force="mesh", process=False)
    except IndexError as exc:
        raise MeshInputError(f"{p}: face indices out of range ({exc})") from exc
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise MeshInputError(f"{p}: cannot read mesh ({type(exc).__name__}: {exc})") from exc
    verts = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    if verts.shape[0] == 0 or faces.size == 0:
        raise MeshInputError(f"{p}: no triangles found ({verts.shape[0]} vertices, {faces.size // 3} faces); "
                             "the file is empty, not a mesh, or in an unsupported format")
    try:
        v, f = check_arrays(verts, faces.reshape(-1, 3), device="cpu")
        tri = v[f]
        area2 = np.linalg.norm(np.cross((tri[:, 1] - tri[:, 0]).numpy(), (tri[:, 2] - tri[:, 0]).numpy()), axis=1)
        if not bool((area2 > 0).any()):
            raise MeshInputError(f"all {f.shape[0]} faces have zero area (degenerate); there is no surface to remesh")
    except MeshInputError as exc:
        raise MeshInputError(f"{p}: {exc}") from exc
    return v.numpy(), f.numpy()
