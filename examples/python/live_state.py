#!/usr/bin/env python3
"""Print the balance rig's live state from daqd, on the balance_rig package
(pip install ./tools/python; docs/python.md).

    python3 examples/python/live_state.py [--ipc-prefix rig/] [--ipc-root DIR] [--count N]

It opens the daemon's state service and never creates it (docs/ipc.md, O1
and O2), so it may start before or after daqd: before, it says so and
waits. The package reads the payload with the daemon's own definition and
counts the lost ticks (D5).
"""

import argparse
import math
import os
import sys

import balance_rig as br


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ipc-prefix", "--prefix", dest="prefix", default=os.environ.get("DAQ_IPC_PREFIX", "rig/"),
                        help="daqd's [ipc] prefix (default: $DAQ_IPC_PREFIX, else rig/)")
    parser.add_argument("--ipc-root", dest="root", default=os.environ.get("DAQ_IPC_ROOT", ""),
                        help="daqd's [ipc] root (default: $DAQ_IPC_ROOT, else this user's /tmp/iceoryx2-<uid>, as daqd's)")
    parser.add_argument("--count", type=int, default=0, help="stop after N lines (0: run until Ctrl-C)")
    parser.add_argument("--every", type=int, default=100, help="print one line every N ticks")
    parser.add_argument("--timeout", type=float, default=10.0, help="give up after this many seconds without a sample")
    args = parser.parse_args()
    try:  # the prefixes daqd takes (docs/ipc.md, N1): another names no daemon
        rig = br.Rig(args.prefix, args.root)
    except ValueError:
        parser.error(f"--ipc-prefix: expected letters, digits and / _ - . (as daqd's [ipc] prefix, e.g. rig/), got {args.prefix!r}")
    if args.count < 0:
        parser.error(f"--count: expected 0 (run until Ctrl-C) or more lines, got {args.count}")
    if args.every < 1:
        parser.error(f"--every: expected a tick count of 1 or more, got {args.every}")
    if not args.timeout > 0:
        parser.error(f"--timeout: expected seconds above 0, got {args.timeout}")
    try:
        ticks = rig.subscribe()
    except br.NoDaemonError:
        print(f"waiting for daqd on {rig.prefix}state (iceoryx2 root {rig.root_dir}) ...",
              file=sys.stderr, flush=True)
        try:
            ticks = rig.subscribe(wait=args.timeout)
        except br.NoDaemonError as e:
            print(e, file=sys.stderr)
            return 1
    printed = 0
    while True:
        batch = ticks.receive(timeout=args.timeout)
        if len(batch) == 0:
            print(f"no sample on {rig.prefix}state for {args.timeout} s: is daqd running?", file=sys.stderr)
            return 1
        for t in batch[batch["seq"] % args.every == 0]:
            pxm = "   nan" if math.isnan(t["pxm"]) else f"{t['pxm'] * 1e3:+6.2f}"
            print(f"seq {t['seq']:8d}  q {math.degrees(t['q']):+7.3f} deg  v {t['v_applied']:+6.2f} V  "
                  f"pxc {t['pxc'] * 1e3:+6.2f} mm  pxm {pxm} mm  {br.STATES[t['state']]}  lost {ticks.lost}",
                  flush=True)
            printed += 1
            if printed == args.count:
                return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(130)
