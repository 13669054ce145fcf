"""Commanding the daemon: every daqctl command as a method, the daemon's
answer returned, a refusal raised with its reason."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Literal

from . import _native
from ._ticks import ticks_array
from .live import Capture, Event, Health, Subscription, TickState, payload_of

#: Command kinds by daqctl's name for them (docs/ipc.md, "Command"), from the daemon's code.
KINDS: dict[str, int] = dict(_native.COMMAND_KINDS)

Mode = Literal["joint", "operational"]


@dataclass(frozen=True)
class Reply:
    """The daemon's answer to a command."""

    accepted: bool
    #: The supervisor state after it (``disabled``, ``armed``, ``balancing``, ``FAULT``).
    state: str
    #: The latched fault bits after it.
    faults: int
    #: What was done, or why not.
    reason: str


class RefusedError(_native.RefusedError):
    """The daemon refused the command: ``reason`` is its reason, ``reply``
    its whole answer."""

    def __init__(self, command: str, reply: Reply) -> None:
        super().__init__(f"{command}: refused: {reply.reason} (state {reply.state}, faults 0x{reply.faults:x})")
        self.command = command
        self.reason = reply.reason
        self.reply = reply


def _mode(mode: str) -> float:
    if mode not in ("joint", "operational"):
        raise ValueError(f"mode: expected 'joint' or 'operational', got {mode!r}")
    return 1.0 if mode == "operational" else 0.0


