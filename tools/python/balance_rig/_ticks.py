"""The tick state's layout as a NumPy dtype, and the CSV export's columns
as a pandas DataFrame."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from . import _native

if TYPE_CHECKING:  # pandas is imported when a DataFrame is made: a live script starts sooner
    import pandas as pd

#: ``rig::TickState`` (docs/ipc.md, "TickState"): each field at its offset,
#: the host's byte order, 224 bytes. ``align=True`` lays it out as the
#: daemon's ``#[repr(C)]`` struct does.
TICK_DTYPE = np.dtype(
    [
        ("version", np.uint32),
        ("state", np.uint32),
        ("seq", np.uint64),
        ("time_ns", np.uint64),
        ("tick", np.uint64),
        ("counts", np.int64),
        ("q", np.float64),
        ("qd", np.float64),
        ("u", np.float64),
        ("tau_hat", np.float64),
        ("v_cmd", np.float64),
        ("v_applied", np.float64),
        ("pxc", np.float64),
        ("pxm", np.float64),
        ("pym", np.float64),
        ("cell_force", np.float64, (4,)),
        ("cell_raw", np.int32, (4,)),
        ("faults", np.uint32),
        ("warnings", np.uint32),
        ("flags", np.uint32),
        ("wake_latency_ns", np.uint32),
        ("work_ns", np.uint32),
        ("skipped", np.uint32),
        ("truth_q", np.float64),
        ("truth_qd", np.float64),
        ("truth_tau_p", np.float64),
        ("truth_zmp", np.float64),
        ("calibration_hash", np.uint64),
    ],
    align=True,
)
assert TICK_DTYPE.itemsize == _native.TICK_STATE_SIZE, "TICK_DTYPE is not the daemon's TickState"

#: The CSV export's columns (daq-export), with their units, in order.
CSV_COLUMNS: tuple[str, ...] = tuple(_native.CSV_HEADER.split(","))

#: Supervisor states by code (docs/ipc.md).
STATES = ("disabled", "armed", "balancing", "FAULT")


def ticks_array(raw: bytes) -> np.ndarray:
    """``TickState`` records back to back as a structured array (no copy)."""
    return np.frombuffer(raw, dtype=TICK_DTYPE)


def ticks_frame(columns: dict[str, Any], t0_ns: int = 0) -> pd.DataFrame:
    """The CSV columns built in Rust as a DataFrame; ``attrs['t0_ns']`` is
    the time of ``t_s = 0``."""
    import pandas as pd

    frame = pd.DataFrame(columns, columns=list(CSV_COLUMNS), copy=False)
    frame.attrs["t0_ns"] = t0_ns
    return frame
