"""The daemon's live services: the tick state as NumPy structured arrays
with the gaps counted (docs/ipc.md D5), the health reports and events as
dataclasses, and captures of a stretch of them."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, fields
from typing import Any, Iterator

import numpy as np

from . import _native
from ._ticks import STATES, ticks_array, ticks_frame
from .records import Loss, Record, messages_frame, read_record


def _state_name(code: int) -> str:
    return STATES[code] if 0 <= code < len(STATES) else "?"


@dataclass(frozen=True)
class TickState:
    """One tick of the loop (``rig::TickState``, docs/ipc.md): SI units,
    ``time_ns`` CLOCK_MONOTONIC (virtual in lockstep)."""

    version: int
    state: int
    seq: int
    time_ns: int
    tick: int
    counts: int
    q: float
    qd: float
    u: float
    tau_hat: float
    v_cmd: float
    v_applied: float
    pxc: float
    pxm: float
    pym: float
    cell_force: tuple[float, float, float, float]
    cell_raw: tuple[int, int, int, int]
    faults: int
    warnings: int
    flags: int
    wake_latency_ns: int
    work_ns: int
    skipped: int
    truth_q: float
    truth_qd: float
    truth_tau_p: float
    truth_zmp: float
    calibration_hash: int

    @property
    def state_name(self) -> str:
        """``disabled``, ``armed``, ``balancing`` or ``FAULT``."""
        return _state_name(self.state)

    @classmethod
    def from_record(cls, r: np.void) -> "TickState":
        """From one element of a :data:`TICK_DTYPE` array."""
        values: dict[str, Any] = {}
        for f in fields(cls):
            v = r[f.name]
            values[f.name] = tuple(v.tolist()) if isinstance(v, np.ndarray) else v.item()
        return cls(**values)


@dataclass(frozen=True)
class Health:
    """A health report (``rig::Health``, docs/ipc.md): once a second,
    cumulative since start."""

    version: int
    state: int
    seq: int
    time_ns: int
    ticks: int
    overruns: int
    skipped: int
    missing_samples: int
    sensor_errors: int
    publish_failures: int
    wake_us: list[float]
    work_us: list[float]
    wake_log2_us: list[int]
    faults: int
    rt_granted: int
    link_state: int
    board_status: int
    link_frames: int
    link_crc_errors: int
    link_framing_errors: int
    link_lost_samples: int
    link_late_samples: int
    link_reconnects: int
    board_faults: int
    board_clock_ppm: float
    trip_bits: int
    trip_misses: int
    trip_tick_seq: int
    trip_q: float
    trip_qd: float
    trip_longest_stall_ns: int
    trip_sensor_fails: int
    trip_zmp_ticks: int
    trip_board: int
    trip_reserved: int

    @property
    def state_name(self) -> str:
        """The supervisor state's name."""
        return _state_name(self.state)


@dataclass(frozen=True)
class Event:
    """An event (``rig::Event``): kind 1 state, 2 fault, 3 command applied,
    4 stop, 5 the daemon's recorder failed (docs/ipc.md E1-E5)."""

    version: int
    kind: int
    seq: int
    time_ns: int
    tick_seq: int
    state: int
    faults: int
    code: int
    reserved: int


def payload_of(cls: type, d: dict[str, Any]) -> Any:
    """A payload's dataclass from its JSON object (the recorder's encoding)."""
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in d.items() if k in names})


class Subscription:
    """A subscription to the tick state. Iterate it for one tick at a time,
    or take batches as NumPy structured arrays (:data:`TICK_DTYPE`) with
    :meth:`receive` and :meth:`last`. ``lost`` counts the ticks missed
    (a ``seq`` gap, docs/ipc.md D5); ``restarts`` the times ``seq`` went
    back (the daemon restarted). The service is opened, never created
    (docs/ipc.md O1), waiting up to ``wait`` s for the daemon to create it;
    none by then raises :class:`NoDaemonError`."""

    def __init__(self, prefix: str = "rig/", root: str = "", buffer: int = 1024, wait: float = 0.0) -> None:
        self._stream = _native.StateStream(prefix, root, buffer, wait)

    def receive(self, max: int = 65536, timeout: float = 0.0) -> np.ndarray:
        """The ticks that came, up to ``max``, waiting up to ``timeout`` s
        for the first (an empty array if none came)."""
        return ticks_array(self._stream.receive(max, timeout))

    def last(self, n: int, timeout: float = 10.0) -> np.ndarray:
        """The next ``n`` ticks received (the latest ``n`` of them), waiting
        up to ``timeout`` s for each batch; fewer if the ticks stop."""
        if n < 1:
            raise ValueError(f"n: expected at least 1 tick, got {n}")
        parts: list[np.ndarray] = []
        have = 0
        while have < n:
            part = self.receive(n - have, timeout)
            if len(part) == 0:
                break
            parts.append(part)
            have += len(part)
        return np.concatenate(parts) if parts else ticks_array(b"")

    def ticks(self, timeout: float = 10.0) -> Iterator[TickState]:
        """Each tick as it comes, as a :class:`TickState`; ends when none
        comes for ``timeout`` s (the daemon stopped)."""
        while True:
            batch = self.receive(timeout=timeout)
            if len(batch) == 0:
                return
            for r in batch:
                yield TickState.from_record(r)

    def __iter__(self) -> Iterator[TickState]:
        return self.ticks()

    @property
    def lost(self) -> int:
        """Ticks missed between those received (all runs)."""
        return self._stream.lost

    @property
    def gaps(self) -> int:
        """Runs of missed ticks."""
        return self._stream.gaps

    @property
    def restarts(self) -> int:
        """How often ``seq`` went back: the daemon restarted."""
        return self._stream.restarts

    @property
    def received(self) -> int:
        """Ticks received."""
        return self._stream.received


class Capture:
    """A stretch of the live services, taken on a thread of its own while
    the ``with`` block runs: into memory (``.record`` then holds the ticks,
    health, events and loss) or, with a ``path``, into that MCAP file
    through daq-log's recorder (``.report`` is its report, ``.record`` the
    file read back)."""

    def __init__(self, prefix: str = "rig/", root: str = "", path: str | os.PathLike[str] | None = None,
                 buffer: int = 1024, split_size: int | None = None) -> None:
        self.path = os.fspath(path) if path is not None else None
        self._args = (prefix, root, self.path, buffer, split_size)
        self._native: _native.Capture | None = None
        self.report: dict[str, Any] | None = None
        self.record: Record | None = None

    def __enter__(self) -> "Capture":
        self._native = _native.Capture(*self._args)
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        """Stops taking, keeps what was still buffered, fills ``record``
        (and ``report`` for a file)."""
        if self._native is None:
            return
        done, self._native = self._native.finish(), None
        if "report" in done:
            self.report = json.loads(done["report"])
            files = self.report.get("files") or []
            if files:
                self.record = read_record(files[0])
            return
        self.record = Record(
            path="",
            ticks=ticks_frame(done["ticks"], done["t0_ns"]),
            health=messages_frame(done["health"]),
            events=messages_frame(done["events"]),
            config={},
            metadata={},
            loss=Loss(**done["loss"]),
        )

