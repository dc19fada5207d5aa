"""Execution backends for dataset preparation: a local process pool, or Ray tasks.

Both yield one record per item as items finish (the parent alone writes the manifest). A worker
that dies (a crash inside native code, the OOM killer) costs only its in-flight items, which come
back as failure records; the pool is rebuilt and the run goes on.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from tqdm import tqdm

from topomesh.data.prepare_types import Item, PrepareSettings
from topomesh.data.worker import prepare_item


def _dead_worker(item: Item, exc: BaseException) -> dict:
    return {"failed": True, "id": item.id, "source": item.source, "error": "WorkerDied",
            "reason": f"worker process died while preparing this item ({type(exc).__name__})"}


def run_items(items: list[Item], out: str, settings: PrepareSettings, *, workers: int = 1, backend: str = "local",
              progress: bool = True) -> Iterator[dict]:
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if workers < 0:
        raise ValueError(f"workers must be >= 0 (0 = in this process), got {workers}")
    bar = tqdm(total=len(items), desc=f"prepare ({backend}, {workers} worker{'s' * (workers > 1)})", unit="mesh",
               disable=not progress, dynamic_ncols=True)
    failed = 0
    runner = _run_ray if backend == "ray" else _run_inline if workers == 0 else _run_local
    try:
        for rec in runner(items, out, settings, workers):
            failed += bool(rec.get("failed"))
            bar.update(1)
            bar.set_postfix(failed=failed)
            yield rec
    finally:
        bar.close()


def _worker_init(threads: int) -> None:
    """Give each worker its share of the cores: torch's default (all cores per process) makes N
    workers oversubscribe the machine N-fold, which spinning intra-op threads turn into a slowdown."""
    import torch

    torch.set_num_threads(threads)


def _prepare_in_ray(item: Item, out: str, settings: PrepareSettings) -> dict:
    _worker_init(1)  # a Ray task holds one CPU
    return prepare_item(item, out, settings)


def _run_inline(items, out, settings, workers) -> Iterator[dict]:
    """Sequentially in this process (workers=0): for debugging and small jobs."""
    for it in items:
        yield prepare_item(it, out, settings)


def _run_local(items, out, settings, workers) -> Iterator[dict]:
    queue = list(reversed(items))
    ctx = mp.get_context("spawn")  # fork is unsafe with warp / CUDA state in the parent
    while queue:
        threads = max(1, (os.cpu_count() or 1) // workers)
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                                 initargs=(threads,)) as pool:
            running = {}
            try:
                while queue or running:
                    while queue and len(running) < 2 * workers:
                        it = queue.pop()
                        running[pool.submit(prepare_item, it, out, settings)] = it
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        it = running.pop(fut)
                        yield fut.result()
            except BrokenProcessPool as exc:
                for fut, it in running.items():  # the ones that finished before the crash still count
                    if fut.done() and not fut.cancelled() and fut.exception() is None:
                        yield fut.result()
                    else:
                        yield _dead_worker(it, exc)


def _run_ray(items, out, settings, workers) -> Iterator[dict]:
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError("backend 'ray' needs the ray package: pip install 'topomesh[ray]'") from exc
    started = not ray.is_initialized()
    if started:
        address = os.environ.get("RAY_ADDRESS")  # a cluster when set, else a local instance
        ray.init(address=address, num_cpus=None if address else max(workers, 1), include_dashboard=False,
                 log_to_driver=False, ignore_reinit_error=True)
    gpus = 1 if settings.device.startswith("cuda") else 0
    task = ray.remote(num_cpus=1, num_gpus=gpus, max_retries=0)(_prepare_in_ray)
    try:
        queue = list(reversed(items))
        running = {}
        while queue or running:
            while queue and len(running) < 2 * max(workers, 1):
                it = queue.pop()
                running[task.remote(it, out, settings)] = it
            ready, _ = ray.wait(list(running), num_returns=1)
            for ref in ready:
                it = running.pop(ref)
                try:
                    yield ray.get(ref)
                except ray.exceptions.RayError as exc:  # the task's worker died
                    yield _dead_worker(it, exc)
    finally:
        if started:
            ray.shutdown()
