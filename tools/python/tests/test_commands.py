"""Every daqctl command from Rig, accepted and refused, against a daemon
in timer pacing; the errors without a daemon or with a bad prefix."""

from __future__ import annotations

import os
import time

import pytest

import balance_rig as br
from conftest import unique_prefix, wait_for_commands


def refused(call, *words: str) -> br.RefusedError:
    with pytest.raises(br.RefusedError) as e:
        call()
    for w in words:
        assert w in e.value.reason, e.value.reason
    assert isinstance(e.value, br.RigError)
    return e.value


def wait_state(rig, name: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while rig.status().state_name != name:
        assert time.monotonic() < deadline, f"not {name} within {timeout} s: {rig.status()}"
        time.sleep(0.05)


def test_every_command_is_answered_accepted_or_refused_with_the_daemons_reason(timer_daemon, tmp_path):
    rig = br.Rig(timer_daemon.prefix)
    wait_for_commands(rig)
    assert rig.status().state_name == "disabled"
    # Disabled: what needs the output off is accepted, what needs it on refused.
    assert rig.zero_encoder().reason == "encoder zeroed here"
    assert rig.stand_up().accepted
    refused(lambda: rig.clear_fault(), "no fault is latched")
    refused(lambda: rig.excite(True), "only while the rig balances")
    refused(lambda: rig.excite(False), "no excitation runs")
    # The mock's plate.
    assert rig.place_mass(0.1, 0.01, 0.0).reason == "mass placed"
    refused(lambda: rig.place_mass(0.1, 5.0, 0.0), "within 0.2 m of the centre")
    assert rig.clear_masses().reason == "masses removed"
    assert rig.rig_on_plate(False).accepted and rig.rig_on_plate(True).accepted
    # Gains, controller, compensation, scenario.
    assert rig.gains("joint", 0.05, 0.003).accepted
    refused(lambda: rig.gains("joint", 5, 0.003), "kp = 5 is outside its bounds [0.005, 0.2]")
    assert rig.controller("operational").accepted and rig.controller("joint").accepted
    with pytest.raises(ValueError, match="mode: expected 'joint' or 'operational'"):
        rig.controller("sideways")  # type: ignore[arg-type]
    assert rig.compensation(False).accepted and rig.compensation(True).accepted
    assert rig.scenario("none").accepted
    refused(lambda: rig.scenario("e9"), "unknown scenario `e9`")
    # A calibration file that is not one is refused, naming it.
    bad = tmp_path / "bad-calibration.toml"
    bad.write_text("this is = not [a calibration\n")
    refused(lambda: rig.load_calibration(bad), "bad-calibration.toml")
    # Armed: the other way round.
    assert rig.arm().accepted
    refused(lambda: rig.arm(), "already armed")
    refused(lambda: rig.zero_encoder(), "only while disabled")
    refused(lambda: rig.stand_up(), "disarm first")
    wait_state(rig, "balancing")
    assert rig.excite(True).accepted and rig.excite(False).accepted
    # Disarm on the stop socket: the output off.
    reply = rig.disarm()
    assert reply.accepted and reply.state == "disabled" and reply.reason == "disarmed: output off"
    status = rig.status()
    assert status.state_name == "disabled" and status.v_applied == 0.0
    # A good calibration file (daq-calib's format: calibration_file.rs) is put in force.
    good = tmp_path / "calibration.toml"
    good.write_text('version = 1\ndate = "2026-12-13T05:10:00Z"\n[cells]\nx = [0.04, -0.04, -0.04, 0.04]\n'
                    'y = [0.04, 0.04, -0.04, -0.04]\ngain = [2.06e-4, 1.93e-4, 2.11e-4, 1.97e-4]\n'
                    'offset = [412.0, -287.0, 153.0, -96.0]\n')
    assert rig.load_calibration(good).reason == "calibration in force"


def test_a_fault_refuses_arm_until_it_is_cleared(timer_daemon):
    rig = br.Rig(timer_daemon.prefix)
    wait_for_commands(rig)
    # The weakest gains against E1's load and then the output off: the body
    # falls past the angle limit.
    assert rig.arm().accepted
    wait_state(rig, "balancing")
    rig.gains("joint", 0.005, 0.0)
    rig.compensation(False)
    rig.scenario("e1")
    wait_state(rig, "FAULT", timeout=30.0)
    e = refused(lambda: rig.arm())
    assert e.reply.state == "FAULT" and e.reply.faults != 0
    assert rig.clear_fault().accepted
    assert rig.status().state_name == "disabled"
    assert rig.stand_up().accepted
    assert rig.arm().accepted


def test_no_daemon_raises_naming_the_prefix():
    prefix = unique_prefix("nobody")
    rig = br.Rig(prefix, timeout=0.5)
    with pytest.raises(br.NoDaemonError, match=prefix.rstrip("/")):
        rig.arm()
    with pytest.raises(br.NoDaemonError, match="stop.sock"):
        rig.disarm()
    with pytest.raises(br.NoDaemonError, match=f"no daqd publishes {prefix}state"):
        rig.status(timeout=0.3)
    with pytest.raises(br.NoDaemonError, match=f"no health report on {prefix}health"):
        rig.health(timeout=0.3)


def test_a_prefix_daqd_would_refuse_is_a_value_error_naming_it():
    with pytest.raises(ValueError, match="ipc.prefix"):
        br.Rig("/abs")
    with pytest.raises(ValueError, match="ipc.prefix"):
        br.Rig("a/.hidden")


def test_a_wrong_prefix_finds_no_daemon(timer_daemon):
    rig = br.Rig(timer_daemon.prefix)
    wait_for_commands(rig)
    other = br.Rig(timer_daemon.prefix.rstrip("/") + "-other/", timeout=0.5)
    with pytest.raises(br.NoDaemonError):
        other.gains("joint", 0.05, 0.003)
    with pytest.raises(br.NoDaemonError):
        other.disarm()


def test_the_default_root_is_this_users_the_one_daqd_takes_without_a_flag(timer_daemon):
    # docs/ipc.md N2: /tmp/iceoryx2-<uid>; timer_daemon runs daqd without --ipc-root.
    rig = br.Rig(timer_daemon.prefix)
    assert rig.root_dir == f"/tmp/iceoryx2-{os.geteuid()}"
    assert rig.status().state_name in br.STATES
    assert br.Rig(root="/run/daqd/iceoryx2").root_dir == "/run/daqd/iceoryx2"
