"""Records (MCAP files written by daqd --record, daq-log and daq-log
recover) as pandas DataFrames, through the project's own reader: every
chunk's CRC checked, the loss counted as ``daq-log info`` counts it."""

from __future__ import annotations

import json
import os
import tomllib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from . import _native
from ._ticks import ticks_frame

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class Loss:
    """What a record lacks and what of it could not be read."""

    #: Every tick the record lacks: before its first, the gaps, after its
    #: last (docs/ipc.md D5; a split file's earlier ticks are not lacking).
    ticks_missing: int
    #: Runs of missing ticks between its first and last tick.
    gaps: int
    #: Ticks missing between its first and last tick.
    missing: int
    first_seq: int | None
    last_seq: int | None
    #: The daemon's last tick, when its stop event is in the record.
    daemon_last_seq: int | None
    #: Daemon runs in it (the tick seq went back where one began).
    runs: int
    #: ``daq-log info``'s words for the coverage.
    text: str
    #: Every damaged part skipped (a lenient read only), in file order.
    damaged: list[str] = field(default_factory=list)
    #: Of those, the damaged chunks.
    damaged_chunks: int = 0
    #: How the file was cut short, if it was (a lenient read only).
    truncated: str | None = None
    #: What outside the chunks was not read, unverifiable.
    not_read: str | None = None
    #: Chunks read, and of those the ones without a CRC.
    chunks: int = 0
    unverified_chunks: int = 0
    #: Gap reports the logger wrote.
    gap_reports: int = 0


@dataclass(frozen=True)
class Record:
    """A record read back.

    ``ticks`` has the CSV export's columns with their units (``t_s``,
    ``q_rad``, ``pxc_m``, ...; ``daq-export`` writes the same); ``health``
    and ``events`` one row per message with the payload's fields
    (docs/ipc.md); ``config`` the daemon's configuration as a dict,
    ``metadata`` the daemon's metadata record as it is in the file.
    """

    path: str
    ticks: pd.DataFrame
    health: pd.DataFrame
    events: pd.DataFrame
    config: dict[str, Any]
    metadata: dict[str, str]
    loss: Loss


def messages_frame(text: str) -> pd.DataFrame:
    """A JSON list of payloads (the recorder's encoding) as a DataFrame."""
    import pandas as pd

    rows = json.loads(text)
    return pd.DataFrame(rows) if rows else pd.DataFrame()


def read_record(path: str | os.PathLike[str], lenient: bool = False) -> Record:
    """Reads the record at ``path``.

    A damaged chunk (its CRC fails) or a file cut short raises
    :class:`DamagedRecordError` / :class:`TruncatedRecordError` as
    ``daq-export`` refuses it; ``lenient=True`` reads its intact chunks and
    ``loss`` names what was skipped. A file that is not MCAP raises
    :class:`NotMcapError`; every message names the file.
    """
    raw = _native.read_record(os.fspath(path), lenient)
    metadata = dict(raw["metadata"])
    config = tomllib.loads(metadata["config"]) if metadata.get("config") else {}
    return Record(
        path=os.fspath(path),
        ticks=ticks_frame(raw["ticks"], raw["t0_ns"]),
        health=messages_frame(raw["health"]),
        events=messages_frame(raw["events"]),
        config=config,
        metadata=metadata,
        loss=Loss(**raw["loss"]),
    )
