"""identify() from Python: an excitation run of a mock whose truth is off
Table 1, in lockstep and recorded by lockstep(record=...), identified by
daq-ident's own fit; and its refusals."""

from __future__ import annotations

import tomllib

import numpy as np
import pandas as pd
import pytest

import balance_rig as br

#: Every parameter of Eq. 12 off Table 1, none by the same factor (as
#: calib/src/ident/compare.rs's off-nominal mock): m2 +15 %, Izz +25 %,
#: l +10 %, Ra +18 %, ka -15 %, kb +22 %, fc +28 %, fv +30 %, m1 -12 %.
FACTORS = {"m1": 0.88, "m2": 1.15, "izz": 1.25, "l": 1.10, "ra": 1.18, "ka": 0.85,
           "kb": 1.22, "fc": 1.28, "fv": 1.30}


def off_nominal() -> dict:
    """The mock's [mock.plant] off Table 1, from the default's own values."""
    nominal = tomllib.loads(br.lockstep(seconds=0.001).attrs["config"])["mock"]["plant"]
    return {k: nominal[k] * f for k, f in FACTORS.items()}


def excitation_record(path, seconds: float = 8.0) -> pd.DataFrame:
    """An 8 s excitation of the off-nominal mock in lockstep, recorded."""
    config = {"mock": {"plant": off_nominal()}, "excitation": {"at_start": True, "duration_s": seconds}}
    return br.lockstep(config, seconds=seconds + 1.0, record=path)


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    path = tmp_path_factory.mktemp("ident") / "excite.mcap"
    ticks = excitation_record(path)
    return ticks, path, br.identify(path, keep=["damping"])


def test_the_lockstep_record_holds_the_run_and_its_configuration(identified):
    ticks, path, _ = identified
    rec = br.read_record(path)
    pd.testing.assert_frame_equal(rec.ticks, ticks, check_like=False, check_exact=True, check_dtype=False)
    assert rec.loss.ticks_missing == 0 and rec.loss.runs == 1
    assert rec.config["excitation"]["at_start"] is True
    assert rec.config["mock"]["plant"]["ka"] == pytest.approx(off_nominal()["ka"])
    assert "balance_rig.lockstep" in rec.metadata["experiment"]
    assert ((ticks["flags"] & 256) != 0).sum() == 8000


def test_identify_recovers_the_off_nominal_truth_not_the_model_it_started_from(identified):
    _, _, ident = identified
    assert ident.truth is not None and ident.warning is None and ident.early_end is None
    c = ident.combinations
    truth = dict(zip(c.index, ident.truth.combinations))
    for key in ("inertia", "gravity", "coulomb"):
        value, configured = c.loc[key, "value"], c.loc[key, "configured"]
        # Within 2 % of the truth (calib's own test's tolerance), and the
        # configured (Table 1's) value at least 5 % from it: it moved.
        assert value == pytest.approx(truth[key], rel=0.02), key
        assert abs(configured / truth[key] - 1.0) > 0.05, key
        assert 0.0 < c.loc[key, "sigma"] < 0.01 * value, key
    assert bool(c.loc["damping", "kept"]) and c.loc["damping", "value"] == c.loc["damping", "configured"]
    # The torque scale from the cells: ka/Ra is the truth's.
    plant = ident.truth.plant
    assert ident.scale["ka_over_ra"] == pytest.approx(plant["ka"] / plant["ra"], rel=0.02)
    # The residual is the encoder's quantisation (a count over root 12).
    assert ident.rms_rad < 2.0 * ident.count_rad / np.sqrt(12.0)
    assert "[model]" in ident.fragment and "ka =" in ident.fragment
    assert set(ident.derived.index) >= {"ka", "izz", "kb", "m2", "m1"}


def test_the_identified_model_simulates_the_recorded_angle_and_the_configured_one_does_not(identified):
    _, _, ident = identified
    r = ident.response
    assert list(r.columns) == ["t_s", "segment", "q_rad", "v_V", "q_identified_rad", "q_configured_rad"]
    assert r["segment"].nunique() == ident.segments and len(r) == ident.segments * 250
    err_ident = np.sqrt(np.mean((r["q_identified_rad"] - r["q_rad"]) ** 2))
    err_conf = np.sqrt(np.mean((r["q_configured_rad"] - r["q_rad"]) ** 2))
    assert err_ident == pytest.approx(ident.rms_rad, rel=0.01)
    assert err_conf > 3.0 * err_ident, (err_conf, err_ident)


def test_the_fragment_is_written_to_a_new_file_only(identified, tmp_path):
    _, _, ident = identified
    out = tmp_path / "model.toml"
    ident.write(out)
    assert out.read_text() == ident.fragment
    with pytest.raises(FileExistsError):
        ident.write(out)


def test_a_record_without_excitation_or_bad_arguments_are_refused_by_name(identified, tmp_path):
    _, path, _ = identified
    still = tmp_path / "still.mcap"
    br.lockstep(seconds=2.0, record=still)
    with pytest.raises(br.IdentificationError, match="no excited tick"):
        br.identify(still)
    with pytest.raises(ValueError, match="keep: expected combinations among inertia, gravity, coulomb, damping, got `mass`"):
        br.identify(path, keep=["mass"])
    with pytest.raises(ValueError, match="scale: expected `cells`"):
        br.identify(path, scale="ruler")
    with pytest.raises(ValueError, match="carries the configuration it was taken with"):
        br.identify(path, config="")
    with pytest.raises(br.NotMcapError):
        (tmp_path / "not.mcap").write_text("not a record")
        br.identify(tmp_path / "not.mcap")
    with pytest.raises(br.RigError, match="exists: a record is never overwritten"):
        br.lockstep(seconds=0.1, record=still)
