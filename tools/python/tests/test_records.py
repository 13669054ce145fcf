"""read_record against every kind of file the tools write: a daemon's own
record, a split series, a recovered copy, a record with a restart, a
damaged chunk, a cut file, a file that is not MCAP; the ticks as the CSV
export's columns and values."""

from __future__ import annotations

import io
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import balance_rig as br
from conftest import Daemon, binary, run, unique_prefix


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    """A 3 s lockstep run recorded by the daemon's own recorder."""
    tmp = tmp_path_factory.mktemp("rec")
    path = tmp / "run.mcap"
    d = Daemon(tmp, "record", "lockstep", 3.0, ["--record", str(path)])
    assert d.wait() == 0, d.output()
    return path


@pytest.fixture(scope="module")
def chunked(tmp_path_factory) -> Path:
    """A 4 s run in timer pacing recorded by the daemon's own recorder: a
    chunk a second, so that one can be damaged and the file cut between."""
    tmp = tmp_path_factory.mktemp("chunked")
    path = tmp / "timer.mcap"
    d = Daemon(tmp, "chunked", "timer", 4.0, ["--record", str(path)])
    assert d.wait() == 0, d.output()
    assert br.read_record(path).loss.chunks >= 3
    return path


def test_a_record_reads_as_the_csv_export_columns_and_values(recorded, tmp_path):
    rec = br.read_record(recorded)
    csv = run(binary("daq-export"), recorded).stdout
    exported = pd.read_csv(io.StringIO(csv))
    assert list(rec.ticks.columns) == list(exported.columns) == list(br.CSV_COLUMNS)
    assert len(rec.ticks) == len(exported) == 3001  # the output-off tick too (D5)
    for column in exported.columns:
        np.testing.assert_allclose(rec.ticks[column].to_numpy(dtype=float),
                                   exported[column].to_numpy(dtype=float), atol=1e-6, equal_nan=True,
                                   err_msg=column)
    assert rec.loss.ticks_missing == 0 and rec.loss.runs == 1 and rec.loss.damaged == []
    assert rec.loss.first_seq == 1 and rec.loss.last_seq == 3001 == rec.loss.daemon_last_seq
    assert len(rec.health) == 3 and list(rec.health["seq"]) == [1, 2, 3]
    assert 4 in set(rec.events["kind"])  # the stop event (E4)
    assert rec.config["loop"]["pacing"] == "lockstep"
    assert "daemon_version" in rec.metadata


def chunk_offsets(data: bytes) -> list[tuple[int, int]]:
    """Where each Chunk record's body is in an MCAP file: (start, length),
    walking its records (opcode u8, length u64 LE) from after the magic."""
    chunks, at = [], 8
    while at + 9 <= len(data):
        opcode, length = data[at], int.from_bytes(data[at + 1 : at + 9], "little")
        if opcode == 0x06:
            chunks.append((at + 9, length))
        if opcode == 0x02:  # the footer
            break
        at += 9 + length
    return chunks


