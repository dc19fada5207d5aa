"""One place that initialises warp for topomesh: quiet by default (warp otherwise prints its banner
and a line per module load into every CLI's output); ``TOPOMESH_WARP_VERBOSE=1`` restores them."""

from __future__ import annotations

import functools
import os

import warp as wp


def init_warp() -> None:
    """Idempotent ``wp.init()`` with topomesh's logging preference."""
    quiet = os.environ.get("TOPOMESH_WARP_VERBOSE", "0") in ("", "0", "false")
    wp.config.quiet = quiet
    wp.config.log_level = wp.LOG_WARNING if quiet else wp.LOG_INFO
    wp.init()


@functools.cache  # asked on every codec call and CPU ray cast; the install does not change in a process
def warp_cpu_available() -> bool:
    """Whether warp can compile and run kernels on the CPU (its LLVM/Clang library is installed; a
    stripped install, e.g. a CUDA-only bundle, lacks it)."""
    init_warp()
    return bool(wp.is_cpu_available())
