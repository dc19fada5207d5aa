"""Mesh -> Topo-Remesh -> encode -> latent -> decode -> mesh, with the shipped (or any) weights.

    model, info = load_autoencoder()                       # the shipped weights, on the CPU
    rec = reconstruct("part.stl", model, info, res=64, metrics=True)
    write_mesh("part_rec.obj", rec); save_latent("part.latent.pt", rec)

The input goes through exactly the pipeline of a training item: ``data.prepare.prepare_item``
remeshes it with the weights' remesher settings and writes its ``.dmc`` record and surface samples
(into a temporary folder), and ``data.datasets.MeshDataset`` turns them into the encoder's points and
normals with the weights' ``data`` settings (``points``, ``num_points``, ``samples``, ``seed``), so a
mesh reconstructed here meets the network as it met its training shapes. The network then decodes
as in validation: the latent mean, its own pruning and topology, 2 triangles per quad; where its
pruning dropped a cell of a crossing edge, ``closing`` adds it so that the output is watertight.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from topomesh.data.collate import collate_meshes
from topomesh.data.datasets import MeshDataset
from topomesh.data.prepare import Item, PrepareSettings, prepare_item
from topomesh.data.prepare_types import samples_at
from topomesh.geometry.dmc_grid import DMCGrid, dmc_grid_from_mesh
from topomesh.metrics import MetricSettings, evaluate
from topomesh.metrics.knn import nearest
from topomesh.metrics.sampling import sample_surface
from topomesh.models.autoencoder import MeshAutoencoder
from topomesh.models.decoder.base import check_keep_logit
from topomesh.models.decoder.output import DecodedShape
from topomesh.models.sparse.tensor import SparseVoxelTensor
from topomesh.pretrained.closing import close_decoded
from topomesh.pretrained.weights import WeightsInfo, resolve_device, torch_load_safe, write_payload
from topomesh.remesh.errors import MeshInputError
from topomesh.remesh.io import MESH_SUFFIXES, load_mesh
from topomesh.remesh.pipeline import Remesher
from topomesh.utils.files import atomic_write

OUTPUT_SUFFIXES = (*MESH_SUFFIXES, ".dmc")
LATENT_FORMAT = "topomesh.latent"
REPORTED_METRICS = ("cd", "cd_l2", "f1", "f1_sharp", "anc")


@dataclass
class Reconstruction:
    """One reconstructed mesh (CPU tensors).

    Attributes:
        verts: (V, 3) float32 in the input's coordinates.  faces: (F, 3) int64, outward oriented.
        dmc: the decoded DMC record, holes closed (grid units + world transform; ``topomesh.codec.encode``
            stores it); ``verts`` and ``faces`` are its mesh (turned back, where ``reconstruct`` had a ``turn``).
        remeshed: the remeshed input record the encoder saw (the training GT of such a shape).
        latent_coords: (N, 3) int64 latent voxels in [0, latent_res).  latent_feats: (N, C) latent means.
        latent_res: resolution of the latent grid.  res: resolution of the input and output grids.
        metrics: CD, CD-L2, F1, F1-Sharp, ANC (and the rest of ``metrics.METRIC_KEYS``) of the
            reconstruction against the input mesh, when asked for; else None. They include the
            remesher's envelope offset (``eps`` voxels outward: at 64³ alone it exceeds the F1
            threshold tau), so ``metrics_remeshed`` is there too:
        metrics_remeshed: the same against the remeshed input, the network's own error (what the
            validation and test metrics of training measure).
        remesh_fidelity: the remeshed input against the input (``metrics.fidelity``), from preparation.
        timings: seconds of ``prepare`` (load, remesh, sample), ``network``, ``close`` (hole closing and
            the record), ``metrics`` and ``total``.
        open_edges: crossing edges of the decoder's own mesh that lacked a cell (its holes).
        added_voxels: voxels ``closing`` added to close them (0 without closing).
        encoder_points: surface samples the encoder read.
        turn: the (x, y, z) degrees the input was turned by (None: as it lies).
        pose_scores: ``reconstruct_best_pose``'s poses, each ``{"turn", "chamfer"}`` (empty otherwise).
    """

    verts: torch.Tensor
    faces: torch.Tensor
    dmc: DMCGrid
    remeshed: DMCGrid
    latent_coords: torch.Tensor
    latent_feats: torch.Tensor
    latent_res: int
    res: int
    metrics: dict | None = None
    metrics_remeshed: dict | None = None
    remesh_fidelity: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    open_edges: int = 0
    added_voxels: int = 0
    encoder_points: int = 0
    turn: list[float] | None = None
    pose_scores: list[dict] = field(default_factory=list)

    @property
    def is_empty(self) -> bool:
        return self.faces.shape[0] == 0


def prepare_settings(info: WeightsInfo, res: int, device: str | torch.device = "cpu",
                     samples: int | None = None) -> PrepareSettings:
    """How an input is remeshed and sampled for these weights at ``res`` (remesh on ``device``):
    ``samples`` surface samples (default: ``default_samples``)."""
    if samples is not None and (isinstance(samples, bool) or int(samples) != samples or samples < 1):
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    remesher = Remesher(res=res, device=str(device), **info.remesher)
    return PrepareSettings.from_remesher(remesher, res=res, samples=int(samples or default_samples(info, res)),
                                         seed=int(info.data["seed"]))


def default_samples(info: WeightsInfo, res: int) -> int:
    """The surface samples the weights' encoder reads at ``res``: their ``data.samples``, scaled above
    ``data.samples_res`` where the weights name one (``data.prepare_types.samples_at``)."""
    data = info.data
    return samples_at(int(data["samples"]), int(res), data.get("samples_res"))


def prepare_input(path, info: WeightsInfo, res: int, device: str | torch.device = "cpu", samples: int | None = None):
    """The encoder's input for the mesh file ``path`` at ``res``, as a training item gets it
    (with ``samples`` surface samples instead of the weights' where given).

    Returns:
        (sample, record): the ``collate.MeshSample`` (CPU) and the preparation's manifest record.
    Raises:
        MeshInputError (a ValueError) for an unusable mesh; ValueError for a failing remesh.
    """
    path = Path(path)
    settings = prepare_settings(info, res, device, samples)
    data = info.data
    with tempfile.TemporaryDirectory(prefix="topomesh-reconstruct-") as tmp:
        rec = prepare_item(Item(id="input", source=str(path)), tmp, settings)
        if rec.pop("failed", False):
            cls = MeshInputError if rec.get("error") == "MeshInputError" else ValueError
            raise cls(rec["reason"])
        ds = MeshDataset(tmp, [rec], points=data["points"], num_points=data["num_points"],
                         eval_points=int(data["eval_points"]), seed=int(data["seed"]), cache=False)
        sample = ds.load(0)
    return sample, rec


def decoded_record(shape: DecodedShape, close: bool = True) -> tuple[DMCGrid, int, int]:
    """The DMC record (grid units) of a decoded shape, its holes closed unless ``close`` is False;
    with the decoder's open edges and the voxels added to close them."""
    open_edges = shape.mesh.topology.num_open_edges
    if close:
        record, added = close_decoded(shape.grid, shape.occ, shape.mesh)
        return record, open_edges, added
    return dmc_grid_from_mesh(shape.mesh), open_edges, 0


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def turn_matrix(degrees: Sequence[float]) -> np.ndarray:
    """(3, 3) rotation by ``degrees`` about x, then y, then z (float64)."""
    if len(degrees) != 3 or not all(np.isfinite(float(d)) for d in degrees):
        raise ValueError(f"turn must be three finite angles in degrees (about x, y, z), got {list(degrees)}")
    cx, cy, cz = np.cos(np.radians(np.asarray(degrees, dtype=np.float64)))
    sx, sy, sz = np.sin(np.radians(np.asarray(degrees, dtype=np.float64)))
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _turned_input(verts: np.ndarray, faces: np.ndarray, rot: np.ndarray, folder: Path) -> tuple[Path, np.ndarray]:
    """The input turned by ``rot`` about its bounding-box centre, as a PLY file in ``folder``, and that centre."""
    import trimesh

    centre = 0.5 * (verts.min(0) + verts.max(0))
    path = folder / "turned.ply"
    trimesh.Trimesh((verts - centre) @ rot.T + centre, faces, process=False).export(str(path))
    return path, centre


@torch.no_grad()
def reconstruct(path, model: MeshAutoencoder, info: WeightsInfo, res: int | None = None, device=None,
                metrics: bool = False, close: bool = True, samples: int | None = None,
                turn: Sequence[float] | None = None, keep_logit: float | None = None) -> Reconstruction:
    """Reconstruct the mesh file ``path`` through ``model`` (module docstring).

    Args:
        res: grid resolution, one of ``info.resolutions`` (default ``info.default_res``).
        device: where the remesh and the network run (default: the model's device; the model is moved there).
        metrics: also measure the reconstruction against the input mesh with the weights' metric settings.
        close: close the holes where the decoder pruned a cell of a crossing edge (``closing``), so the
            output is watertight; False keeps the decoder's mesh as it is.
        samples: surface samples the encoder reads (default: ``default_samples``, the training count,
            scaled up on grids finer than the weights' ``data.samples_res``).
        turn: (x, y, z) degrees: reconstruct the input turned by this rotation about its bounding-box
            centre and turn the output mesh back (``verts``; ``dmc``, ``remeshed`` and the latent stay on
            the turned grid). For weights trained only on turned parts (the shipped ones), which score
            flat faces on the axis planes, as most CAD files have them, much lower (docs/results.md).
        keep_logit: the decoder's pruning threshold for this call (``FlexiDecoderBase``; default: the
            model's own ``decoder.keep_logit``); lower keeps more voxels.
    Raises:
        MeshInputError for an unusable mesh; ValueError for a bad res or device. A network that decodes
        no surface gives an empty mesh (``Reconstruction.is_empty``), not an error.
    """
    res = info.check_res(res)
    model_dev = next(model.parameters()).device
    dev = model_dev if device is None else resolve_device(device)
    if dev != model_dev:
        model = model.to(dev)
    model.encoder.check_res(res)
    t0 = time.perf_counter()
    in_verts, in_faces = load_mesh(path)  # a clear MeshInputError before anything heavy
    rot = None if turn is None else turn_matrix(turn)
    if rot is None:
        sample, rec = prepare_input(path, info, res, dev, samples)
    else:
        with tempfile.TemporaryDirectory(prefix="topomesh-turn-") as tmp:
            turned, centre = _turned_input(np.asarray(in_verts, dtype=np.float64), np.asarray(in_faces), rot, Path(tmp))
            sample, rec = prepare_input(turned, info, res, dev, samples)
    t1 = time.perf_counter()
    batch = collate_meshes([sample]).to(dev)
    was_training, was_keep = model.training, model.decoder.keep_logit
    model.eval()
    if keep_logit is not None:
        model.decoder.keep_logit = check_keep_logit(keep_logit)
    try:
        out = model(batch.points, batch.normals, batch.batch, sample=False, training_mesh=False, res=res)
    finally:
        model.train(was_training)
        model.decoder.keep_logit = was_keep
    _sync(dev)
    t2 = time.perf_counter()
    shape = out.decoded.shapes[0]
    gt = sample.gt
    record, open_edges, added = decoded_record(shape, close)
    dmc = replace(record, origin=gt.origin, voxel_size=gt.voxel_size).to("cpu")
    t3 = time.perf_counter()
    mesh = dmc.to_mesh()  # may be empty (an untrained network): metrics then give their worst values
    verts_grid = gt.to_world(mesh.verts.double())  # the remeshed input's frame (turned, with ``turn``)
    verts = verts_grid.float() if rot is None else \
        ((verts_grid - torch.from_numpy(centre)) @ torch.from_numpy(rot) + torch.from_numpy(centre)).float()
    faces = mesh.faces
    z = out.latent.z
    result = Reconstruction(verts=verts, faces=faces, dmc=dmc, remeshed=gt, latent_coords=z.coords[:, 1:].cpu(),
                            latent_feats=out.latent.mean.float().cpu(), latent_res=z.res, res=res,
                            remesh_fidelity=dict(rec.get("metrics", {})), open_edges=open_edges,
                            added_voxels=added, encoder_points=int(sample.points.shape[0]))
    result.turn = None if turn is None else [float(d) for d in turn]
    result.timings = {"prepare": t1 - t0, "network": t2 - t1, "close": t3 - t2}
    if metrics:
        measure(result, in_verts, in_faces, info)
    result.timings["total"] = time.perf_counter() - t0
    return result


def measure(result: Reconstruction, in_verts, in_faces, info: WeightsInfo) -> None:
    """Fill ``result.metrics`` (against the input mesh ``in_verts`` (V, 3), ``in_faces`` (F, 3)) and
    ``metrics_remeshed`` (against the remeshed input, in its grid's frame) with the weights' metric
    settings, and ``timings["metrics"]``."""
    t0 = time.perf_counter()
    settings = MetricSettings(**info.metrics)
    m = evaluate(result.verts.double(), result.faces, torch.from_numpy(np.asarray(in_verts, dtype=np.float64)),
                 torch.from_numpy(np.asarray(in_faces, dtype=np.int64)), settings)
    result.metrics = {k: float(v) for k, v in m.items()}
    gm = result.remeshed.to_mesh(world=True)
    mesh = result.dmc.to_mesh()
    m = evaluate(result.remeshed.to_world(mesh.verts.double()).cpu(), mesh.faces, gm.verts.double().cpu(),
                 gm.faces.cpu(), settings)
    result.metrics_remeshed = {k: float(v) for k, v in m.items()}
    result.timings["metrics"] = time.perf_counter() - t0


# The turns ``reconstruct_best_pose`` tries, in order: the input as it lies, then fixed turns away from
# the axis planes (the first is the one docs/results.md measures ``--turn`` with), then more of them.
POSE_TURNS: tuple[tuple[float, float, float] | None, ...] = (
    None, (17.0, 23.0, 11.0), (-31.0, 13.0, 43.0), (41.0, -29.0, 7.0), (11.0, 47.0, -19.0),
    (-23.0, -37.0, 29.0), (53.0, 19.0, -41.0), (29.0, -11.0, -53.0))


def input_chamfer(verts: torch.Tensor, faces: torch.Tensor, in_verts: torch.Tensor, in_faces: torch.Tensor,
                  points: int = 10000, seed: int = 0) -> float:
    """Symmetric Chamfer distance (mean of the two directions' mean nearest distances, in the meshes'
    units) between two meshes (V, 3) / (F, 3), from ``points`` surface samples of each: how
    ``reconstruct_best_pose`` ranks poses. inf for an empty first mesh."""
    pred = sample_surface(verts.double(), faces, points, seed)
    if len(pred) == 0:
        return float("inf")
    ref = sample_surface(in_verts.double(), in_faces, points, seed)
    d_pred, _ = nearest(pred.points, ref.points)
    d_ref, _ = nearest(ref.points, pred.points)
    return 0.5 * float(d_pred.mean() + d_ref.mean())


def _check_poses(poses) -> int:
    if isinstance(poses, bool) or int(poses) != poses or not 1 <= poses <= len(POSE_TURNS):
        raise ValueError(f"poses must be an integer from 1 to {len(POSE_TURNS)}, got {poses!r}")
    return int(poses)


@torch.no_grad()
def reconstruct_poses(path, model: MeshAutoencoder, info: WeightsInfo, poses: int,
                      **kwargs) -> list[tuple[Reconstruction, float]]:
    """``reconstruct`` under each of the first ``poses`` turns of ``POSE_TURNS``: each reconstruction
    (``turn`` set) with its ``input_chamfer`` to the input (inf for an empty one). ``kwargs`` go to
    ``reconstruct`` (``turn`` is this function's to set).

    Raises:
        ValueError unless 1 <= poses <= len(POSE_TURNS), or for ``turn`` in kwargs; as ``reconstruct``.
    """
    poses = _check_poses(poses)
    if "turn" in kwargs:
        raise ValueError("the pose search chooses the turn itself: pass turn to reconstruct instead")
    in_verts, in_faces = load_mesh(path)
    iv = torch.from_numpy(np.asarray(in_verts, dtype=np.float64))
    fi = torch.from_numpy(np.asarray(in_faces, dtype=np.int64))
    out = []
    for turn in POSE_TURNS[:poses]:
        rec = reconstruct(path, model, info, turn=turn, **kwargs)
        out.append((rec, input_chamfer(rec.verts, rec.faces, iv, fi) if not rec.is_empty else float("inf")))
    return out


@torch.no_grad()
def reconstruct_best_pose(path, model: MeshAutoencoder, info: WeightsInfo, poses: int, metrics: bool = False,
                          **kwargs) -> Reconstruction:
    """Of ``reconstruct_poses``, the reconstruction whose mesh (turned back) is closest to the input
    (``input_chamfer``): a test-time search over poses for weights that reconstruct some poses better
    than others. ``poses`` times the time of one reconstruction. ``result.turn`` is the chosen turn
    (None: as it lies) and ``result.pose_scores`` lists each pose's turn and Chamfer distance;
    ``metrics`` are measured for the chosen one. ``kwargs`` go to ``reconstruct``.

    Raises:
        as ``reconstruct_poses``.
    """
    t0 = time.perf_counter()
    cands = reconstruct_poses(path, model, info, poses, **kwargs)
    result = min(cands, key=lambda c: c[1])[0]
    result.pose_scores = [{"turn": rec.turn, "chamfer": cd if np.isfinite(cd) else None} for rec, cd in cands]
    if metrics:
        in_verts, in_faces = load_mesh(path)
        measure(result, in_verts, in_faces, info)
    result.timings["total"] = time.perf_counter() - t0
    return result


def check_output_suffix(path) -> str:
    """The lower-case suffix of an output path if this module writes it, else ValueError."""
    suffix = Path(path).suffix.lower()
    if suffix not in OUTPUT_SUFFIXES:
        raise ValueError(f"unsupported output format {suffix or '(none)'!r} for {path}; use one of "
                         f"{list(OUTPUT_SUFFIXES)}")
    return suffix


def write_mesh(path, rec: Reconstruction) -> None:
    """Write the reconstruction: a mesh file by suffix (trimesh), or the DMC record for ``.dmc``."""
    path = Path(path)
    suffix = check_output_suffix(path)
    if suffix == ".dmc":
        from topomesh import codec

        atomic_write(path, codec.encode(rec.dmc))
        return
    import trimesh

    tm = trimesh.Trimesh(rec.verts.double().numpy(), rec.faces.numpy(), process=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    tm.export(str(path))


def save_latent(path, rec: Reconstruction) -> int:
    """Save the sparse latent with ``torch.save`` of plain tensors: coords (N, 3) int64, feats (N, C)
    float32 (the latent means), the latent and output resolutions and the world transform. Returns bytes."""
    payload = {"format": LATENT_FORMAT, "coords": rec.latent_coords.clone(), "feats": rec.latent_feats.clone(),
               "latent_res": int(rec.latent_res), "res": int(rec.res),
               "origin": [float(x) for x in rec.dmc.origin], "voxel_size": float(rec.dmc.voxel_size)}
    return write_payload(path, payload)


def load_latent(path) -> dict:
    """A latent saved by ``save_latent`` (read with ``weights_only=True``); ValueError if it is not one."""
    obj = torch_load_safe(path)
    if not isinstance(obj, dict) or obj.get("format") != LATENT_FORMAT:
        raise ValueError(f"{path}: not a topomesh latent file")
    return obj


@torch.no_grad()
def decode_latent(model: MeshAutoencoder, latent: dict, close: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """Decode a ``load_latent`` dict as ``reconstruct`` decodes (holes closed unless ``close`` is False):
    (V, 3) float32 verts in the input's coordinates and (F, 3) faces, on the CPU."""
    dev = next(model.parameters()).device
    coords = latent["coords"].to(dev)
    coords4 = torch.cat((torch.zeros_like(coords[:, :1]), coords), dim=1)
    z = SparseVoxelTensor(coords4, latent["feats"].to(dev, torch.float32), int(latent["latent_res"]), 1)
    was_training = model.training
    model.eval()
    try:
        shape = model.decoder(z, training_mesh=False).shapes[0]
    finally:
        model.train(was_training)
    record, _, _ = decoded_record(shape, close)
    mesh = record.to("cpu").to_mesh()
    origin = torch.tensor(latent["origin"], dtype=torch.float64)
    verts = (origin + mesh.verts.double() * float(latent["voxel_size"])).float()
    return verts, mesh.faces