def test_a_damaged_chunk_is_refused_unless_read_past(chunked, tmp_path):
    whole = br.read_record(chunked)
    data = bytearray(chunked.read_bytes())
    start, length = chunk_offsets(bytes(data))[1]
    data[start + length // 2] ^= 0xFF  # in the second chunk's compressed records
    damaged = tmp_path / "damaged.mcap"
    damaged.write_bytes(bytes(data))
    with pytest.raises(br.DamagedRecordError) as refused:
        br.read_record(damaged)
    assert str(damaged) in str(refused.value) and "damaged" in str(refused.value)
    # daq-export refuses it too.
    assert run(binary("daq-export"), damaged, check=False).returncode != 0
    rec = br.read_record(damaged, lenient=True)
    assert rec.loss.damaged_chunks >= 1 and rec.loss.damaged
    assert 0 < len(rec.ticks) < len(whole.ticks)
    assert rec.loss.ticks_missing > 0


def test_a_cut_file_is_refused_and_its_recovered_copy_reads_whole(chunked, tmp_path):
    whole = br.read_record(chunked)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(chunked.read_bytes()[: chunked.stat().st_size * 2 // 3])
    with pytest.raises(br.TruncatedRecordError) as refused:
        br.read_record(cut)
    assert str(cut) in str(refused.value) and "truncated" in str(refused.value)
    partial = br.read_record(cut, lenient=True)
    assert partial.loss.truncated and len(partial.ticks) > 0
    saved = tmp_path / "saved.mcap"
    run(binary("daq-log"), "recover", cut, saved)
    rec = br.read_record(saved)
    assert len(rec.ticks) == len(partial.ticks)
    assert rec.loss.truncated is None and rec.loss.damaged == []
    # Its end was cut with the stop event: the copy cannot tell how far the
    # daemon ran on (docs/ipc.md D5), the whole file can.
    assert rec.loss.last_seq < whole.loss.last_seq == whole.loss.daemon_last_seq
    assert rec.loss.daemon_last_seq is None


def test_not_mcap_and_missing_files_name_the_file(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("not a record\n" * 10)
    with pytest.raises(br.NotMcapError, match="not an MCAP file"):
        br.read_record(text)
    with pytest.raises(FileNotFoundError, match="nothing-here.mcap"):
        br.read_record(tmp_path / "nothing-here.mcap")
    with pytest.raises(br.RecordError, match="not a regular file"):
        br.read_record(tmp_path)


def test_a_split_series_reads_file_by_file_without_counting_the_earlier_files_as_lacking(tmp_path):
    prefix = unique_prefix("split")
    out = tmp_path / "sp.mcap"
    logger = subprocess.Popen(
        [str(binary("daq-log")), "record", str(out), "--ipc-prefix", prefix, "--split-size", "1M"],
        stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    assert logger.poll() is None, logger.communicate()
    d = Daemon(tmp_path, "split", "lockstep", 40.0, ["--wait-for-subscribers", "1"], prefix=prefix)
    assert d.wait() == 0, d.output()
    logger.send_signal(2)
    _, err = logger.communicate(timeout=60)
    files = sorted(tmp_path.glob("sp*.mcap"))
    assert len(files) >= 2, (files, err)
    total = 0
    for f in files:
        rec = br.read_record(f)
        total += len(rec.ticks)
        if f != files[-1]:
            assert rec.loss.ticks_missing == 0, (f, rec.loss)
    assert total == 40001


def test_a_record_with_a_restart_goes_on_in_a_new_file(tmp_path):
    prefix = unique_prefix("restart")
    out = tmp_path / "rs.mcap"
    logger = subprocess.Popen([str(binary("daq-log")), "record", str(out), "--ipc-prefix", prefix],
                              stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    assert logger.poll() is None, logger.communicate()
    for run_no in range(2):
        d = Daemon(tmp_path, f"restart{run_no}", "lockstep", 1.0, ["--wait-for-subscribers", "1"],
                   prefix=prefix)
        assert d.wait() == 0, d.output()
    time.sleep(0.5)
    logger.send_signal(2)
    _, err = logger.communicate(timeout=60)
    files = sorted(tmp_path.glob("rs*.mcap"))
    assert len(files) == 2, (files, err)
    runs = [br.read_record(f) for f in files]
    for rec in runs:
        assert rec.loss.first_seq == 1 and rec.loss.last_seq == 1001 and rec.loss.ticks_missing == 0
        assert rec.loss.runs == 1


def assert_same_ticks(ticks: pd.DataFrame, csv: pd.DataFrame) -> None:
    """The reader's ticks and a tool's CSV of the same run, column by column."""
    assert list(ticks.columns) == list(csv.columns) == list(br.CSV_COLUMNS)
    assert len(ticks) == len(csv)
    for column in csv.columns:
        np.testing.assert_allclose(ticks[column].to_numpy(dtype=float), csv[column].to_numpy(dtype=float),
                                   atol=1e-6, equal_nan=True, err_msg=column)


def test_daq_experiment_and_daq_resim_records_read_as_their_own_csv(tmp_path):
    out = tmp_path / "exp"
    run(binary("daq-experiment"), "e1", "--out", out)
    rec = br.read_record(out / "e1.mcap")
    assert_same_ticks(rec.ticks, pd.read_csv(out / "e1.csv"))
    assert rec.loss.ticks_missing == 0 and rec.loss.runs == 1
    assert rec.metadata["experiment"].startswith("e1")
    # daq-resim's record of what another configuration computes on the same
    # sensors, and its CSV of the same.
    other = tmp_path / "other.toml"
    other.write_text("[control.joint]\nkp = 0.08\nkv = 0.003\n")
    run(binary("daq-resim"), out / "e1.mcap", "--config", other, "-o", tmp_path / "resim.mcap")
    run(binary("daq-resim"), out / "e1.mcap", "--config", other, "--csv", tmp_path / "resim.csv")
    resim = br.read_record(tmp_path / "resim.mcap")
    assert_same_ticks(resim.ticks, pd.read_csv(tmp_path / "resim.csv"))
    assert len(resim.ticks) == len(rec.ticks) and resim.config["control"]["joint"]["kp"] == 0.08
    assert not np.array_equal(resim.ticks["u_N_m"], rec.ticks["u_N_m"])


def test_a_lockstep_record_from_python_re_simulates_bit_for_bit(tmp_path):
    path = tmp_path / "lockstep.mcap"
    ticks = br.lockstep({"excitation": {"at_start": True, "duration_s": 2.0}}, seconds=3.0, record=path)
    assert_same_ticks(br.read_record(path).ticks, ticks)
    out = run(binary("daq-resim"), path).stdout
    assert "3000 ticks re-simulated, all identical" in out, out
