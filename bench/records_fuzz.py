#!/usr/bin/env python3
"""Mutates a good record and runs `daq-log info` and `daq-log recover` on
each mutant under a 4 GB address-space limit, looking for what must never
happen on bad input: a crash (a signal), a panic, a failed allocation, a
hang (20 s), an exit code other than 0, 1 or 2.

    bench/records_fuzz.py SEED.mcap [RNG_SEED [SECONDS [DAQ_LOG]]]

SEED.mcap is any good record (e.g. `daqd --pacing lockstep --duration 3
--record seed.mcap`). The mutants are bit flips, cuts, 4- and 8-byte fields
set to huge values, zeroed runs and duplicated runs. A bad case is kept as
badN.mcap in the working folder and printed; the last line counts the runs.
"""
import os, random, subprocess, struct, sys, time
seed = open(sys.argv[1], "rb").read()
rnd = random.Random(int(sys.argv[2]) if len(sys.argv) > 2 else 1)
end = time.time() + float(sys.argv[3] if len(sys.argv) > 3 else 600)
B = sys.argv[4] if len(sys.argv) > 4 else os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "target", "release", "daq-log")
n = bad = 0
def mutate(b):
    b = bytearray(b)
    k = rnd.randrange(6)
    if k == 0:
        for _ in range(rnd.randrange(1, 20)):
            i = rnd.randrange(len(b)); b[i] ^= 1 << rnd.randrange(8)
    elif k == 1:
        b = b[:rnd.randrange(len(b))]
    elif k == 2:
        for _ in range(rnd.randrange(1, 6)):
            i = rnd.randrange(len(b) - 8)
            b[i:i+8] = struct.pack("<Q", rnd.choice([2**64-1, 2**63, 2**32, 2**40, rnd.randrange(2**64)]))
    elif k == 3:
        for _ in range(rnd.randrange(1, 6)):
            i = rnd.randrange(len(b) - 4)
            b[i:i+4] = struct.pack("<I", rnd.choice([2**32-1, 2**31, 0, rnd.randrange(2**32)]))
    elif k == 4:
        i = rnd.randrange(len(b)); j = rnd.randrange(i, min(len(b), i + 4096))
        b[i:j] = bytes(j - i)
    else:
        i = rnd.randrange(len(b)); j = rnd.randrange(i, min(len(b), i + 20000))
        b = b[:j] + b[i:j] + b[j:]
    return bytes(b)
while time.time() < end:
    data = mutate(seed)
    open("in.mcap", "wb").write(data)
    for args in (["info", "in.mcap"], ["recover", "in.mcap", "out.mcap"]):
        if os.path.exists("out.mcap"): os.remove("out.mcap")
        try:
            p = subprocess.run(["prlimit", "--as=4000000000", B] + args, capture_output=True, timeout=20)
            err = p.stderr.decode(errors="replace")
            if p.returncode < 0 or p.returncode > 2 or "panicked" in err or "memory allocation" in err:
                bad += 1
                open(f"bad{bad}.mcap", "wb").write(data)
                print("BAD", args[0], p.returncode, err[-300:], flush=True)
        except subprocess.TimeoutExpired:
            bad += 1
            open(f"bad{bad}.mcap", "wb").write(data)
            print("TIMEOUT", args[0], flush=True)
    n += 1
print("runs", n, "bad", bad, flush=True)
