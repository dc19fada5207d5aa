"""Prepare the training corpus (``data=corpus``) at one or more resolutions ahead of training, and
report meshes per second per source and resolution (the first run on an empty cache is the figure;
a rerun verifies and skips).

    python scripts/prepare_corpus.py --res 32 64 --workers 2                  # this CPU
    python scripts/prepare_corpus.py --res 128 256 --device cuda --workers 8  # one GPU
    python scripts/prepare_corpus.py --res 64 --override data.source.sources.cad.source.num_shapes=200
    python scripts/prepare_corpus.py --res 64 --experiment corpus_vae_cpu_64  # what that run will read

Items go to the usual cache (``paths.cache_dir``), so ``python train.py data=corpus`` finds them
prepared. The cache is keyed by the data settings (samples per item, remesher, sources), so prepare
with the ``--experiment`` the run will use, or its items are prepared a second time. Writes the
figures as JSON with ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def compose_config(experiment: str | None, overrides: list[str]):
    """conf/train.yaml with ``data=corpus`` (or the experiment's data), as the training run composes it."""
    from hydra import compose, initialize_config_dir

    from topomesh.cli.common import CONF_DIR

    head = [f"experiment={experiment}"] if experiment else ["data=corpus"]
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="train", overrides=[*head, f"paths.root_dir={REPO}", *overrides])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--res", type=int, nargs="+", default=[32, 64])
    ap.add_argument("--device", default="cpu", help="the remesher's device (cpu or cuda)")
    ap.add_argument("--workers", type=int, default=2, help="preparation processes (0: in this process)")
    ap.add_argument("--experiment", default=None, help="the experiment the training run will use")
    ap.add_argument("--override", nargs="*", default=[], help="Hydra overrides of conf/train.yaml")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)

    from hydra.utils import instantiate

    from topomesh.data import manifest as mf

    cfg = compose_config(a.experiment, [f"remesher.device={a.device}", f"data.prepare_workers={a.workers}",
                                        *a.override])
    dm = instantiate(cfg.data)
    rows = []
    for res in a.res:
        settings = dm.settings(res)
        for name, entry in dm.source.entries.items():
            t0 = time.perf_counter()
            root = entry["source"].prepared_root(settings, dm.cache_dir, workers=a.workers, progress=True)
            sec = time.perf_counter() - t0
            n = len(mf.read_manifest(root))
            failed = len(mf.current_failures(root, {r["id"] for r in mf.read_manifest(root)}))
            rows.append({"source": name, "res": res, "device": a.device, "workers": a.workers, "items": n,
                         "failed": failed, "seconds": sec, "meshes_per_s": n / sec if sec else float("nan")})
            print(json.dumps(rows[-1]), flush=True)
            if a.out:  # after every row: a job stopped at its time limit keeps what it measured
                a.out.parent.mkdir(parents=True, exist_ok=True)
                a.out.write_text(json.dumps(rows, indent=2))
        t0 = time.perf_counter()
        root = dm.prepared_root(res)
        parts = dm.split_records(mf.read_manifest(root))
        print(f"res {res}: corpus {root} ({time.perf_counter() - t0:.1f} s to join); "
              + ", ".join(f"{k} {len(v)}" for k, v in parts.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
