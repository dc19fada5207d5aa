"""Procedural shapes, data sources, sparse collation and the data module's resolution switch."""

from __future__ import annotations

import hashlib
import json
import os
import sys

import numpy as np
import pytest
import torch

from tests.helpers import assert_valid_mesh
from topomesh.data import manifest as mf
from topomesh.data.collate import MeshBatch, collate_meshes
from topomesh.data.datamodule import MeshDataModule
from topomesh.data.datasets import MeshDataset
from topomesh.data.prepare import PrepareSettings
from topomesh.data.prepare_types import samples_at
from topomesh.data.procedural import KINDS, cad_shape, cad_shapes, write_cad_shapes
from topomesh.data.sources import (
    DataSourceError,
    MeshFolderSource,
    PreparedSource,
    ProceduralSource,
    Thingi10KSource,
    prepare_cached,
)
from topomesh.remesh.pipeline import Remesher


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def test_procedural_shapes_are_deterministic_closed_solids():
    a, b = cad_shapes(len(KINDS), seed=0), cad_shapes(len(KINDS), seed=0)
    assert [n for n, _, _ in a] == [f"{i:04d}_{k}" for i, k in enumerate(KINDS)]
    for (na, va, fa), (nb, vb, fb) in zip(a, b, strict=True):
        assert na == nb and np.array_equal(va, vb) and np.array_equal(fa, fb)
        assert_valid_mesh(torch.from_numpy(va), torch.from_numpy(fa), watertight=True)
    genus = {n.split("_", 1)[1]: 1 - (len(v) - 3 * len(f) // 2 + len(f)) // 2 for n, v, f in a}
    assert genus["tube"] == 1 and genus["plate_holes"] >= 1 and genus["box"] == 0
    assert not np.array_equal(cad_shape(0, seed=1)[1], a[0][1])
    with pytest.raises(ValueError, match="unknown procedural shape kind"):
        cad_shape(0, kinds=["sphere_of_doom"])


def test_write_cad_shapes_gives_identical_bytes(tmp_path):
    p1 = write_cad_shapes(tmp_path / "a", 3, seed=5)
    p2 = write_cad_shapes(tmp_path / "b", 3, seed=5)
    assert [p.name for p in p1] == [p.name for p in p2]
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(p1, p2, strict=True))


def dm_for(source, cache, res=16, **kw):
    kw = {"batch_size": 2, "num_val": 1, "num_test": 1, "samples": 1024, "eval_points": 256, "progress": False,
          **kw}
    return MeshDataModule(source, res=res, remesher=Remesher(res=res), cache_dir=str(cache), **kw)


def test_procedural_datamodule_batches_are_sparse(cache):
    dm = dm_for(ProceduralSource(4, seed=0), cache)
    dm.setup("fit")
    assert [len(dm.splits[s]) for s in ("train", "val", "test")] == [2, 1, 1]
    batch = next(iter(dm.train_dataloader()))
    assert isinstance(batch, MeshBatch) and len(batch) == 2 and batch.res == 16
    counts = torch.bincount(batch.batch)
    assert counts.tolist() == [b.shape[0] for b in _items(dm, batch.ids, "points")]
    assert batch.points.shape == (int(counts.sum()), 3) and batch.points.shape[0] < 16**3  # no padding to res^3
    assert float(batch.points.abs().max()) <= 1.0
    torch.testing.assert_close(batch.normals.norm(dim=1), torch.ones(batch.points.shape[0]), atol=1e-4, rtol=0)
    for gt, pts in zip(batch.gts, _items(dm, batch.ids, "points"), strict=True):
        gt.validate()
        assert gt.res == 16
        mesh = gt.to_mesh()  # "vertices" mode: the encoder sees the remeshed mesh's vertices
        torch.testing.assert_close(pts, mesh.verts.float() / 8 - 1)
    assert all(e.shape == (256, 3) for e in batch.eval_points)
    moved = batch.to("cpu")
    assert moved.gts[0].coords.device.type == "cpu" and torch.equal(moved.batch, batch.batch)
    assert batch.padding == [False, False] and not moved.is_padding(1)
    # a DDP padding repeat (PaddedIndex, also after pickling to a worker) comes back marked
    import pickle

    from topomesh.data.collate import PaddedIndex, collate_meshes

    ds = dm.splits["train"]
    pad = pickle.loads(pickle.dumps(PaddedIndex(1)))
    assert isinstance(pad, PaddedIndex) and ds[pad].padding and not ds[1].padding and ds[pad].id == ds[1].id
    assert collate_meshes([ds[0], ds[pad]]).is_padding(1)


def _items(dm, ids, field):
    ds = dm.splits["train"]
    by_id = {ds[i].id: ds[i] for i in range(len(ds.records))}
    return [getattr(by_id[i], field) for i in ids]


def test_training_order_is_reshuffled_per_epoch_and_reproducible(cache):
    dm = dm_for(ProceduralSource(6, seed=0), cache, batch_size=1, repeat=2)
    dm.setup("fit")
    loader = dm.train_dataloader()
    orders = []
    for epoch in (0, 1, 0):
        loader.sampler.set_epoch(epoch)
        orders.append([b.ids[0] for b in loader])
    assert orders[0] == orders[2] and orders[0] != orders[1] and len(orders[0]) == 8


def test_samples_mode_and_subsampling(cache):
    dm = dm_for(ProceduralSource(3, seed=0), cache, points="samples", num_points=300, holdout=False)
    dm.setup("fit")
    s = dm.splits["train"][0]
    assert s.points.shape == (300, 3) and s.normals.shape == (300, 3)
    # the samples lie on the GT mesh: within a voxel's diagonal of its vertices, in [-1, 1] units
    verts = s.gt.to_mesh().verts.float() / 8 - 1
    assert float(torch.cdist(s.points, verts).min(dim=1).values.max()) < 2 * 3**0.5 / 16
    with pytest.raises(ValueError, match=r"data\.points"):
        MeshDataset(dm.prepared_root(), [], points="voxels")


def test_samples_res_keeps_the_samples_per_surface_voxel_on_finer_grids(cache):
    assert [samples_at(1000, r, 32) for r in (16, 32, 64, 128)] == [1000, 1000, 4000, 16000]
    assert samples_at(1000, 128, None) == 1000
    dm = dm_for(ProceduralSource(3, seed=0), cache, samples_res=16, samples=256, points="samples")
    assert dm.settings(16).samples == 256 and dm.settings(32).samples == 1024
    dm.setup("fit")
    dm.set_resolution(32)
    assert dm.splits["train"][0].points.shape == (1024, 3)
    # the encoder's voxels are those that get a sample: more samples cover more of the GT's surface voxels
    gt = dm.splits["train"][0].gt
    def covered(points):
        cells = ((points + 1) * 16).floor().long().clamp(0, 31)
        return torch.unique(cells[:, 0] * 1024 + cells[:, 1] * 32 + cells[:, 2]).numel()
    assert covered(dm.splits["train"][0].points) > covered(dm.splits["train"][0].points[:256])
    assert gt.res == 32
    with pytest.raises(ValueError, match=r"data\.samples_res"):
        dm_for(ProceduralSource(3, seed=0), cache, samples_res=24)


def test_set_resolution_switches_every_split_and_existing_loaders(cache):
    dm = dm_for(ProceduralSource(3, seed=0), cache)
    dm.setup("fit")
    loader = dm.train_dataloader()
    assert {g.res for b in loader for g in b.gts} == {16}
    dm.set_resolution(32)
    assert {g.res for b in loader for g in b.gts} == {32}
    assert dm.splits["val"][0].gt.res == 32 and next(iter(dm.val_dataloader())).res == 32
    assert dm.prepared_root(16) != dm.prepared_root(32)
    with pytest.raises(ValueError, match="power of two"):
        dm.set_resolution(24)


def test_cache_is_reused_and_keyed_by_content_and_settings(tmp_path, cache):
    src = tmp_path / "meshes"
    write_cad_shapes(src, 2, seed=7)
    s16 = PrepareSettings(res=16, samples=256)
    root = prepare_cached(src, s16, cache, "t", progress=False)
    stamp = (root / mf.MANIFEST).read_bytes()
    assert len(mf.read_manifest(root)) == 2
    assert prepare_cached(src, s16, cache, "t", progress=False) == root  # same inputs: same folder, no work
    assert (root / mf.MANIFEST).read_bytes() == stamp
    l2 = prepare_cached(src, PrepareSettings(res=16, samples=256, distance="l2"), cache, "t", progress=False)
    assert l2 != root and l2.name.startswith("t-r16-l2-") and root.name.startswith("t-r16-linf-")
    first = sorted(src.glob("*.obj"))[0]
    first.write_text(first.read_text() + "\n# edited\n")
    assert prepare_cached(src, s16, cache, "t", progress=False) != root
    assert MeshFolderSource(str(src)).prepared_root(s16, cache, progress=False).is_dir()


def test_include_patterns_select_files_and_key_the_cache(tmp_path, cache):
    src = tmp_path / "meshes"
    write_cad_shapes(src, 3, seed=7)
    names = sorted(p.name for p in src.glob("*.obj"))
    s16 = PrepareSettings(res=16, samples=256)
    one = MeshFolderSource(str(src), include=names[1]).prepared_root(s16, cache, progress=False)
    assert [r["id"] for r in mf.read_manifest(one)] == [names[1].removesuffix(".obj")]
    two = prepare_cached(src, s16, cache, "t", progress=False, include=names[:2])
    assert two != one and len(mf.read_manifest(two)) == 2
    with pytest.raises(DataSourceError, match=r"no mesh file matching \['nothing\*'\]"):
        MeshFolderSource(str(src), include=["nothing*"]).prepared_root(s16, cache, progress=False)


def test_prepared_source_checks_its_settings(tmp_path, cache):
    root = ProceduralSource(2, seed=0).prepared_root(PrepareSettings(res=16, samples=1024), cache, progress=False)
    ps = PreparedSource(str(root))
    assert ps.prepared_root(PrepareSettings(res=16, samples=1024), cache) == root
    with pytest.raises(DataSourceError, match="prepared with res=16 but the run asks for res=32"):
        ps.prepared_root(PrepareSettings(res=32), cache)
    with pytest.raises(DataSourceError, match=r"prepared with remesher\.crossing_iters=4 but the run asks "
                                              r"for remesher\.crossing_iters=2"):
        ps.prepared_root(PrepareSettings(res=16, remesh_options={"crossing_iters": 2}), cache)
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataSourceError, match=r"no manifest\.jsonl"):
        PreparedSource(str(tmp_path / "empty"))
    with pytest.raises(DataSourceError, match="prepared folder not found"):
        PreparedSource(str(tmp_path / "nope"))


