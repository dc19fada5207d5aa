"""The training corpus: pybullet objects, the mixture source and its hash splits."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from tests.helpers import assert_valid_mesh
from topomesh import codec
from topomesh.data import manifest as mf
from topomesh.data.corpus import CorpusSource, PyBulletSource, hash_split, split_by_field
from topomesh.data.datamodule import MeshDataModule
from topomesh.data.prepare_types import PrepareSettings
from topomesh.data.sources import DataSourceError, MeshFolderSource, ProceduralSource
from topomesh.geometry.dmc_grid import DMCGrid

SHARED = ["fandisk.obj", "soup.stl"]


def settings(res=16) -> PrepareSettings:
    return PrepareSettings.from_remesher(None, res=res, samples=512, seed=0)


def test_hash_split_is_deterministic_and_near_its_fractions():
    ids = [f"cad/{i:04d}" for i in range(4000)]
    a = [hash_split(i, 0.1, 0.2) for i in ids]
    assert a == [hash_split(i, 0.1, 0.2) for i in ids]
    assert abs(a.count("test") / len(ids) - 0.2) < 0.03 and abs(a.count("val") / len(ids) - 0.1) < 0.03
    # a larger test fraction only moves items from train / val into test, never out of test
    b = [hash_split(i, 0.1, 0.3) for i in ids]
    assert all(y == "test" for x, y in zip(a, b, strict=True) if x == "test")


def test_pybullet_source_prepares_watertight_items(tmp_path):
    pytest.importorskip("pybullet_data", reason="pybullet is not installed (pip install 'topomesh[pybullet]')")
    src = PyBulletSource(limit=2)
    root = src.prepared_root(settings(), tmp_path, progress=False)
    records = mf.read_manifest(root)
    assert [r["id"] for r in records] == ["000__000", "001__001"]
    for r in records:
        grid = codec.decode((root / r["dmc"]).read_bytes())
        assert isinstance(grid, DMCGrid) and grid.res == 16
        mesh = grid.to_mesh()
        assert_valid_mesh(mesh.verts, mesh.faces, watertight=True)


def test_pybullet_source_errors(tmp_path):
    with pytest.raises(DataSourceError, match="not found"):
        PyBulletSource(root=str(tmp_path / "absent"))
    with pytest.raises(DataSourceError, match="holds no NNN/NNN"):
        PyBulletSource(root=str(tmp_path))


def corpus_sources(shared_meshes) -> dict:
    return {"cad": {"source": ProceduralSource(12, seed=0), "weight": 2.5},
            "shared": {"source": MeshFolderSource(str(shared_meshes), include=SHARED), "split": "test"}}


@pytest.fixture
def corpus(shared_meshes):
    return CorpusSource(corpus_sources(shared_meshes), val_fraction=0.2, test_fraction=0.2)


def test_corpus_holds_the_shared_meshes_out_and_labels_items(corpus, tmp_path):
    root = corpus.prepared_root(settings(), tmp_path, progress=False)
    records = mf.read_manifest(root)
    assert len(records) == 12 + len(SHARED)
    parts = split_by_field(records)
    train_ids = {r["id"] for r in parts["train"]}
    assert not any(i.startswith("shared/") for i in train_ids)
    assert {r["id"] for r in parts["test"]} >= {"shared/fandisk", "shared/soup"}
    assert {r["id"] for r in parts["val"]}.isdisjoint(train_ids)
    cad = [r for r in records if r["corpus"] == "cad"]
    assert all(r["label"] == r["id"].split("_", 1)[1] for r in cad)  # cad/0003_slot -> slot
    # weight 2.5: every training item listed 2 or 3 times
    counts = {i: sum(r["id"] == i for r in parts["train"]) for i in train_ids}
    assert set(counts.values()) <= {2, 3}
    # the corpus folder is a view: its records point into the sources' own prepared folders
    for r in records:
        assert (root / r["dmc"]).is_file() and ".." in r["dmc"]
    # the same inputs give the same folder (nothing prepared again)
    assert corpus.prepared_root(settings(), tmp_path, progress=False) == root


def test_datamodule_serves_the_corpus_splits(corpus, tmp_path):
    dm = MeshDataModule(corpus, res=16, cache_dir=str(tmp_path), samples=512, eval_points=256, batch_size=4,
                        progress=False)
    dm.setup("fit")
    test_ids = {r["id"] for r in dm.splits["test"].records}
    assert {"shared/fandisk", "shared/soup"} <= test_ids
    assert not any(r["id"].startswith("shared/") for r in dm.splits["train"].records)
    batch = next(iter(dm.train_dataloader()))
    assert len(batch.gts) == 4 and torch.isfinite(batch.points).all()


def test_test_split_swaps_the_training_items_into_the_test_loader(corpus, tmp_path, shared_meshes):
    root = corpus.prepared_root(settings(), tmp_path, progress=False)
    train = {r["id"] for r in split_by_field(mf.read_manifest(root))["train"]}
    swapped = CorpusSource(corpus_sources(shared_meshes), val_fraction=0.2, test_fraction=0.2, test_split="train")
    records = mf.read_manifest(swapped.prepared_root(settings(), tmp_path, progress=False))
    assert {r["id"] for r in records} == train and all(r["eval_only"] for r in records)
    parts = split_by_field(records)
    assert {r["id"] for r in parts["test"]} == train == {r["id"] for r in parts["train"]}
    assert not any(r["id"].startswith("shared/") for r in records)  # held-out items never serve as training


def test_prepare_splits_remeshes_only_the_scored_items_and_a_full_run_adds_the_rest(tmp_path, shared_meshes):
    full = CorpusSource(corpus_sources(shared_meshes), val_fraction=0.2, test_fraction=0.2)
    scored = CorpusSource(corpus_sources(shared_meshes), val_fraction=0.2, test_fraction=0.2,
                          prepare_splits=["test"])
    test_ids = {f"cad/{p.stem}" for p in (ProceduralSource(12, seed=0).mesh_folder(tmp_path)).glob("*.obj")
                if full.split_of("cad", f"cad/{p.stem}") == "test"} | {"shared/fandisk", "shared/soup"}
    assert 2 < len(test_ids) < 14
    records = mf.read_manifest(scored.prepared_root(settings(), tmp_path, progress=False))
    assert {r["id"] for r in records} == test_ids and all(r["eval_only"] and r["split"] == "test" for r in records)
    # the cad source's own folder holds only its test items: nothing of train or val was remeshed
    cad_root = ProceduralSource(12, seed=0).prepared_root(settings(), tmp_path, progress=False, select=lambda i: False)
    assert {f"cad/{r['id']}" for r in mf.read_manifest(cad_root)} == {i for i in test_ids if i.startswith("cad/")}
    parts = split_by_field(records)
    assert {r["id"] for r in parts["train"]} == test_ids  # an evaluation corpus: its test items in every loader
    dm = MeshDataModule(scored, res=16, cache_dir=str(tmp_path), samples=512, eval_points=256, progress=False)
    dm.setup("test")
    assert {r["id"] for r in dm.splits["test"].records} == test_ids
    with pytest.raises(DataSourceError, match="evaluation only"):  # never trains on the held-out items
        dm.setup("fit")
    # the training run afterwards prepares the rest into the same folders, and lists every split again
    records = mf.read_manifest(full.prepared_root(settings(), tmp_path, progress=False))
    assert len(records) == 12 + len(SHARED) and not any(r.get("eval_only") for r in records)
    assert len(mf.read_manifest(cad_root)) == 12


def test_corpus_config_errors():
    with pytest.raises(DataSourceError, match="at least one source"):
        CorpusSource({})
    with pytest.raises(DataSourceError, match="weight"):
        CorpusSource({"a": {"source": ProceduralSource(2), "weight": -1}})
    with pytest.raises(DataSourceError, match="split"):
        CorpusSource({"a": {"source": ProceduralSource(2), "split": "val"}})
    with pytest.raises(DataSourceError, match="must be a DataSource"):
        CorpusSource({"a": {"source": "cad"}})
    with pytest.raises(DataSourceError, match="test_split"):
        CorpusSource({"a": {"source": ProceduralSource(2)}}, test_split="holdout")
    for bad in (["holdout"], []):
        with pytest.raises(DataSourceError, match="prepare_splits must be"):
            CorpusSource({"a": {"source": ProceduralSource(2)}}, prepare_splits=bad)
    with pytest.raises(DataSourceError, match="so list 'test'"):
        CorpusSource({"a": {"source": ProceduralSource(2)}}, prepare_splits=["val"])
    with pytest.raises(DataSourceError, match="by split"):
        CorpusSource({"a": {"source": ProceduralSource(2)}}).prepared_root(settings(), "unused", select=bool)


def test_flat_procedural_source_writes_its_own_squashed_items(tmp_path):
    plain, flat = ProceduralSource(3, seed=1), ProceduralSource(3, seed=1, flat=[0.05, 0.08])
    a, b = plain.mesh_folder(tmp_path), flat.mesh_folder(tmp_path)
    assert a != b and sorted(p.name for p in a.glob("*.obj")) == sorted(p.name for p in b.glob("*.obj"))
    for p in b.glob("*.obj"):  # the same parts (same faces), thinner
        m, m0 = trimesh.load(p, process=False), trimesh.load(a / p.name, process=False)
        assert np.array_equal(m.faces, m0.faces) and m.volume < 0.5 * m0.volume and m.is_watertight
    assert "flattened to aspect 0.05-0.08" in flat.describe()
    with pytest.raises(DataSourceError, match=r"data\.source: flat"):
        ProceduralSource(2, flat=[0.5, 0.1])
