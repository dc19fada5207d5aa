"""The latent cache: a prepared data set encoded once by a Topo-VAE, the generator's training data.

    folder = latent_cache_dir(cache_dir, cache_identity(latent_space_digest(vae), prepared_root, settings))
    encode_items(vae, prepared_root, records, folder, EncodeSettings(points="samples"), progress=True)
    item = read_item(folder, "cad/0012_spur_gear")

Each prepared item is encoded as a training item is (``data.datasets.MeshDataset``: the same encoder
points and normals), and its latent mean is kept: coords (N, 3) at the latent resolution and
feats (N, C). With it go the item's class label, a point cloud of its remeshed (ground-truth) surface
in the grid frame mapped to [-1, 1]³ (the reference shape of the generation metrics) and that
surface's sharp-edge fraction.

Items are written one file each, atomically (``torch.save`` of plain tensors, read back with
``weights_only=True``), so an interrupted run resumes where it stopped: items whose file exists
are skipped. The folder is keyed by the VAE's latent side (the sha256 of its encoder's and latent
head's state) and every setting that changes the latents or the references (the prepared folder's
settings, the encoder input, the reference point count); ``settings.json`` in it records them.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from topomesh.data import manifest as mf
from topomesh.data.collate import collate_meshes
from topomesh.data.datasets import MeshDataset
from topomesh.data.procedural import family_of
from topomesh.generation.metrics import point_cloud, sharp_edge_fraction
from topomesh.geometry.flexicubes import to_unit_cube
from topomesh.lit.artifacts import file_stem
from topomesh.models.autoencoder import MeshAutoencoder
from topomesh.pretrained.weights import state_digest, torch_load_safe
from topomesh.utils.files import atomic_write

FORMAT = "topomesh.generation.latent"
FORMAT_VERSION = 1
SETTINGS = "settings.json"


@dataclass(frozen=True)
class EncodeSettings:
    """How items become latents: the encoder input (``MeshDataset``'s ``points``, ``num_points``,
    ``seed``: use the VAE's own ``info.data`` values) and the reference point cloud size."""

    points: str = "samples"
    num_points: int | None = None
    seed: int = 0
    ref_points: int = 2048

    def identity(self) -> dict:
        return asdict(self)


LATENT_SIDE = ("encoder.", "latent.")  # the state entries that make the latents
DECODER_SIDE = ("decoder.",)  # the state entries that turn a latent into a mesh


def _digest(vae: MeshAutoencoder, prefixes: tuple[str, ...] = ("",)) -> str:
    return state_digest({k: v.float() if v.is_floating_point() else v for k, v in vae.state_dict().items()
                         if k.startswith(prefixes)})


def vae_digest(vae: MeshAutoencoder) -> str:
    """sha256 of the VAE's state (names, dtypes, shapes, bytes): the same for a weights file and the
    checkpoint it was exported from in float32, and unchanged by provenance updates of the file."""
    return _digest(vae)


def latent_space_digest(vae: MeshAutoencoder) -> str:
    """sha256 of the encoder's and latent head's state only: the identity of the latent space. A
    decoder-only fine-tune (``model.frozen=[encoder,latent]``) keeps it, so the generators and latent
    caches of the VAE it started from still fit."""
    return _digest(vae, LATENT_SIDE)


def decoder_digest(vae: MeshAutoencoder) -> str:
    """sha256 of the decoder's state only: what turns a generator's sampled latents into meshes. An
    encoder-only fine-tune (``model.frozen=[decoder]``) keeps it, so a generator's samples decode to the
    same meshes through the result."""
    return _digest(vae, DECODER_SIDE)


def vae_identity(vae: MeshAutoencoder, path) -> dict:
    """{"path", "state_sha256", "latent_sha256", "decoder_sha256"}: which VAE made a generator's latents."""
    return {"path": str(path), "state_sha256": vae_digest(vae), "latent_sha256": latent_space_digest(vae),
            "decoder_sha256": decoder_digest(vae)}


def latent_space_mismatch(identity: Mapping, vae: MeshAutoencoder) -> str | None:
    """None if ``vae`` fits the latents of the VAE ``identity`` names (``vae_identity``; a generator's
    ``config["vae"]``), else the short sha256s that differ. With a ``latent_sha256`` it fits if it makes
    those latents (the same latent side: the VAE itself or a decoder-only fine-tune) or, where the
    identity has a ``decoder_sha256``, if it decodes them as that VAE does (the same decoder: an
    encoder-only fine-tune). Older identities match only on the whole state."""
    if not identity.get("latent_sha256"):
        want, got = str(identity.get("state_sha256") or ""), vae_digest(vae)
        return None if not want or got == want else f"state sha256 {got[:12]}, not {want[:12]}"
    want, got = str(identity["latent_sha256"]), latent_space_digest(vae)
    if got == want:
        return None
    bad = f"latent sha256 {got[:12]}, not {want[:12]}"
    if identity.get("decoder_sha256"):
        want_dec, got_dec = str(identity["decoder_sha256"]), decoder_digest(vae)
        if got_dec == want_dec:
            return None
        bad += f", and decoder sha256 {got_dec[:12]}, not {want_dec[:12]}"
    return bad


def item_label(record: dict) -> str | None:
    """A record's class label: its ``label`` (corpus items), else the procedural family of its id, else None."""
    if record.get("label"):
        return str(record["label"])
    try:
        return family_of(str(record["id"]))
    except ValueError:
        return None


def cache_identity(latent_sha: str, prepared_root: Path, settings: EncodeSettings) -> dict:
    """What keys a latent cache folder (``settings.json``): the VAE (``latent_sha``: its
    ``latent_space_digest``, all that the latents depend on), the prepared data, the encoding."""
    settings_file = Path(prepared_root) / mf.SETTINGS
    prep = json.loads(settings_file.read_text()) if settings_file.is_file() else {}
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "latent_sha256": latent_sha, "prepared": prep,
            "prepared_folder": Path(prepared_root).name, "encode": settings.identity()}


