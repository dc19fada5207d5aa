"""How much of a generator's per-class score is sampling noise, and which guidance scale suits it: the
generator's test (``generation.evaluate.evaluate_generator``, the same samples for a seed) repeated over
sampling seeds and guidance settings, against one fixed set of held-out shapes.

    python scripts/generation_seeds.py --run RUN --save-refs refs64.pt        # a run's test split, saved
    python scripts/generation_seeds.py --refs refs64.pt --res 64 --seeds 0 1 2 3 \\
        --structure-cfg 3 1.5 5 --device cuda --out docs/generation/seeds64
    python scripts/generation_seeds.py --refs refs64.pt --structure-sampler heun --structure-steps 13 --out heun
    python scripts/generation_seeds.py --refs refs64.pt --classes tube --seeds 5 6 --out more   # one class
    python scripts/generation_seeds.py --merge docs/generation/seeds64/seeds.json more/seeds.json --out all

``--run`` rebuilds the run's data module from its ``config.yaml`` (the latent cache must be there);
``--save-refs`` writes the held-out point clouds, so that a machine without the cache can score
(``--refs``). ``--classes`` scores a subset, each class with the samples it gets in the full test, and
``--merge`` joins sweeps of one generator by setting and seed. Writes ``seeds.json`` to ``--out``
(rewritten after every run): every (setting, seed) run's per-class metrics, and per setting and class
the mean, standard deviation, minimum and maximum over seeds of 1-NNA and COV, and the share of seeds
that meet the targets (1-NNA <= 0.75, COV >= 0.4).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import time
from pathlib import Path

import torch

from topomesh.generation.evaluate import Reference, evaluate_generator
from topomesh.generation.weights import check_vae, load_generator, shipped_generator, stage1_sampling
from topomesh.pretrained.weights import load_autoencoder, torch_load_safe
from topomesh.utils.files import atomic_write

TARGETS = {"1nna": 0.75, "cov": 0.4}   # issue 19: 1-NNA at most 0.75 and COV at least 0.4 per class


def run_references(run: Path) -> dict[str, list[Reference]]:
    """The held-out shapes of a generator run's test split, per class (``image_conditioning.test_items``:
    its saved config rebuilds the data module, as the run's test does)."""
    from image_conditioning import test_items  # a script beside this one

    refs: dict[str, list[Reference]] = {}
    for it in test_items(run):
        refs.setdefault(it["label"], []).append(Reference(it["ref_points"].float(), float(it["sharp_frac"])))
    return refs


def save_references(path: Path, refs: dict[str, list[Reference]], source: str) -> None:
    torch.save({"source": source, "classes": {name: {"points": [r.points for r in rs],
                                                      "sharp": [r.sharp_frac for r in rs]}
                                               for name, rs in refs.items()}}, path)


def load_references(path: Path) -> dict[str, list[Reference]]:
    obj = torch_load_safe(path)
    if not isinstance(obj, dict) or not isinstance(obj.get("classes"), dict):
        raise SystemExit(f"{path}: not a references file of this script (no 'classes')")
    return {name: [Reference(p.float(), float(s)) for p, s in zip(c["points"], c["sharp"], strict=True)]
            for name, c in obj["classes"].items()}


def summarise(runs: list[dict], names: list[str] | None = None) -> dict[str, dict]:
    """Per class (``names``, default the first run's) over seeds: mean, sd, min, max of 1-NNA and COV,
    the share of seeds on target, and the mean over classes."""
    out: dict[str, dict] = {}
    names = list(runs[0]["classes"]) if names is None else names
    for name in names:
        row: dict[str, float] = {"seeds": len(runs)}
        for key, target in TARGETS.items():
            vals = [r["classes"][name][key] for r in runs]
            row.update({f"{key}_mean": statistics.fmean(vals), f"{key}_min": min(vals), f"{key}_max": max(vals),
                        f"{key}_sd": statistics.stdev(vals) if len(vals) > 1 else 0.0})
            ok = [v <= target if key == "1nna" else v >= target for v in vals]
            row[f"{key}_on_target"] = sum(ok) / len(ok)
        out[name] = row
    means = [statistics.fmean(r["classes"][n]["1nna"] for n in names) for r in runs]
    out["mean"] = {"classes": names, "1nna_mean": statistics.fmean(means),
                   "1nna_sd": statistics.stdev(means) if len(means) > 1 else 0.0}
    return out


def setting_of(s: dict, steps: int) -> dict:
    """A setting's sampling parameters; files written before stage 1 had a solver and steps of its own
    used Euler at the sweep's steps."""
    return {"cfg": s["cfg"], "structure_cfg": s["structure_cfg"],
            "structure_sampler": s.get("structure_sampler", "euler"),
            "structure_steps": s.get("structure_steps", steps)}


