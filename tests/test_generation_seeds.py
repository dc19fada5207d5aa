"""scripts/generation_seeds.py: the held-out shapes survive a save and load, the summary over seeds is
the mean, spread and share on target of the runs, and a file that is not a references file is refused."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
import generation_seeds  # noqa: E402
from topomesh.generation.evaluate import Reference  # noqa: E402


def test_references_round_trip(tmp_path):
    g = torch.Generator().manual_seed(0)
    refs = {"box": [Reference(torch.rand(16, 3, generator=g), 0.1), Reference(torch.rand(16, 3, generator=g), 0.2)],
            "tube": [Reference(torch.rand(16, 3, generator=g), 0.05)]}
    generation_seeds.save_references(tmp_path / "refs.pt", refs, "test")
    back = generation_seeds.load_references(tmp_path / "refs.pt")
    assert list(back) == ["box", "tube"]
    for name, rs in refs.items():
        assert [r.sharp_frac for r in back[name]] == [r.sharp_frac for r in rs]
        assert all(torch.equal(a.points, b.points) for a, b in zip(back[name], rs, strict=True))


def test_summary_over_seeds():
    runs = [{"classes": {"box": {"1nna": a, "cov": c}, "tube": {"1nna": 0.9, "cov": 0.5}}}
            for a, c in ((0.70, 0.45), (0.80, 0.35), (0.72, 0.41))]
    s = generation_seeds.summarise(runs)
    assert s["box"]["1nna_mean"] == pytest.approx(0.74)
    assert s["box"]["1nna_sd"] == pytest.approx(0.052915, abs=1e-6)
    assert (s["box"]["1nna_min"], s["box"]["1nna_max"]) == (0.70, 0.80)
    assert s["box"]["1nna_on_target"] == pytest.approx(2 / 3) and s["box"]["cov_on_target"] == pytest.approx(2 / 3)
    assert s["tube"]["1nna_on_target"] == 0.0 and s["tube"]["1nna_sd"] == 0.0
    assert s["mean"]["1nna_mean"] == pytest.approx((0.80 + 0.85 + 0.81) / 3) and s["box"]["seeds"] == 3


def _sweep(path: Path, runs: dict[int, dict[str, float]], structure_cfg: float = 3.0, **solver) -> Path:
    result = {"weights": "g.pt", "vae": "v.pt", "steps": 25, "targets": generation_seeds.TARGETS,
              "refs": {n: 10 for r in runs.values() for n in r},
              "settings": [{"cfg": 3.0, "structure_cfg": structure_cfg, **solver, "runs": [
                  {"seed": seed, "classes": {n: {"1nna": v, "cov": 0.5} for n, v in r.items()}, "seconds": {}}
                  for seed, r in runs.items()]}]}
    generation_seeds.write_result(path, result)
    return path / "seeds.json"


def test_sweeps_of_one_generator_merge_by_setting_and_seed(tmp_path):
    a = _sweep(tmp_path / "a", {0: {"box": 0.7, "tube": 0.8}})
    b = _sweep(tmp_path / "b", {1: {"tube": 0.76}, 2: {"tube": 0.78}})
    c = _sweep(tmp_path / "c", {0: {"tube": 0.9}}, structure_cfg=5.0)
    generation_seeds.main(["--merge", str(a), str(b), str(c), "--out", str(tmp_path / "m")])
    m = generation_seeds.json.loads((tmp_path / "m" / "seeds.json").read_text())
    by = {s["structure_cfg"]: s for s in m["settings"]}
    assert sorted(by) == [3.0, 5.0] and by[3.0]["seeds"] == [0, 1, 2]
    tube, box = by[3.0]["summary"]["tube"], by[3.0]["summary"]["box"]
    assert tube["seeds"] == 3 and tube["1nna_mean"] == pytest.approx(0.78)
    assert box["seeds"] == 1 and box["1nna_mean"] == pytest.approx(0.7)
    assert by[3.0]["summary"]["mean"]["classes"] == ["tube"]   # the classes every seed scored
    assert by[5.0]["summary"]["tube"]["1nna_mean"] == pytest.approx(0.9)
    other = _sweep(tmp_path / "d", {0: {"box": 0.7}})
    other.write_text(other.read_text().replace('"g.pt"', '"h.pt"'))
    with pytest.raises(SystemExit, match="different generators"):
        generation_seeds.main(["--merge", str(a), str(other), "--out", str(tmp_path / "n")])


def test_stage_one_solvers_are_settings_of_their_own(tmp_path):
    """An older file (no solver keys) is Euler at the sweep's steps, so it merges with an explicit one;
    Heun stays apart."""
    old = _sweep(tmp_path / "a", {0: {"tube": 0.8}})
    euler = _sweep(tmp_path / "b", {1: {"tube": 0.7}}, structure_sampler="euler", structure_steps=25)
    heun = _sweep(tmp_path / "c", {0: {"tube": 0.6}, 1: {"tube": 0.7}}, structure_sampler="heun",
                  structure_steps=13)
    generation_seeds.main(["--merge", str(old), str(euler), str(heun), "--out", str(tmp_path / "m")])
    m = generation_seeds.json.loads((tmp_path / "m" / "seeds.json").read_text())
    by = {(s["structure_sampler"], s["structure_steps"]): s for s in m["settings"]}
    assert sorted(by) == [("euler", 25), ("heun", 13)]
    assert by[("euler", 25)]["seeds"] == [0, 1]
    assert by[("heun", 13)]["summary"]["tube"]["1nna_mean"] == pytest.approx(0.65)


def test_record_keeps_the_card_to_the_files_default_solver(tmp_path):
    """--record refuses a setting whose stage-1 solver is not the file's default; --set-sampling makes it
    the default, and the card and topomesh-generate follow."""
    from tests.generation.nets import VAE_ID, small_generator
    from topomesh.generation.weights import load_generator, save_generator, stage1_sampling

    g = tmp_path / "g.pt"
    save_generator(g, small_generator(), VAE_ID)
    heun = _sweep(tmp_path / "c", {0: {"tube": 0.6}, 1: {"tube": 0.7}}, structure_sampler="heun",
                  structure_steps=13)
    heun.write_text(heun.read_text().replace('"g.pt"', generation_seeds.json.dumps(str(g))))
    with pytest.raises(SystemExit, match="the file's default is euler x25; pass --set-sampling"):
        generation_seeds.main(["--merge", str(heun), "--out", str(tmp_path / "n"), "--record"])
    with pytest.raises(SystemExit):
        generation_seeds.main(["--merge", str(heun), "--out", str(tmp_path / "n"), "--set-sampling"])
    generation_seeds.main(["--merge", str(heun), "--out", str(tmp_path / "n"), "--record", "--set-sampling"])
    _, info = load_generator(g)
    assert stage1_sampling(info) == ("heun", 13)
    seeds = info.provenance["evaluation_seeds"]
    assert (seeds["structure_sampler"], seeds["structure_steps"], seeds["seeds"]) == ("heun", 13, [0, 1])
    card = (tmp_path / "MODEL_CARD.md").read_text()
    assert "stage 1 Heun steps 13, stage 2 Euler steps 25" in card and "| tube | 0.65 |" in card
    generation_seeds.main(["--merge", str(heun), "--out", str(tmp_path / "n"), "--record"])  # now the default


def test_a_file_that_is_not_a_references_file_is_refused(tmp_path):
    torch.save({"points": []}, tmp_path / "other.pt")
    with pytest.raises(SystemExit, match=r"other\.pt: not a references file"):
        generation_seeds.main(["--refs", str(tmp_path / "other.pt"), "--out", str(tmp_path / "o")])


def test_record_needs_one_setting_with_every_class_at_every_seed(tmp_path):
    a = _sweep(tmp_path / "a", {0: {"box": 0.7, "tube": 0.8}})
    b = _sweep(tmp_path / "b", {1: {"tube": 0.76}})
    with pytest.raises(SystemExit, match="found 0"):   # box was scored at seed 0 only
        generation_seeds.main(["--merge", str(a), str(b), "--out", str(tmp_path / "m"), "--record"])
    c = _sweep(tmp_path / "c", {0: {"tube": 0.8}, 1: {"tube": 0.76}}, structure_cfg=5.0)
    with pytest.raises(SystemExit, match="found 0"):   # tube alone at both seeds is not every class
        generation_seeds.main(["--merge", str(a), str(c), "--out", str(tmp_path / "n"), "--record"])