class Rig:
    """The daemon (``daqd``) at an IPC prefix.

    ``Rig(prefix="rig/", root="")`` names it as ``daqctl --ipc-prefix``
    does (``root``: its ``[ipc] root``, empty for this user's default,
    /tmp/iceoryx2-<uid>, the one daqd takes without a flag). Every
    command returns the daemon's :class:`Reply`; a refusal raises
    :class:`RefusedError` carrying the daemon's reason; no daemon raises
    :class:`NoDaemonError` naming the prefix. ``disarm`` goes through the
    stop socket, as ``daqctl disarm`` does: no other client can block it.
    """

    def __init__(self, prefix: str = "rig/", root: str = "", timeout: float = 2.0) -> None:
        _native.check_prefix(prefix, root)
        self.prefix = prefix if prefix.endswith("/") else prefix + "/"
        self.root = root
        self.timeout = timeout
        self._client: _native.Client | None = None

    def __repr__(self) -> str:
        return f"Rig(prefix={self.prefix!r}, root={self.root!r})"

    @property
    def root_dir(self) -> str:
        """The iceoryx2 root this rig is looked for under, as daqd resolves
        ``root``: itself, or when empty this user's ``/tmp/iceoryx2-<uid>``."""
        return _native.root_dir(self.root)

    def _send(self, name: str, a: float = 0.0, b: float = 0.0, c: float = 0.0,
              text: str | None = None) -> Reply:
        if self._client is None:
            self._client = _native.Client(self.prefix, self.root)
        reply = Reply(*self._client.send(KINDS[name], a, b, c, text, self.timeout))
        if not reply.accepted:
            raise RefusedError(name, reply)
        return reply

    # Commands, in daqctl's order.
    def arm(self) -> Reply:
        """Arm: the output drives the motor (the body must be near upright)."""
        return self._send("arm")

    def disarm(self) -> Reply:
        """Disarm through the stop socket: the output off."""
        accepted, state, faults, reason = _native.disarm(self.prefix, self.root, self.timeout)
        reply = Reply(accepted, state, faults, reason)
        if not accepted:
            raise RefusedError("disarm", reply)
        return reply

    def clear_fault(self) -> Reply:
        """Clear a latched fault (to disabled; nothing re-arms by itself)."""
        return self._send("clear-fault")

    def zero_encoder(self) -> Reply:
        """Make the current position the angle's zero (only while disabled)."""
        return self._send("zero-encoder")

    def controller(self, mode: Mode) -> Reply:
        """Choose the controller: ``joint`` or ``operational``."""
        return self._send("controller", _mode(mode))

    def compensation(self, on: bool) -> Reply:
        """Disturbance compensation on or off."""
        return self._send("compensation", 1.0 if on else 0.0)

    def gains(self, mode: Mode, kp: float, kv: float) -> Reply:
        """Set a controller's gains (within the daemon's ``[control.bounds]``)."""
        return self._send("gains", _mode(mode), float(kp), float(kv))

    def scenario(self, name: str) -> Reply:
        """Mock only: start a scenario of the paper (``none``, ``e1``, ``e2``, ``e3``)."""
        return self._send("scenario", text=name)

    def excite(self, start: bool = True) -> Reply:
        """Start (only while balancing) or stop the identification excitation."""
        return self._send("excite", 1.0 if start else 0.0)

    def load_calibration(self, path: str | os.PathLike[str]) -> Reply:
        """Load a calibration file (its absolute path is sent); a bad one is
        refused and the old one kept."""
        return self._send("load-calibration", text=os.path.abspath(os.fspath(path)))

    def place_mass(self, kg: float, x: float, y: float) -> Reply:
        """Mock only: put a test mass of ``kg`` at (``x``, ``y``) m on the plate."""
        return self._send("place-mass", float(kg), float(x), float(y))

    def clear_masses(self) -> Reply:
        """Mock only: take every test mass off the plate."""
        return self._send("clear-masses")

    def rig_on_plate(self, on: bool) -> Reply:
        """Mock only: the rig off the plate (for a tare) or back on."""
        return self._send("rig-on-plate", 1.0 if on else 0.0)

    def stand_up(self) -> Reply:
        """Mock only, output off: stand the simulated body up after a fall."""
        return self._send("stand-up")

    # Live data.
    def status(self, timeout: float = 2.0) -> TickState:
        """The latest tick state. No tick within ``timeout`` s raises
        :class:`NoDaemonError`."""
        stream = _native.StateStream(self.prefix, self.root, 1, timeout)
        raw = stream.receive(1, timeout)
        while True:
            newer = stream.receive(1, 0.0)
            if not newer:
                break
            raw = newer
        if not raw:
            raise _native.NoDaemonError(
                f"no tick state on {self.prefix}state within {timeout:.1f} s: is daqd running? "
                f"(prefix {self.prefix}, iceoryx2 root {self.root_dir})")
        return TickState.from_record(ticks_array(raw)[-1])

    def health(self, timeout: float = 2.5) -> Health:
        """The latest health report (one comes a second; a new subscriber
        gets the latest). None within ``timeout`` s raises :class:`NoDaemonError`."""
        reports = json.loads(_native.Reports("health", self.prefix, self.root).receive(timeout))
        if not reports:
            raise _native.NoDaemonError(
                f"no health report on {self.prefix}health within {timeout:.1f} s: is daqd running? "
                f"(prefix {self.prefix}, iceoryx2 root {self.root_dir})")
        return payload_of(Health, reports[-1])

    def events(self, timeout: float = 0.5) -> list[Event]:
        """The events the service keeps (the latest few), oldest first."""
        return [payload_of(Event, e) for e in json.loads(
            _native.Reports("events", self.prefix, self.root).receive(timeout))]

    def subscribe(self, buffer: int = 1024, wait: float = 0.0) -> Subscription:
        """A subscription to the tick state (``buffer`` ticks at most),
        waiting up to ``wait`` s for the daemon's service to appear."""
        return Subscription(self.prefix, self.root, buffer, wait)

    def capture(self, path: str | os.PathLike[str] | None = None, buffer: int = 1024,
                split_size: int | None = None) -> Capture:
        """``with rig.capture() as c: ...``: the live services while the
        block runs, into memory, or with ``path`` into that MCAP file
        through daq-log's recorder; ``c.record`` afterwards."""
        return Capture(self.prefix, self.root, path, buffer, split_size)
