"""Dataset preparation: failures logged, kill-and-resume exactly once, listings, Ray == local."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from topomesh import codec
from topomesh.data import manifest as mf
from topomesh.data.prepare import PrepareSettings, discover, prepare_dataset
from topomesh.remesh.pipeline import Remesher
from topomesh.utils.files import folder_lock

GOOD = ["featuretype.stl", "joined_tetrahedra.obj", "soup.stl", "thingi10k_59849.stl"]
SETTINGS = PrepareSettings(res=16, samples=512)


def _collection(tmp: Path, shared: Path, names=GOOD, broken=True) -> Path:
    src = tmp / "src"
    src.mkdir()
    for n in names:
        (src / n).symlink_to(shared / n)
    if broken:
        (src / "empty.stl").write_bytes(b"")
        data = (shared / "featuretype.stl").read_bytes()
        (src / "truncated.stl").write_bytes(data[: len(data) // 3])
        (src / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    return src


def _manifest_ids(out: Path) -> list[str]:
    return [json.loads(line)["id"] for line in (out / mf.MANIFEST).read_text().splitlines() if line.strip()]


def test_broken_files_go_to_the_failures_log(tmp_path, shared_meshes):
    src = _collection(tmp_path, shared_meshes)
    out = tmp_path / "out"
    rep = prepare_dataset(src, out, SETTINGS, workers=0, progress=False)
    assert (rep.total, rep.done, rep.failed) == (7, 4, 3)
    entries = mf.read_manifest(out)
    assert [e["id"] for e in entries] == sorted(Path(n).stem for n in GOOD)
    for e in entries:  # outputs decode to closed meshes in the input's coordinates
        grid = codec.decode((out / e["dmc"]).read_bytes())
        assert grid.num_voxels == e["voxels"] and grid.to_mesh().faces.shape[0] == e["faces"]
    fails = {r["id"]: r for r in mf.read_jsonl(out / mf.FAILURES)}
    assert set(fails) == {"empty", "truncated", "nan"}
    assert "empty" in fails["empty"]["reason"] and "empty.stl" in fails["empty"]["reason"]
    assert "NaN" in fails["nan"]["reason"] or "nan" in fails["nan"]["reason"].lower()
    # a rerun skips everything; failures are retried only when asked
    rep2 = prepare_dataset(src, out, SETTINGS, workers=0, progress=False)
    assert (rep2.done, rep2.failed, rep2.skipped) == (0, 0, 7)
    rep3 = prepare_dataset(src, out, SETTINGS, workers=0, retry_failed=True, progress=False)
    assert (rep3.done, rep3.failed, rep3.skipped) == (0, 3, 4)
    # a corrupted output is detected by checksum and redone
    (out / entries[0]["dmc"]).write_bytes(b"garbage")
    rep4 = prepare_dataset(src, out, SETTINGS, workers=0, progress=False)
    assert (rep4.dropped, rep4.done) == (1, 1)
    assert sorted(_manifest_ids(out)) == sorted(e["id"] for e in entries)


def test_a_second_run_on_the_folder_waits_and_keeps_the_first_runs_files(tmp_path, shared_meshes):
    # two trainings sharing a cache: the second must neither delete the first's files in flight
    # (it used to remove every .tmp-* file as stale) nor prepare the items again
    src = _collection(tmp_path, shared_meshes, names=GOOD[:1], broken=False)
    out = tmp_path / "out"
    reports = []
    with folder_lock(out):  # the first run, preparing
        in_flight = out / ".manifest.jsonl.tmp-1"
        in_flight.write_bytes(b"being written")
        second = threading.Thread(target=lambda: reports.append(
            prepare_dataset(src, out, SETTINGS, workers=0, progress=False)))
        second.start()
        second.join(1.0)
        assert second.is_alive() and in_flight.exists()  # waiting, the file untouched
    second.join(120)
    assert not second.is_alive() and (reports[0].done, reports[0].failed) == (1, 0)
    assert _manifest_ids(out) == [Path(GOOD[0]).stem]


def test_settings_mismatch_is_refused(tmp_path, shared_meshes):
    src = _collection(tmp_path, shared_meshes, names=GOOD[1:2], broken=False)
    out = tmp_path / "out"
    prepare_dataset(src, out, SETTINGS, workers=0, progress=False)
    stored = json.loads((out / mf.SETTINGS).read_text())
    # every remesher setting but res and device, at its default
    assert set(stored["remesh"]) == {f.name for f in dataclasses.fields(Remesher)} - {"res", "device"}
    assert {k: stored["remesh"][k] for k in ("distance", "eps", "crossing_iters")} == {
        "distance": "linf", "eps": 0.75, "crossing_iters": 4}
    assert mf.read_manifest(out)[0]["remesh"] == stored["remesh"]
    for other in (PrepareSettings(res=32, samples=512), PrepareSettings(res=16, samples=512, distance="l2"),
                  PrepareSettings(res=16, samples=512, remesh_options={"crossing_iters": 2})):
        with pytest.raises(ValueError, match="prepared with settings"):
            prepare_dataset(src, out, other, workers=0, progress=False)


def test_settings_of_the_first_release_still_read(tmp_path, shared_meshes):
    """Before every remesher setting was stored, settings.json had the distance as ``remesher`` and
    ``eps: null`` for the default; such a folder resumes with the same settings and refuses others."""
    src = _collection(tmp_path, shared_meshes, names=GOOD[1:2], broken=False)
    out = tmp_path / "out"
    prepare_dataset(src, out, SETTINGS, workers=0, progress=False)
    (out / mf.SETTINGS).write_text(json.dumps({"eps": None, "remesher": "linf", "res": 16, "samples": 512, "seed": 0}))
    assert prepare_dataset(src, out, SETTINGS, workers=0, progress=False).skipped == 1
    with pytest.raises(ValueError, match="prepared with settings"):
        prepare_dataset(src, out, PrepareSettings(res=16, samples=512, distance="l2"), workers=0, progress=False)
    (out / mf.SETTINGS).write_text(json.dumps({"res": 16}))
    with pytest.raises(ValueError, match=r"unreadable settings of a prepared folder \(not the settings"):
        prepare_dataset(src, out, SETTINGS, workers=0, progress=False)


def test_cli_distance_and_its_deprecated_alias(tmp_path, shared_meshes, capsys):
    from topomesh.cli.prepare import main

    src = _collection(tmp_path, shared_meshes, names=GOOD[1:2], broken=False)
    args = [str(src), "--res", "16", "--samples", "256", "--workers", "0", "--quiet"]
    assert main([args[0], str(tmp_path / "new"), *args[1:], "--distance", "l2", "--remesh-option",
                 "crossing_iters=2"]) == 0
    assert "deprecated" not in capsys.readouterr().err
    stored = json.loads((tmp_path / "new" / mf.SETTINGS).read_text())["remesh"]
    assert (stored["distance"], stored["crossing_iters"]) == ("l2", 2)
    assert main([args[0], str(tmp_path / "old"), *args[1:], "--remesher", "l2", "--remesh-option",
                 "crossing_iters=2"]) == 0
    assert "--remesher is deprecated: use --distance" in capsys.readouterr().err
    new, old = mf.read_manifest(tmp_path / "new"), mf.read_manifest(tmp_path / "old")
    assert [e["dmc_sha256"] for e in new] == [e["dmc_sha256"] for e in old]
    assert main([args[0], str(tmp_path / "bad"), *args[1:], "--remesh-option", "nope=1"]) == 2
    assert "unknown remesher settings ['nope']" in capsys.readouterr().err


def test_listings(tmp_path):
    (tmp_path / "a").mkdir()
    for name in ("a/x.obj", "a/y.stl", "z.ply"):
        (tmp_path / name).write_text("")
    (tmp_path / "list.txt").write_text("a/x.obj\n# comment\nz.ply\n")
    (tmp_path / "list.csv").write_text("uid,path\nu1,a/x.obj\nu2,z.ply\n")
    (tmp_path / "paths.json").write_text(json.dumps({"k1": "a/y.stl", "k2": "z.ply"}))
    assert [i.id for i in discover(tmp_path / "a")] == ["x", "y"]
    assert [i.id for i in discover(tmp_path / "list.txt")] == ["x", "z"]
    assert [(i.id, Path(i.source).name) for i in discover(tmp_path / "list.csv")] == [("u1", "x.obj"), ("u2", "z.ply")]
    assert [i.id for i in discover(tmp_path / "paths.json")] == ["k1", "k2"]
    ids = [i.id for i in discover(tmp_path)]
    assert ids == ["a__x", "a__y", "z"]
    with pytest.raises(ValueError, match="'path' column"):
        (tmp_path / "bad.csv").write_text("name\nx\n")
        discover(tmp_path / "bad.csv")
    with pytest.raises(FileNotFoundError):
        discover(tmp_path / "missing")


def test_sigkill_and_resume_gives_every_item_exactly_once(tmp_path, shared_meshes):
    src = _collection(tmp_path, shared_meshes, broken=False)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "topomesh.cli.prepare", str(src), str(out), "--res", "16", "--samples", "512",
           "--workers", "2", "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline and not ((out / mf.MANIFEST).exists() and _manifest_ids(out)):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole job: parent and workers
    proc.wait()
    assert (out / mf.MANIFEST).exists(), "the run wrote nothing before the deadline"
    n_before = len(_manifest_ids(out))
    assert 1 <= n_before < len(GOOD) + 1
    subprocess.run(cmd, check=True, timeout=600, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ids = _manifest_ids(out)
    assert sorted(ids) == sorted(Path(n).stem for n in GOOD)  # every item exactly once
    assert all(mf.verify_entry(out, e) for e in mf.read_jsonl(out / mf.MANIFEST))
    assert not list(out.rglob(".*.tmp-*"))


def test_ray_backend_matches_local(tmp_path, shared_meshes):
    pytest.importorskip("ray", reason="the ray backend needs ray (pip install 'topomesh[ray]')")
    src = _collection(tmp_path, shared_meshes, names=GOOD[1:3], broken=False)
    shutil.copy(shared_meshes / GOOD[0], src / "copy.stl")
    prepare_dataset(src, tmp_path / "local", SETTINGS, workers=1, progress=False)
    prepare_dataset(src, tmp_path / "ray", SETTINGS, workers=2, backend="ray", progress=False)
    keys = ("id", "dmc", "dmc_sha256", "samples_sha256", "voxels", "verts", "faces", "source_sha256")
    local = [{k: e[k] for k in keys} for e in mf.read_manifest(tmp_path / "local")]
    ray_ = [{k: e[k] for k in keys} for e in mf.read_manifest(tmp_path / "ray")]
    assert local == ray_ and len(local) == 3
