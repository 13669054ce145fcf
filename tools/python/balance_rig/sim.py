"""The mock rig in lockstep from Python: the daemon's control stack and the
simulated rig tick by tick in virtual time (``daq::Lockstep``), for
parameter sweeps without a daemon."""

from __future__ import annotations

import json
import os
from typing import TYPE_CHECKING, Any

from . import _native
from ._ticks import ticks_frame

if TYPE_CHECKING:
    import pandas as pd


def lockstep(config: str | dict[str, Any] | None = None, seconds: float = 5.0,
             scenario: str | None = None,
             record: str | os.PathLike[str] | None = None) -> pd.DataFrame:
    """Runs the mock rig for ``seconds`` of virtual time and returns its
    ticks as the CSV export's columns (``t_s``, ``q_rad``, ``pxc_m``, ...).

    ``config`` is daqd's configuration as TOML text or as a dict of the
    same tables (``{"control": {"joint": {"kp": 0.05}}}``); keys left out
    take their defaults, and a bad key or value raises ``ValueError``
    naming it. ``scenario`` (``none``, ``e1``, ``e2``, ``e3``) sets up one
    of the paper's experiments first, as ``daqctl scenario`` does.
    ``record`` names a new MCAP file that gets every tick, through
    daq-log's recorder with the configuration in its metadata, as
    ``daq-experiment`` records (:func:`read_record` and :func:`identify`
    read it; an existing file is never written over: ``RigError``).
    ``attrs['config']`` holds the effective configuration (TOML).
    """
    if isinstance(config, dict):
        raw = _native.lockstep(seconds, None, json.dumps(config), scenario, record)
    else:
        raw = _native.lockstep(seconds, config, None, scenario, record)
    frame = ticks_frame(raw["ticks"])
    frame.attrs["config"] = raw["config"]
    return frame