def test_too_few_items_for_the_holdout_is_a_clear_error(cache):
    dm = dm_for(ProceduralSource(2, seed=0), cache, num_val=1, num_test=1)
    with pytest.raises(DataSourceError, match="cannot hold out"):
        dm.setup("fit")


def test_num_test_null_tests_every_item(cache):
    dm = dm_for(ProceduralSource(3, seed=0), cache, holdout=False, num_test=None)
    dm.setup("test")
    assert len(dm.splits["test"]) == 3
    with pytest.raises(ValueError, match=r"needs data\.holdout=false"):
        dm_for(ProceduralSource(3, seed=0), cache, num_test=None)


def test_failed_meshes_are_reported(tmp_path, cache):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "broken.obj").write_text("v 0 0 0\nthis is not a mesh\n")
    with pytest.raises(DataSourceError, match=r"every mesh of .* failed to prepare"):
        prepare_cached(bad, PrepareSettings(res=16, samples=64), cache, "bad", progress=False)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataSourceError, match="holds no mesh file"):
        MeshFolderSource(str(empty)).prepared_root(PrepareSettings(res=16), cache)


def test_thingi10k_without_local_copy_fails_clearly(tmp_path):
    pytest.importorskip("thingi10k")
    with pytest.raises(DataSourceError, match=r"no local Thingi10K copy \(npz\).*does not download"):
        Thingi10KSource(cache_dir=str(tmp_path / "hf"))
    with pytest.raises(DataSourceError, match="variant must be one of"):
        Thingi10KSource(cache_dir=str(tmp_path), variant="stl")