def setting_key(s: dict) -> tuple:
    return s["cfg"], s["structure_cfg"], s["structure_sampler"], s["structure_steps"]


def setting_name(s: dict) -> str:
    return (f"cfg {s['cfg']} structure_cfg {s['structure_cfg']} structure {s['structure_sampler']} "
            f"x{s['structure_steps']}")


def merge(paths: list[Path]) -> dict:
    """One result of several sweeps of the same generator: each setting's runs, by seed (a seed scored
    twice is kept once; the samples are the same), summarised again."""
    parts = [json.loads(Path(p).read_text()) for p in paths]
    if len({p["weights"] for p in parts}) > 1:
        raise SystemExit(f"--merge: the files score different generators: {sorted({p['weights'] for p in parts})}")
    settings: dict[tuple, dict] = {}
    for part in parts:
        for s in part["settings"]:
            params = setting_of(s, part["steps"])
            into = settings.setdefault(setting_key(params), {**params, "runs": {}})
            for run in s["runs"]:
                got = into["runs"].setdefault(run["seed"], {"seed": run["seed"], "classes": {},
                                                            "seconds": run["seconds"]})
                got["classes"].update(run["classes"])
    out = {**{k: parts[0][k] for k in ("weights", "vae", "steps", "targets")}, "merged": [str(p) for p in paths],
           "refs": {k: v for part in parts for k, v in part["refs"].items()}, "settings": []}
    for s in settings.values():
        runs = [s["runs"][seed] for seed in sorted(s["runs"])]
        names = set.intersection(*(set(r["classes"]) for r in runs))
        # a class scored at only some seeds is summarised over the seeds that have it
        summary = {n: summarise([r for r in runs if n in r["classes"]], [n])[n]
                   for n in sorted({n for r in runs for n in r["classes"]})}
        if names:
            summary["mean"] = summarise(runs, sorted(names))["mean"]
        out["settings"].append({**setting_of(s, out["steps"]), "seeds": sorted(s["runs"]), "runs": runs,
                                "summary": summary})
    return out


def record(result: dict, set_sampling: bool = False) -> None:
    """Store the summary of the setting whose every class has every seed in the generator file it
    scored (``evaluation_seeds``), and regenerate the file's model card. The setting's stage-1 solver
    and steps must be the file's default (``weights.stage1_sampling``), or, with ``set_sampling``,
    become it (provenance ``sampling``), so that the card scores what ``topomesh-generate`` samples."""
    from topomesh.generation.model_card import write_card
    from topomesh.generation.weights import card_path, update_provenance

    def complete(s: dict) -> bool:  # every held-out class, each at every seed of the setting
        classes = {n: m for n, m in s["summary"].items() if n != "mean"}
        return set(classes) == set(result["refs"]) and all(m["seeds"] == len(s["seeds"]) for m in classes.values())

    full = [s for s in result["settings"] if complete(s) and len(s["seeds"]) > 1]
    if len(full) != 1:
        raise SystemExit(f"--record: need exactly one setting with every class at every seed (and two or more "
                         f"seeds), found {len(full)}")
    s = full[0]
    keys = ("1nna_mean", "1nna_sd", "1nna_min", "1nna_max", "cov_mean", "cov_sd", "seeds")
    stage1 = (s["structure_sampler"], s["structure_steps"])
    sampler, steps = stage1_sampling(load_generator(result["weights"])[1])
    entries = {}
    if set_sampling:
        entries["sampling"] = dict(zip(("structure_sampler", "structure_steps"), stage1, strict=True))
    elif stage1 != (sampler, steps or result["steps"]):
        raise SystemExit(f"--record: this setting samples stage 1 with {stage1[0]} x{stage1[1]}, the file's default is "
                         f"{sampler} x{steps or result['steps']}; pass --set-sampling to make the setting's its "
                         "default")
    entries["evaluation_seeds"] = {
        "cfg": s["cfg"], "structure_cfg": s["structure_cfg"], "steps": result["steps"], "seeds": s["seeds"],
        "structure_sampler": stage1[0], "structure_steps": stage1[1],
        "classes": {n: {k: m[k] for k in keys} for n, m in s["summary"].items() if n != "mean"}}
    update_provenance(result["weights"], entries)
    print(f"recorded in {result['weights']}; card {write_card(result['weights'], card_path(result['weights']))}")


