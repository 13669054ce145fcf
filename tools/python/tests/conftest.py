"""The daemon and the tools for the tests: the workspace's own binaries,
from $DAQ_BIN_DIR (.ci/run sets it) or else the workspace's target/debug
(what `cargo build --workspace` leaves). A missing binary fails the test
that needs it, naming it: nothing here skips."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

WORKSPACE = Path(__file__).resolve().parents[3]
_counter = itertools.count()


def binary(name: str) -> Path:
    """The workspace binary ``name``; fails the test if it is not built."""
    folder = Path(os.environ.get("DAQ_BIN_DIR", WORKSPACE / "target" / "debug"))
    path = folder / name
    if not path.is_file():
        pytest.fail(f"{path} is not built: run `cargo build --workspace` (or set DAQ_BIN_DIR)")
    return path


def unique_prefix(test: str) -> str:
    """An IPC prefix no other test (or process) uses."""
    return f"pytest-{test}-{os.getpid()}-{next(_counter)}/"


#: A daemon for a loaded test machine: no real-time asks, a timing fault
#: only after a second of missed deadlines in a row (the mock's most).
BASE_CONFIG = """
[loop]
pacing = "{pacing}"
priority = 0
lock_memory = false

[supervisor]
timing_fault_ticks = 1000
arm_at_start = false
ramp_s = 0.0
"""


class Daemon:
    """A ``daqd`` process on its own prefix, stopped (SIGINT) and waited
    for at the end."""

    def __init__(self, tmp: Path, test: str, pacing: str = "timer", duration: float = 60.0,
                 extra: list[str] | None = None, config: str = "", prefix: str | None = None) -> None:
        self.prefix = prefix or unique_prefix(test)
        conf = tmp / f"{test}-daqd.toml"
        conf.write_text(BASE_CONFIG.format(pacing=pacing) + config)
        args = [str(binary("daqd")), "--config", str(conf), "--ipc-prefix", self.prefix,
                "--duration", str(duration)] + (extra or [])
        self.log = open(tmp / f"{test}-daqd.log", "w+")
        self.process = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT)

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def stop(self) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        code = self.process.wait(timeout=60)
        self.log.close()
        return code

    def wait(self) -> int:
        code = self.process.wait(timeout=300)
        return code


def wait_for_commands(rig, timeout: float = 30.0) -> None:
    """Waits until the daemon at ``rig`` answers a status (its loop runs)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            rig.status(timeout=1.0)
            return
        except Exception:
            if time.monotonic() > deadline:
                raise


@pytest.fixture
def timer_daemon(tmp_path, request):
    """A daqd in timer pacing (a lab's) for up to 120 s."""
    d = Daemon(tmp_path, request.node.name[:20].replace("[", "-").strip("]"), "timer", 120.0)
    yield d
    d.stop()


def run(*args: str | Path, check: bool = True) -> subprocess.CompletedProcess[str]:
    """Runs a tool to its end."""
    out = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=300)
    if check and out.returncode != 0:
        pytest.fail(f"{args}: exit {out.returncode}: {out.stderr}")
    return out