def test_thingi10k_without_the_package_fails_clearly(monkeypatch):
    monkeypatch.setitem(sys.modules, "thingi10k", None)  # makes `import thingi10k` raise ImportError
    with pytest.raises(DataSourceError, match="pip install thingi10k"):
        Thingi10KSource()


def test_collate_rejects_mixed_resolutions(cache):
    dm = dm_for(ProceduralSource(3, seed=0), cache, holdout=False)
    dm.setup("fit")
    a = dm.splits["train"][0]
    dm.set_resolution(32)
    b = dm.splits["train"][0]
    with pytest.raises(ValueError, match="one resolution"):
        collate_meshes([a, b])
    with pytest.raises(ValueError, match="empty"):
        collate_meshes([])


def test_manifest_records_match_the_samples(cache):
    root = ProceduralSource(2, seed=0).prepared_root(PrepareSettings(res=16, samples=1024), cache, progress=False)
    for rec in mf.read_manifest(root):
        assert hashlib.sha256((root / rec["samples"]).read_bytes()).hexdigest() == rec["samples_sha256"]
    assert json.loads((root / mf.SETTINGS).read_text())["res"] == 16


def test_thingi10k_local_copy_is_converted_and_prepared(tmp_path, cache, monkeypatch):
    """The package's own loader is replaced by a fake local copy: the source selects the entries with
    the filters, converts their npz geometry to meshes and prepares them, all without network."""
    thingi10k = pytest.importorskip("thingi10k")
    hf = tmp_path / "hf"
    (hf / "thingi10k_npz_extracted" / "npz").mkdir(parents=True)
    (hf / "thingi10k_npz_extracted" / ".complete").write_text("unknown")
    entries = []
    for i in range(3):
        _, v, f = cad_shape(i, seed=4)
        path = hf / "thingi10k_npz_extracted" / "npz" / f"{100 + i}.npz"
        np.savez(path, vertices=v, facets=f)
        entries.append({"file_id": 100 + i, "file_path": str(path), "num_vertices": len(v)})
    seen = {}

    def fake_init(variant=None, cache_dir=None, force_redownload=False):
        seen["init"] = (variant, cache_dir, os.environ.get("HF_HUB_OFFLINE"))

    def fake_dataset(**filters):
        seen["filters"] = filters
        lo, hi = filters.get("num_vertices", (None, None))
        return [e for e in entries
                if (lo is None or e["num_vertices"] >= lo) and (hi is None or e["num_vertices"] <= hi)]

    monkeypatch.setenv("HF_HUB_OFFLINE", "0")  # restored after the test
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "0")
    monkeypatch.setattr(thingi10k, "init", fake_init)
    monkeypatch.setattr(thingi10k, "dataset", fake_dataset)
    src = Thingi10KSource(cache_dir=str(hf), limit=2, filters={"closed": True, "num_vertices": [None, 10_000]})
    root = src.prepared_root(PrepareSettings(res=16, samples=256), cache, progress=False)
    assert seen["init"] == ("npz", str(hf), "1")  # the hub is offline before the package is used
    assert seen["filters"] == {"closed": True, "num_vertices": (None, 10_000)}
    assert [r["id"] for r in mf.read_manifest(root)] == ["100", "101"]  # limit, in file-id order
    with pytest.raises(DataSourceError, match=r"\[min, max\] pair"):
        Thingi10KSource(cache_dir=str(hf), filters={"num_vertices": [1, 2, 3]})


