"""What a preparation worker does with one item: remesh it with the settings' ``Remesher``, write
its ``.dmc`` record and surface samples, and return its manifest record (layout in ``manifest``).

Runs in the parent (``workers=0``), a process-pool worker or a Ray task (``backends``); the parent
alone writes the manifest.
"""

from __future__ import annotations

import time
import traceback
from dataclasses import asdict
from pathlib import Path

from topomesh.data import manifest as mf
from topomesh.data.prepare_types import Item, PrepareSettings
from topomesh.utils.files import atomic_write, sha256_bytes, sha256_file


def prepare_item(item: Item, out: str, settings: PrepareSettings) -> dict:
    """Remesh one item and write its outputs; returns its manifest record, or a failure record
    (``{"failed": True, ...}``) for any error."""
    t0 = time.perf_counter()
    try:
        return _prepare_item(item, Path(out), settings, t0)
    except Exception as exc:  # every failure is recorded, none stops the run
        return {"failed": True, "id": item.id, "source": item.source, "error": type(exc).__name__,
                "reason": str(exc) or type(exc).__name__, "trace": traceback.format_exc(limit=3)[-2000:],
                "seconds": time.perf_counter() - t0}


def _prepare_item(item: Item, out: Path, settings: PrepareSettings, t0: float) -> dict:
    import io

    import numpy as np

    from topomesh import codec
    from topomesh.metrics.fidelity import fidelity
    from topomesh.metrics.sampling import sample_surface
    from topomesh.remesh.io import load_mesh

    src = Path(item.source)
    source_sha = sha256_file(src) if src.is_file() else None
    verts, faces = load_mesh(src)
    t_load = time.perf_counter()
    result = settings.make_remesher()(verts, faces)  # every remesher setting, at settings.res
    dmc = result.dmc.to("cpu")
    t_remesh = time.perf_counter()
    blob = codec.encode(dmc)
    mesh = dmc.to_mesh(world=True)
    mv, mfaces = mesh.verts.double(), mesh.faces
    samples = sample_surface(mv, mfaces, settings.samples, settings.seed)
    buf = io.BytesIO()
    np.savez(buf, points=samples.points.numpy().astype(np.float32),
             normals=samples.normals.numpy().astype(np.float32))
    npz = buf.getvalue()
    fid = fidelity(np.asarray(verts), np.asarray(faces), mv.numpy(), mfaces.numpy(), n=min(settings.samples, 20000),
                   seed=settings.seed)
    rel_dmc, rel_npz = f"{mf.ITEMS}/{item.id}.dmc", f"{mf.ITEMS}/{item.id}.npz"
    atomic_write(out / rel_dmc, blob)
    atomic_write(out / rel_npz, npz)
    t_end = time.perf_counter()
    return {
        "id": item.id, "source": item.source, "source_sha256": source_sha,
        "dmc": rel_dmc, "dmc_sha256": sha256_bytes(blob), "dmc_bytes": len(blob),
        "samples": rel_npz, "samples_sha256": sha256_bytes(npz), "samples_bytes": len(npz),
        "res": settings.res, "remesh": settings.remesh_kwargs(),
        "voxels": dmc.num_voxels, "verts": int(mv.shape[0]), "faces": int(mfaces.shape[0]),
        "input_verts": len(verts), "input_faces": len(faces),
        "timings": {"load": t_load - t0, "remesh": t_remesh - t_load, "write": t_end - t_remesh,
                    "total": t_end - t0, "stages": result.timings},
        "metrics": {k: float(v) for k, v in asdict(fid).items()},
    }
