"""Identifying the rig's model (Eq. 12) from a record of an excitation run,
through daq-ident's own fit (``calib::ident``; docs/identification.md): the
four combinations a record of the voltage and the angle determines, the
``[model]`` that reproduces them, and the fit's segments simulated with the
identified and with the configured model."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from . import _native

if TYPE_CHECKING:
    import pandas as pd


@dataclass(frozen=True)
class Truth:
    """The true parameters of a record's mock rig (its ``[mock.plant]``)."""

    #: ``I Ra/ka``, ``m2 g l Ra/ka``, ``fc Ra/ka``, ``kb + fv Ra/ka``.
    combinations: list[float]
    #: The ``[model]`` that is the truth (viscous friction in ``kb``).
    model: dict[str, float]
    #: ``[mock.plant]`` itself.
    plant: dict[str, float]


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found, as ``daq-ident`` prints and writes it."""

    #: One row per combination: ``name``, ``unit``, ``value``, ``sigma``
    #: (the data's), ``sigma_with_kept``, ``configured`` (the configured
    #: model's value, where the fit started), ``kept``.
    combinations: pd.DataFrame
    #: The identified ``[model]`` parameters with their uncertainties
    #: (``key``, ``unit``, ``value``, ``sigma``).
    derived: pd.DataFrame
    #: The identified ``[model]`` (every key, as daqd loads it).
    model: dict[str, float]
    #: The ``[model]`` fragment daq-ident writes (TOML with comments).
    fragment: str
    #: The torque scale from the cells (``ka_over_ra``, ``sigma``, ...),
    #: ``None`` with ``scale="configured"``.
    scale: dict[str, float] | None
    #: The mock's true parameters, on a record of the mock; else ``None``.
    truth: Truth | None
    #: RMS angle residual, rad, and the encoder's count, rad.
    rms_rad: float
    count_rad: float
    excited_ticks: int
    segments: int
    segment_s: float
    #: Segments left out (a gap or skipped deadline inside), in words.
    left_out: str | None
    #: How the excitation ended before its duration, if it did.
    early_end: str | None
    #: The record's mock ran a disturbance (the fit takes it for the rig).
    warning: str | None
    #: Every fit segment: ``t_s`` (from the first excited tick),
    #: ``segment``, ``q_rad`` (recorded, mid-count), ``v_V``, and Eq. 12
    #: simulated from the segment's fitted first state under that voltage
    #: with the identified (``q_identified_rad``) and the configured
    #: (``q_configured_rad``) model.
    response: pd.DataFrame

    def write(self, path: str | os.PathLike[str]) -> None:
        """Writes :attr:`fragment` to a new file (never over one), as
        ``daq-ident -o`` does."""
        with open(path, "x", encoding="utf-8") as f:
            f.write(self.fragment)


def identify(path: str | os.PathLike[str], keep: Iterable[str] = (), scale: str = "cells",
             config: str | None = None) -> Identification:
    """Identifies the rig's Eq. 12 from the excited ticks of the record at
    ``path``, as ``daq-ident`` does.

    ``keep`` holds combinations (``inertia``, ``gravity``, ``coulomb``,
    ``damping``) at the configured model's value: a 20 s excitation does
    not determine the damping (``keep=["damping"]``, docs/identification.md).
    ``scale`` is where the torque scale comes from: ``"cells"`` (the load
    cells' moment) or ``"configured"`` (the configured m2 and l). ``config``
    (TOML text) is the configuration a record without its own was taken
    with (a recovered copy). A record that does not identify the model
    raises :class:`IdentificationError` with daq-ident's reason; one that
    cannot be read the reader's errors.
    """
    import pandas as pd

    raw = _native.identify(os.fspath(path), list(keep), scale, config)
    truth = raw["truth"]
    return Identification(
        combinations=pd.DataFrame(raw["combinations"]).set_index("key"),
        derived=pd.DataFrame(raw["derived"]).set_index("key"),
        model=json.loads(raw["model_json"]),
        fragment=raw["fragment"],
        scale=raw["scale"],
        truth=None if truth is None else Truth(
            combinations=list(truth["combinations"]),
            model=json.loads(truth["model_json"]),
            plant=json.loads(truth["plant_json"])),
        rms_rad=raw["rms_rad"],
        count_rad=raw["count_rad"],
        excited_ticks=raw["excited_ticks"],
        segments=raw["segments"],
        segment_s=raw["segment_s"],
        left_out=raw["left_out"],
        early_end=raw["early_end"],
        warning=raw["warning"],
        response=pd.DataFrame(raw["response"]),
    )
