"""lockstep() from Python: the daemon's control stack on the mock rig in
virtual time, configured by TOML or a dict, and its errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import balance_rig as br


def test_e1_holds_the_body_leaning_and_e2_compensates_it():
    e1 = br.lockstep(seconds=10.0, scenario="e1")
    e2 = br.lockstep(seconds=10.0, scenario="e2")
    assert list(e1.columns) == list(br.CSV_COLUMNS) and len(e1) == 10_000
    late = lambda df: df[df["t_s"] > 9.0]  # noqa: E731
    q1 = math.degrees(late(e1)["q_rad"].mean())
    q2 = math.degrees(late(e2)["q_rad"].mean())
    # The paper: about 3.5 deg without compensation, 0 with it.
    assert 1.0 < abs(q1) < 6.0, q1
    assert abs(q2) < 0.5, q2


def test_the_same_configuration_runs_the_same_ticks_as_toml_or_as_a_dict():
    a = br.lockstep("[control.joint]\nkp = 0.06\nkv = 0.003\n", seconds=6.0, scenario="e1")
    b = br.lockstep({"control": {"joint": {"kp": 0.06, "kv": 0.003}}}, seconds=6.0, scenario="e1")
    np.testing.assert_array_equal(a["q_rad"], b["q_rad"])
    assert "kp = 0.06" in a.attrs["config"]
    c = br.lockstep(seconds=6.0, scenario="e1")
    assert not np.array_equal(a["q_rad"], c["q_rad"])


def test_a_bad_configuration_or_duration_is_a_value_error_naming_it():
    with pytest.raises(ValueError, match="control.joint.kp"):
        br.lockstep({"control": {"joint": {"kp": -1.0}}}, seconds=1.0)
    with pytest.raises(ValueError, match="seconds: expected"):
        br.lockstep(seconds=0.0)
    with pytest.raises(ValueError, match="scenario: unknown scenario `e7`"):
        br.lockstep(seconds=1.0, scenario="e7")
    with pytest.raises(ValueError, match="config"):
        br.lockstep("[control\n", seconds=1.0)
