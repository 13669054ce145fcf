"""balance_rig: the balance rig from Python, on the project's own Rust.

- :class:`Rig` commands a running ``daqd`` (every ``daqctl`` command) and
  reads its live state (:meth:`Rig.status`, :meth:`Rig.health`,
  :meth:`Rig.subscribe`, :meth:`Rig.capture`);
- :func:`read_record` reads an MCAP record into pandas, CRC-checked, with
  its loss report;
- :func:`lockstep` runs the mock rig in virtual time with a given
  configuration (and records it, when asked);
- :func:`identify` identifies the rig's model from a record of an
  excitation run, as ``daq-ident`` does.

docs/python.md has the guide.
"""

from ._native import (
    DamagedRecordError,
    IdentificationError,
    NoDaemonError,
    NotMcapError,
    RecordError,
    RigError,
    TruncatedRecordError,
)
from ._ticks import CSV_COLUMNS, STATES, TICK_DTYPE, ticks_array
from .ident import Identification, Truth, identify
from .live import Capture, Event, Health, Subscription, TickState
from .records import Loss, Record, read_record
from .rig import KINDS, RefusedError, Reply, Rig
from .sim import lockstep

__all__ = [
    "CSV_COLUMNS",
    "Capture",
    "DamagedRecordError",
    "Event",
    "Health",
    "Identification",
    "IdentificationError",
    "KINDS",
    "Loss",
    "NoDaemonError",
    "NotMcapError",
    "Record",
    "RecordError",
    "RefusedError",
    "Reply",
    "Rig",
    "RigError",
    "STATES",
    "Subscription",
    "TICK_DTYPE",
    "TickState",
    "TruncatedRecordError",
    "Truth",
    "identify",
    "lockstep",
    "read_record",
    "ticks_array",
]
