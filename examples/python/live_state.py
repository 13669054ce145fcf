#!/usr/bin/env python3
"""Print the balance rig's live state from daqd, with the official iceoryx2
Python bindings (pip install iceoryx2==0.10.0).

    python3 examples/python/live_state.py [--ipc-prefix rig/] [--ipc-root DIR] [--count N]

The structure mirrors docs/ipc.md field for field; the type name must be
the one the daemon registers ("rig::TickState"). It opens the daemon's
service and never creates it (docs/ipc.md, rules O1 and O2: a service
created by a subscriber would have the subscriber's settings, and daqd
would refuse it), so it may start before or after daqd: before, it says
so and waits for the service to appear.
"""

import argparse
import ctypes
import math
import os
import re
import sys

import iceoryx2 as iox2


class TickState(ctypes.Structure):
    """rig::TickState, 224 bytes (docs/ipc.md)."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("state", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("time_ns", ctypes.c_uint64),
        ("tick", ctypes.c_uint64),
        ("counts", ctypes.c_int64),
        ("q", ctypes.c_double),
        ("qd", ctypes.c_double),
        ("u", ctypes.c_double),
        ("tau_hat", ctypes.c_double),
        ("v_cmd", ctypes.c_double),
        ("v_applied", ctypes.c_double),
        ("pxc", ctypes.c_double),
        ("pxm", ctypes.c_double),
        ("pym", ctypes.c_double),
        ("cell_force", ctypes.c_double * 4),
        ("cell_raw", ctypes.c_int32 * 4),
        ("faults", ctypes.c_uint32),
        ("warnings", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("wake_latency_ns", ctypes.c_uint32),
        ("work_ns", ctypes.c_uint32),
        ("skipped", ctypes.c_uint32),
        ("truth_q", ctypes.c_double),
        ("truth_qd", ctypes.c_double),
        ("truth_tau_p", ctypes.c_double),
        ("truth_zmp", ctypes.c_double),
        ("calibration_hash", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        """The name daqd registers the payload under."""
        return "rig::TickState"


assert ctypes.sizeof(TickState) == 224, "TickState must be 224 bytes (docs/ipc.md)"

STATES = {0: "disabled", 1: "armed", 2: "balancing", 3: "FAULT"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--ipc-prefix",
        "--prefix",
        dest="prefix",
        default=os.environ.get("DAQ_IPC_PREFIX", "rig/"),
        help="daqd's [ipc] prefix (default: $DAQ_IPC_PREFIX, else rig/)",
    )
    parser.add_argument(
        "--ipc-root",
        dest="root",
        default=os.environ.get("DAQ_IPC_ROOT", ""),
        help="daqd's [ipc] root (default: $DAQ_IPC_ROOT, else iceoryx2's /tmp/iceoryx2)",
    )
    parser.add_argument("--count", type=int, default=0, help="stop after N lines (0: run until Ctrl-C)")
    parser.add_argument("--every", type=int, default=100, help="print one line every N ticks")
    parser.add_argument("--timeout", type=float, default=10.0, help="give up after this many seconds without a sample")
    args = parser.parse_args()
    # The prefixes daqd takes (docs/ipc.md, N1): another names no daemon.
    parts = args.prefix.split("/")
    if (
        not args.prefix
        or len(args.prefix) > 200
        or not re.fullmatch(r"[A-Za-z0-9/_.-]+", args.prefix)
        or any(p.startswith(".") for p in parts)
        or parts[0] == ""
    ):
        parser.error(f"--ipc-prefix: expected letters, digits and / _ - . (as daqd's [ipc] prefix, e.g. rig/), got {args.prefix!r}")
    if args.count < 0:
        parser.error(f"--count: expected 0 (run until Ctrl-C) or more lines, got {args.count}")
    if args.every < 1:
        parser.error(f"--every: expected a tick count of 1 or more, got {args.every}")
    if not args.timeout > 0:
        parser.error(f"--timeout: expected seconds above 0, got {args.timeout}")

    iox2.set_log_level(iox2.LogLevel.Fatal)
    config = iox2.config.global_config()
    if args.root:
        config.global_cfg.root_path = iox2.Path.new(args.root.rstrip("/") + "/")
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    prefix = args.prefix if args.prefix.endswith("/") else args.prefix + "/"
    name = iox2.ServiceName.new(prefix + "state")
    service, waited = None, 0.0
    while service is None:
        try:
            service = node.service_builder(name).publish_subscribe(TickState).open()
        except iox2.PublishSubscribeOpenError as e:
            if str(e) not in ("DoesNotExist", "HangsInCreation", "IsMarkedForDestruction"):
                # Waiting would not help: e.g. IncompatibleTypes (this
                # TickState is not the daemon's).
                print(f"cannot open {prefix}state: {e}", file=sys.stderr)
                return 1
            if waited == 0.0:
                root = args.root.rstrip("/") if args.root else "/tmp/iceoryx2"
                print(f"waiting for daqd on {prefix}state (iceoryx2 root {root}) ...", file=sys.stderr, flush=True)
            if waited > args.timeout:
                print(f"no {prefix}state within {args.timeout} s: is daqd running?", file=sys.stderr)
                return 1
            try:
                node.wait(iox2.Duration.from_millis(50))
            except iox2.NodeWaitFailure:
                return 1
            waited += 0.05
    subscriber = service.subscriber_builder().create()

    printed, last_seq, lost, idle = 0, None, 0, 0.0
    step = iox2.Duration.from_millis(10)
    while args.count == 0 or printed < args.count:
        try:
            node.wait(step)
        except iox2.NodeWaitFailure:
            break
        got = False
        while True:
            sample = subscriber.receive()
            if sample is None:
                break
            got = True
            s = sample.payload().contents
            if last_seq is not None and s.seq != last_seq + 1:
                lost += s.seq - last_seq - 1
            last_seq = s.seq
            if s.seq % args.every == 0:
                pxm = "   nan" if math.isnan(s.pxm) else f"{s.pxm * 1e3:+6.2f}"
                print(
                    f"seq {s.seq:8d}  q {math.degrees(s.q):+7.3f} deg  v {s.v_applied:+6.2f} V  "
                    f"pxc {s.pxc * 1e3:+6.2f} mm  pxm {pxm} mm  {STATES.get(s.state, '?')}  lost {lost}",
                    flush=True,
                )
                printed += 1
                if printed == args.count:
                    return 0
        idle = 0.0 if got else idle + 0.01
        if idle > args.timeout:
            print(f"no sample on {prefix}state for {args.timeout} s: is daqd running?", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
