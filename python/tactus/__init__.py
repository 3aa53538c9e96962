"""Tactus from Python: set trajectory and force targets, read status, stream telemetry.

Talks to ``tactusd`` through the same iceoryx2 shared-memory services as the ``tactus``
command line, with the same messages (``core/src/wire/messages.rs``, described in
``wire.json`` and checked against ctypes' layout at import)::

    from tactus import Tactus
    arm = Tactus("lab")
    arm.move_point([0.56, -0.068, 0.0458], force=5.0, normal=[0, 0, 1])
    for s in arm.stream(duration=2.0):
        print(s.time_s, s.force_n, s.pos_err_m)
"""

from ._wire import LayoutError, SCHEMA_VERSION
from .client import (
    COLUMNS, NoDaemon, NotInGroup, Rejected, Status, Tactus, TactusError, Tick, ticks_to_pandas, to_numpy, to_pandas,
)

__all__ = [
    "COLUMNS",
    "LayoutError",
    "NoDaemon",
    "NotInGroup",
    "Rejected",
    "SCHEMA_VERSION",
    "Status",
    "Tactus",
    "TactusError",
    "Tick",
    "ticks_to_pandas",
    "to_numpy",
    "to_pandas",
]
