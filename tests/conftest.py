"""Shared fixtures: the device parametrisation and the shared real meshes."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tests.helpers import meshes_dir


def _cuda_param():
    return pytest.param(
        "cuda",
        marks=[pytest.mark.gpu, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")],
    )


@pytest.fixture(params=["cpu", _cuda_param()])
def device(request) -> torch.device:
    """cpu, and cuda (marked gpu, skipped without a GPU)."""
    return torch.device(request.param)


@pytest.fixture(autouse=True)
def _single_thread():
    """Run tests single-threaded: their tensors are tiny, so intra-op threads only add
    synchronisation, and on shared or oversubscribed CI cores spinning threads slow them 10-50x."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def shared_meshes() -> Path:
    d = meshes_dir()
    if not (d / "MANIFEST.md").exists():
        pytest.skip(f"shared test meshes not found at {d} (set TOPOMESH_MESHES to their folder)")
    return d


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    """One procedural / prepared cache for the whole session (items are content-keyed)."""
    return tmp_path_factory.mktemp("topomesh-cache")
