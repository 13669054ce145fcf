"""The live services from Python: status and health as dataclasses, the
subscription's ticks as NumPy with the gaps counted, captures to memory
and to MCAP, in timer pacing and in lockstep."""

from __future__ import annotations

import time

import numpy as np

import balance_rig as br
from conftest import Daemon, wait_for_commands


def test_status_and_health_are_dataclasses_of_the_daemons_figures(timer_daemon):
    rig = br.Rig(timer_daemon.prefix)
    wait_for_commands(rig)
    s = rig.status()
    assert isinstance(s, br.TickState) and s.version == 4 and s.seq > 0
    assert s.state_name == "disabled" and len(s.cell_force) == 4 and s.v_applied == 0.0
    h = rig.health()
    assert isinstance(h, br.Health) and h.seq >= 1 and h.ticks >= 1 and len(h.wake_us) == 4
    assert sum(h.wake_log2_us) == h.ticks - h.missing_samples  # docs/ipc.md H2


def test_a_subscription_in_timer_pacing_takes_consecutive_ticks(timer_daemon):
    rig = br.Rig(timer_daemon.prefix)
    wait_for_commands(rig)
    sub = rig.subscribe()
    ticks = sub.last(500, timeout=5.0)
    assert ticks.dtype == br.TICK_DTYPE and len(ticks) == 500
    seqs = ticks["seq"].astype(np.int64)
    assert np.all(np.diff(seqs) >= 1)
    assert sub.lost == int(np.sum(np.diff(seqs) - 1))
    assert sub.received == 500 and sub.restarts == 0
    one = next(iter(sub))
    assert isinstance(one, br.TickState) and one.seq > int(ticks["seq"][-1])


def test_a_lockstep_subscription_waited_for_gets_every_tick_and_the_stop(tmp_path):
    d = Daemon(tmp_path, "lockstep-sub", "lockstep", 2.0, ["--wait-for-subscribers", "1"])
    rig = br.Rig(d.prefix)
    sub = rig.subscribe(buffer=1024, wait=30.0)  # opened once daqd has made it (O1)
    ticks = sub.last(2001, timeout=30.0)
    assert d.wait() == 0, d.output()
    assert list(ticks["seq"]) == list(range(1, 2002)) and sub.lost == 0
    assert ticks["flags"][-1] & 1 == 0 and ticks["v_applied"][-1] == 0.0  # the output-off tick (D5)


def test_a_capture_to_memory_and_one_to_mcap_hold_the_same_stretch(tmp_path):
    d = Daemon(tmp_path, "capture", "lockstep", 2.0, ["--wait-for-subscribers", "2"])
    rig = br.Rig(d.prefix)
    path = tmp_path / "cap.mcap"
    with rig.capture() as memory, rig.capture(path) as file:
        assert d.wait() == 0, d.output()
        time.sleep(0.5)
    assert memory.record is not None and file.record is not None
    assert len(memory.record.ticks) == len(file.record.ticks) == 2001
    assert memory.record.loss.ticks_missing == 0 and file.record.loss.ticks_missing == 0
    assert list(memory.record.ticks.columns) == list(br.CSV_COLUMNS)
    np.testing.assert_array_equal(memory.record.ticks["q_rad"], file.record.ticks["q_rad"])
    assert file.report is not None and file.report["states"] == 2001 and file.report["missing"] == 0
    assert len(memory.record.health) == 2 and 4 in set(memory.record.events["kind"])
