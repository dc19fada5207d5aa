"""The one check of a grid resolution: a power of two (the encoder halves it, the curriculum doubles it)."""

from __future__ import annotations

MIN_RESOLUTION = 8  # the remesher's smallest grid


def is_power_of_two(x) -> bool:
    """True for an int (not a bool) 1, 2, 4, 8, ..."""
    return isinstance(x, int) and not isinstance(x, bool) and x > 0 and not x & (x - 1)


def check_resolution(res, name: str = "res", minimum: int = MIN_RESOLUTION,
                     error: type[Exception] = ValueError) -> int:
    """``res`` if it is a power of two >= ``minimum``, else ``error`` naming ``name`` (the config key)."""
    if not is_power_of_two(res) or res < minimum:
        raise error(f"{name} must be a power of two >= {minimum} (e.g. 16, 32, 64, 128), got {res!r}")
    return res
