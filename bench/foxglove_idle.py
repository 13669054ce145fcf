#!/usr/bin/env python3
"""What a Foxglove client that never reads costs daq-foxglove.

Starts daqd (mock rig, timer pacing, 1 kHz) and daq-foxglove on a free
port, then opens N raw TCP WebSocket clients (Python's standard library
only) that each read the server's advertisements, subscribe to every
channel, and never read again. It prints the bridge's resident memory
(VmRSS) before they connect, then each second, with the growth per client;
and which of them the bridge has closed.

    bench/foxglove_idle.py [N=20] [SECONDS=20] [--debug] [-- BRIDGE_ARGS...]

BRIDGE=PATH runs another daq-foxglove binary (an older build, to compare).
Needs the binaries built (cargo build --release -p daq -p tools --bins, or
the debug build with --debug).
"""
import base64, concurrent.futures, json, os, socket, struct, subprocess, sys, time

def args():
    a = sys.argv[1:]
    extra = a[a.index("--") + 1:] if "--" in a else []
    a = a[:a.index("--")] if "--" in a else a
    debug = "--debug" in a
    a = [x for x in a if x != "--debug"]
    n = int(a[0]) if a else 20
    seconds = float(a[1]) if len(a) > 1 else 20.0
    return n, seconds, ("debug" if debug else "release"), extra

def rss_kb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0

def frame(text):
    """A masked client text frame."""
    data = text.encode()
    head = bytes([0x81])
    n = len(data)
    if n < 126:
        head += bytes([0x80 | n])
    elif n < 65536:
        head += bytes([0x80 | 126]) + struct.pack(">H", n)
    else:
        head += bytes([0x80 | 127]) + struct.pack(">Q", n)
    mask = os.urandom(4)
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data))

def read_frame(sock, buf):
    """One server frame from sock (buf: bytes already read): (opcode, payload, rest)."""
    def need(k):
        nonlocal buf
        while len(buf) < k:
            chunk = sock.recv(65536)
            if not chunk:
                raise EOFError
            buf += chunk
    need(2)
    op, n = buf[0] & 0x0F, buf[1] & 0x7F
    off = 2
    if n == 126:
        need(4); n = struct.unpack(">H", buf[2:4])[0]; off = 4
    elif n == 127:
        need(10); n = struct.unpack(">Q", buf[2:10])[0]; off = 10
    need(off + n)
    return op, buf[off:off + n], buf[off + n:]

def idle_client(port):
    """Connects, subscribes to every advertised channel, returns the socket (never read again)."""
    s = socket.create_connection(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
               f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
               f"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += s.recv(4096)
    buf = buf[buf.index(b"\r\n\r\n") + 4:]
    channels = []
    # The advertisements come first; after the first, what follows within
    # 0.2 s.
    s.settimeout(10)
    try:
        while True:
            op, payload, buf = read_frame(s, buf)
            if op == 1:
                msg = json.loads(payload)
                if msg.get("op") == "advertise":
                    channels += [c["id"] for c in msg["channels"]]
                    s.settimeout(0.2)
    except (socket.timeout, TimeoutError):
        pass
    s.settimeout(None)
    if not channels:
        raise SystemExit("no channel advertised")
    subs = [{"id": i + 1, "channelId": c} for i, c in enumerate(channels)]
    s.sendall(frame(json.dumps({"op": "subscribe", "subscriptions": subs})))
    return s

def closed(sock):
    """Whether the bridge closed this connection (its data is never read: peek at the socket's state)."""
    try:
        info = sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, 1)
        return info[0] != 1  # TCP_ESTABLISHED
    except OSError:
        return True

def main():
    n, seconds, profile, extra = args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    b = os.path.join(root, "target", profile)
    prefix = f"fgidle-{os.getpid()}/"
    daqd = subprocess.Popen([f"{b}/daqd", "--quiet", "--ipc-prefix", prefix, "--duration", str(seconds + 30)],
                            stderr=subprocess.DEVNULL)
    bridge = subprocess.Popen([os.environ.get("BRIDGE", f"{b}/daq-foxglove"), "--ipc-prefix", prefix, "--port", "0", *extra],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = bridge.stdout.readline()
        port = int(line.rsplit(":", 1)[1].split()[0])
        time.sleep(3)
        base = rss_kb(bridge.pid)
        print(f"bridge {' '.join(extra) or '(defaults)'}: RSS {base} kB before the clients")
        with concurrent.futures.ThreadPoolExecutor(n) as pool:
            socks = list(pool.map(lambda _: idle_client(port), range(n)))
        peak = base
        for t in range(int(seconds)):
            time.sleep(1)
            rss = rss_kb(bridge.pid)
            peak = max(peak, rss)
            gone = sum(closed(s) for s in socks)
            print(f"{t + 1:3d} s: RSS {rss} kB, +{(rss - base) / n:.0f} kB per client; {gone} of {n} closed by the bridge")
        print(f"peak: +{(peak - base) / n:.0f} kB per client that never reads ({n} clients, {profile} build)")
    finally:
        bridge.terminate()
        daqd.terminate()
        try:
            _, err = bridge.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            bridge.kill()
            _, err = bridge.communicate()
            err += "\n(it did not stop within 10 s of SIGTERM: killed)"
        daqd.wait(timeout=10)
        print("bridge's stderr, last lines:", *err.strip().splitlines()[-4:], sep="\n  ")

main()
