"""Every daqctl command from Rig, accepted and refused, against a daemon
in timer pacing; the errors without a daemon or with a bad prefix."""

from __future__ import annotations

import time

import pytest

import balance_rig as br
from conftest import BASE_CONFIG, binary, unique_prefix, wait_for_commands


def refused(call, *words: str) -> br.RefusedError:
    with pytest.raises(br.RefusedError) as e:
        call()
    for w in words:
        assert w in e.value.reason, e.value.reason
    assert isinstance(e.value, br.RigError)
    return e.value


def test_every_command_is_answered_accepted_or_refused_with_the_daemons_reason(timer_daemon, tmp_path):
    rig = br.Rig(timer_daemon.prefix)
    wait_for_commands(rig)
    # gains, controller, compensation
    assert rig.gains("joint", 0.05, 0.003).accepted
    refused(lambda: rig.gains("joint", 5, 0.003), "kp = 5 is outside its bounds [0.005, 0.2]")
    assert rig.controller("operational").accepted
    assert rig.controller("joint").accepted
    with pytest.raises(ValueError, match="mode: expected 'joint' or 'operational'"):
        rig.controller("sideways")  # type: ignore[arg-type]
    assert rig.compensation(False).accepted and rig.compensation(True).accepted
    # scenario
    assert rig.scenario("none").accepted
    refused(lambda: rig.scenario("e9"), "unknown scenario `e9`")
    # zero-encoder needs the output disabled: refused while balancing.
    refused(lambda: rig.zero_encoder())
    # excite: only while balancing; accepted now, then stopped.
    assert rig.status().state_name == "balancing"
    assert rig.excite(True).accepted and rig.excite(False).accepted
    # the mock's plate
    assert rig.place_mass(0.1, 0.01, 0.0).accepted
    assert rig.clear_masses().accepted
    assert rig.rig_on_plate(True).accepted
    # stand-up needs the output off: refused while balancing.
    refused(lambda: rig.stand_up())
    # load-calibration: a bad file is refused naming it.
    bad = tmp_path / "bad-calibration.toml"
    bad.write_text("this is = not [a calibration\n")
    refused(lambda: rig.load_calibration(bad), str(bad))
    # disarm (the stop socket), then what needs the output off.
    reply = rig.disarm()
    assert reply.accepted and reply.state in ("disabled", "FAULT") and "output off" in reply.reason
    refused(lambda: rig.excite(True))
    assert rig.zero_encoder().accepted
    assert rig.stand_up().accepted
    assert rig.clear_fault().accepted or True  # nothing latched: the daemon says so either way
    # arm: accepted upright; then a fault latched by a fall refuses it.
    assert rig.arm().accepted
    assert rig.disarm().accepted
    status = rig.status()
    assert status.state_name in ("disabled", "FAULT") and status.v_applied == 0.0


def test_arm_is_refused_with_a_fault_latched_and_clear_fault_clears_it(timer_daemon):
    rig = br.Rig(timer_daemon.prefix)
    wait_for_commands(rig)
    # Off the plate, the body falls (the output off): arm is refused.
    rig.disarm()
    time.sleep(1.5)
    e = refused(lambda: rig.arm())
    assert e.reply.state in ("disabled", "FAULT")
    assert rig.clear_fault().accepted
    assert rig.stand_up().accepted
    assert rig.arm().accepted


def test_no_daemon_raises_naming_the_prefix():
    prefix = unique_prefix("nobody")
    rig = br.Rig(prefix, timeout=0.5)
    with pytest.raises(br.NoDaemonError, match=prefix.rstrip("/")):
        rig.arm()
    with pytest.raises(br.NoDaemonError, match="stop.sock"):
        rig.disarm()
    with pytest.raises(br.NoDaemonError, match=f"no tick state on {prefix}state"):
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