@pytest.mark.parametrize("n", [7, 8])
def test_sampler_shards_disjointly_per_rank_and_resumes_on_another_world_size(n):
    from topomesh.data.datamodule import EpochShuffleSampler

    data = list(range(n))
    full = list(EpochShuffleSampler(data, seed=3, shuffle=True))
    assert sorted(full) == data
    for world in (2, 3):
        parts = [list(EpochShuffleSampler(data, 3, True, num_replicas=world, rank=r)) for r in range(world)]
        per = -(-n // world)
        assert all(len(p) == per for p in parts)  # equal steps on every rank (padding repeats the first items)
        assert [p[k] for k in range(per) for p in parts][:n] == full  # interleaved slices of the global order
        if n % world == 0:
            assert not set(parts[0]) & set(parts[1])
    from topomesh.data.collate import PaddedIndex

    marked = [list(EpochShuffleSampler(data, 3, True, num_replicas=3, rank=r, mark_padding=True)) for r in range(3)]
    pads = [i for p in marked for i in p if isinstance(i, PaddedIndex)]
    assert len(pads) == -n % 3 and sorted(i for p in marked for i in p if not isinstance(i, PaddedIndex)) == data
    s = EpochShuffleSampler(data, 3, True, num_replicas=2, rank=1)
    s.set_epoch(1)
    other = list(s)
    assert other != list(EpochShuffleSampler(data, 3, True, num_replicas=2, rank=1))  # reshuffled per epoch
    # 2 batches of 1 on 2 ranks consumed the first 4 items of the epoch; 1 process resumes after them
    one = EpochShuffleSampler(data, 3, True)
    one.resume(0, 4)
    assert list(one) == full[4:]
    assert list(one) == full  # the skip applies to one pass only
    with pytest.raises(ValueError, match="rank 2 out of range for 2 replicas"):
        EpochShuffleSampler(data, num_replicas=2, rank=2)


def test_every_remesher_setting_reaches_the_remesh_call_and_the_cache_key(cache, monkeypatch):
    """crossing_iters (like any output setting of the Remesher) changes the settings, the cache folder,
    the remesh call and so the outputs (of the envelope, whose crossings it places; the true surface finds
    most crossings by ray); only res (data.res) and device do not come from the Remesher."""
    import topomesh.remesh.pipeline as pipeline

    seen = []
    real = pipeline.remesh

    def spy(*args, **kwargs):
        seen.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "remesh", spy)
    dms = {iters: MeshDataModule(ProceduralSource(2, seed=5), res=16,
                                 remesher=Remesher(res=64, crossing_iters=iters, surface="envelope"),
                                 cache_dir=str(cache), samples=256, holdout=False, progress=False)
           for iters in (1, 4)}
    assert dms[1].settings().identity() != dms[4].settings().identity()
    roots = {}
    for iters, dm in dms.items():
        roots[iters] = dm.prepared_root()
        assert len(seen) == 2 and all(k.get("crossing_iters") == iters and k["res"] == 16 for k in seen)
        seen.clear()
    assert roots[1] != roots[4]
    shas = {i: [r["dmc_sha256"] for r in mf.read_manifest(roots[i])] for i in roots}
    assert all(a != b for a, b in zip(shas[1], shas[4], strict=True))  # the setting changes every item


