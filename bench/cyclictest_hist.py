#!/usr/bin/env python3
"""Wake-up latency percentiles from a cyclictest histogram (-h N -q output):
prints {"p50": .., "p99": .., "p999": .., "max": ..} in us, each the upper
edge of its 1 us bin, capped at the exact maximum (as daqd reports them)."""

import json
import re
import sys


def percentiles(path: str) -> dict:
    bins, overflow, mx = [], 0, 0.0
    for line in open(path):
        m = re.match(r"^(\d{6}) (\d+)", line)
        if m:
            bins.append(int(m.group(2)))
        elif line.startswith("# Max Latencies:"):
            mx = float(line.split()[-1])
        elif line.startswith("# Histogram Overflows:"):
            overflow = int(line.split()[-1])
    total = sum(bins) + overflow

    def q(p: float) -> float:
        rank, seen = max(1, -(-int(p * total * 1000) // 1000)), 0
        for us, n in enumerate(bins):
            seen += n
            if seen >= rank:
                return min(us + 1, mx)
        return mx

    return {"p50": q(0.5), "p99": q(0.99), "p999": q(0.999), "max": mx}


if __name__ == "__main__":
    print(json.dumps(percentiles(sys.argv[1])))