def latent_cache_dir(cache_dir, identity: dict) -> Path:
    """``cache_dir/latents/<latent sha[:12]>-r<res>-<key>`` for a ``cache_identity``."""
    key = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:16]
    res = identity.get("prepared", {}).get("res", "x")
    return Path(cache_dir) / "latents" / f"{identity['latent_sha256'][:12]}-r{res}-{key}"


def reference_mesh(gt) -> tuple[torch.Tensor, torch.Tensor]:
    """An item's ground-truth mesh (a ``DMCGrid``'s) in the [-1, 1]³ frame of the reference clouds and
    the decoded samples: (V, 3) float64 and (F, 3) int64, on the CPU."""
    gm = gt.to_mesh()
    return to_unit_cube(gm.verts.double().cpu(), gt.res), gm.faces.long().cpu()


def item_path(folder: Path, item_id: str) -> Path:
    return Path(folder) / "items" / f"{file_stem(item_id)}.pt"


def _payload(item_id: str, label: str | None, coords: torch.Tensor, feats: torch.Tensor, latent_res: int, res: int,
             ref: torch.Tensor, sharp: float) -> bytes:
    buf = io.BytesIO()
    torch.save({"format": FORMAT, "format_version": FORMAT_VERSION, "id": item_id, "label": label,
                "coords": coords.to(torch.int16).cpu().clone(), "feats": feats.float().cpu().clone(),
                "latent_res": int(latent_res), "res": int(res), "ref_points": ref.to(torch.float16).cpu().clone(),
                "sharp_frac": float(sharp)}, buf)
    return buf.getvalue()


def read_item(folder: Path, item_id: str) -> dict:
    """One cached item: {id, label, coords (N, 3) int64, feats (N, C) float32, latent_res, res,
    ref_points (P, 3) float32, sharp_frac}; ValueError for a file of another format."""
    p = item_path(folder, item_id)
    obj = torch_load_safe(p)
    if not isinstance(obj, dict) or obj.get("format") != FORMAT or obj.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{p}: not a latent cache item of format {FORMAT} v{FORMAT_VERSION}")
    obj["coords"] = obj["coords"].long()
    obj["ref_points"] = obj["ref_points"].float()
    return obj


@torch.no_grad()
def encode_items(vae: MeshAutoencoder, prepared_root: Path, records: Sequence[dict], folder: Path,
                 settings: EncodeSettings, *, identity: dict | None = None, batch_size: int = 8,
                 progress: bool = True) -> dict[str, int]:
    """Encode the prepared ``records`` (of ``prepared_root``) into ``folder`` (module docstring).

    Args:
        vae: the encoder (eval mode is used; the model is restored to its mode afterwards).
        identity: written to ``folder/settings.json`` (``cache_identity``).
        batch_size: items per encoder pass.
    Returns:
        {"encoded": items written now, "skipped": items already cached, "total": len(records)}.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if identity is not None and not (folder / SETTINGS).is_file():
        atomic_write(folder / SETTINGS, json.dumps(identity, indent=2, sort_keys=True).encode())
    todo = [r for r in records if not item_path(folder, str(r["id"])).is_file()]
    stats = {"encoded": 0, "skipped": len(records) - len(todo), "total": len(records)}
    if not todo:
        return stats
    ds = MeshDataset(prepared_root, list(todo), points=settings.points, num_points=settings.num_points,
                     eval_points=1, seed=settings.seed, cache=False)
    dev = next(vae.parameters()).device
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"encoding latents -> {folder.name}", unit="item")
    was_training = vae.training
    vae.eval()
    try:
        for start in range(0, len(todo), batch_size):
            samples = [ds.load(i) for i in range(start, min(start + batch_size, len(todo)))]
            batch = collate_meshes(samples).to(dev)
            res = samples[0].gt.res
            lat = vae.latent(vae.encoder(batch.points, batch.normals, batch.batch, len(samples), res), False)
            coords, mean = lat.z.coords, lat.mean
            for k, (sample, rec) in enumerate(zip(samples, todo[start:start + len(samples)], strict=True)):
                m = coords[:, 0] == k
                verts, faces = reference_mesh(sample.gt)
                ref = point_cloud(verts, faces, settings.ref_points, settings.seed)
                atomic_write(item_path(folder, str(rec["id"])),
                             _payload(str(rec["id"]), item_label(rec), coords[m, 1:], mean[m], lat.z.res, res, ref,
                                      sharp_edge_fraction(verts, faces)))
                stats["encoded"] += 1
            if bar is not None:
                bar.update(len(samples))
    finally:
        vae.train(was_training)
        if bar is not None:
            bar.close()
    return stats