def write_result(out: Path, result: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "seeds.json", (json.dumps(result, indent=1) + "\n").encode())


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", type=Path, help="a generator run whose test split holds the held-out shapes")
    src.add_argument("--refs", type=Path, help="a references file written by --save-refs")
    src.add_argument("--merge", type=Path, nargs="+", help="seeds.json files of one generator: their runs, joined")
    ap.add_argument("--save-refs", type=Path, default=None, help="write the held-out shapes here and stop")
    ap.add_argument("--weights", type=Path, default=None, help="generator file (default: the shipped one for --res)")
    ap.add_argument("--res", type=int, default=64, help="which shipped generator (32 or 64) without --weights")
    ap.add_argument("--vae", default=None, help="the VAE to decode with (default: the shipped one)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--cfg", type=float, nargs="+", default=[3.0], help="guidance scales (both stages)")
    ap.add_argument("--structure-cfg", type=float, nargs="+", default=[None],
                    help="stage 1's guidance scales (default: --cfg's)")
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--structure-sampler", nargs="+", default=[None], choices=["euler", "heun"],
                    help="stage 1's ODE solvers (default: the generator file's, as topomesh-generate samples, else "
                         "euler; stage 2 keeps Euler)")
    ap.add_argument("--structure-steps", type=int, nargs="+", default=[None],
                    help="stage 1's steps (default: the file's for its solver, else --steps; heun takes two "
                         "velocity calls a step)")
    ap.add_argument("--classes", nargs="+", default=None,
                    help="score only these classes (each keeps the samples it gets in the full test)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--record", action="store_true",
                    help="with --merge: store the summary of the setting that all classes have at every seed in "
                         "the generator file's provenance (evaluation_seeds) and regenerate its model card")
    ap.add_argument("--set-sampling", action="store_true",
                    help="with --record: make that setting's stage-1 solver and steps the file's default "
                         "(provenance 'sampling', which topomesh-generate uses)")
    args = ap.parse_args(argv)
    if args.set_sampling and not args.record:
        ap.error("--set-sampling needs --record")
    torch.set_num_threads(args.threads)
    if args.merge:
        if args.out is None:
            ap.error("--merge needs --out")
        result = merge(args.merge)
        write_result(args.out, result)
        if args.record:
            record(result, set_sampling=args.set_sampling)
        return
    refs = run_references(args.run) if args.run else load_references(args.refs)
    if args.save_refs:
        save_references(args.save_refs, refs, str(args.run or args.refs))
        print(f"{args.save_refs}: " + ", ".join(f"{n} {len(r)}" for n, r in refs.items()))
        return
    if args.out is None:
        ap.error("--out is required unless --save-refs")
    dev = torch.device(args.device)
    gen, info = load_generator(args.weights or shipped_generator(args.res), dev)
    vae, vinfo = load_autoencoder(args.vae, dev)
    check_vae(info, vae, vinfo.path)
    unknown = set(args.classes or []) - set(refs)
    if unknown:
        raise SystemExit(f"--classes: no held-out shapes of {sorted(unknown)} (there are {sorted(refs)})")
    # a class left out keeps its place with no shapes: the test seeds class k's samples with seed + 7919 k
    refs = {n: [Reference(r.points.to(dev), r.sharp_frac) for r in rs] if not args.classes or n in args.classes else []
            for n, rs in refs.items()}
    result = {"weights": str(info.path), "vae": str(vinfo.path), "device": str(dev), "steps": args.steps,
              "seeds": args.seeds, "targets": TARGETS, "refs": {n: len(r) for n, r in refs.items() if r},
              "settings": []}
    settings, t0 = result["settings"], time.perf_counter()
    for cfg, scfg, sampler, ssteps in itertools.product(args.cfg, args.structure_cfg, args.structure_sampler,
                                                        args.structure_steps):
        sampler, ssteps = stage1_sampling(info, sampler, ssteps)
        settings.append({"cfg": cfg, "structure_cfg": cfg if scfg is None else scfg, "structure_sampler": sampler,
                         "structure_steps": ssteps or args.steps, "runs": []})
    # seeds outermost: a sweep cut short has compared every setting on its first seeds
    for seed in args.seeds:
        for setting in settings:
            res = evaluate_generator(gen, vae, refs, steps=args.steps, cfg=setting["cfg"],
                                     structure_cfg=setting["structure_cfg"], seed=seed,
                                     structure_steps=setting["structure_steps"],
                                     structure_sampler=setting["structure_sampler"])
            setting["runs"].append({"seed": seed, "classes": res["classes"], "seconds": res["seconds"]})
            setting["summary"] = summarise(setting["runs"])
            write_result(args.out, result)  # after every run: a sweep cut short keeps what it scored
            print(f"seed {seed} {setting_name(setting)}: "
                  + ", ".join(f"{n} {m['1nna']:.3f}" for n, m in res["classes"].items())
                  + f" ({time.perf_counter() - t0:.0f} s)", flush=True)
    for s in settings:
        print(f"{setting_name(s)}: " + ", ".join(
            f"{n} {v['1nna_mean']:.3f}±{v['1nna_sd']:.3f}" for n, v in s["summary"].items()))


if __name__ == "__main__":
    main()
