"""A pickled object that runs code when unpickled: what the weights loaders must refuse."""

from __future__ import annotations

RAN: list[str] = []  # non-empty once a Payload has been unpickled


def _record_call():
    RAN.append("unpickled code ran")
    return {}


class Payload:
    """A custom class: unpickling it would run ``_record_call``."""

    def __reduce__(self):
        return _record_call, ()