def test_prepare_settings_carry_every_output_field_of_the_remesher():
    import dataclasses

    r = Remesher(res=64, distance="l2", eps=1, crossing_iters=3)
    s = PrepareSettings.from_remesher(r, res=16, samples=64)
    fields = {f.name for f in dataclasses.fields(Remesher)}
    assert set(s.identity()["remesh"]) == fields - {"res", "device"}
    assert s.make_remesher() == dataclasses.replace(r, res=16)  # the same remesher, at the data resolution
    ident = s.identity()["remesh"]
    assert {k: ident[k] for k in ("distance", "eps", "crossing_iters")} == {"distance": "l2", "eps": 1.0,
                                                                           "crossing_iters": 3}
    # explicit defaults and omitted ones are the same settings (the same cache folder)
    assert PrepareSettings(res=16).identity() == PrepareSettings.from_remesher(Remesher(), res=16).identity()
    assert PrepareSettings(res=16, eps=0.75).identity() == PrepareSettings(res=16).identity()
    with pytest.raises(ValueError, match=r"unknown remesher settings \['nope'\]"):
        PrepareSettings(remesh_options={"nope": 1})
    with pytest.raises(ValueError, match="crossing_iters must be an integer >= 1"):
        PrepareSettings(remesh_options={"crossing_iters": 0})
    with pytest.raises(ValueError, match="distance has a setting of its own"):
        PrepareSettings(remesh_options={"distance": "l2"})


def test_a_new_remesher_field_flows_into_the_settings_without_a_change_in_data(monkeypatch):
    """A field the Remesher gains (here a subclass with ``future``) reaches the worker's remesher and
    the identity; a settings.json written before it existed reads at its default."""
    import dataclasses

    from topomesh.data import prepare_types

    @dataclasses.dataclass(frozen=True)
    class Future(Remesher):
        future: str = "old"

    monkeypatch.setattr(prepare_types, "remesher_class", lambda: Future)
    s = PrepareSettings.from_remesher(Future(future="new"), res=16)
    assert s.make_remesher().future == "new" and s.identity()["remesh"]["future"] == "new"
    assert s.identity() != PrepareSettings.from_remesher(Future(), res=16).identity()
    before = {"res": 16, "samples": 32768, "seed": 0, "remesh": {"distance": "linf", "eps": 0.75, "crossing_iters": 4}}
    assert PrepareSettings.from_identity(before).identity()["remesh"]["future"] == "old"
    with pytest.raises(ValueError, match=r"cannot be stored in settings\.json"):
        PrepareSettings.from_remesher(Future(future=object()), res=16).identity()
