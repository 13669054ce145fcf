#!/usr/bin/env python3
"""What a Foxglove client received from daq-foxglove, drawn panel for panel
as docs/foxglove-layout.json lays them out: q, the motor voltage, both ZMPs
against the support polygon (over time, and in the plane), the wake-up
latency, and the state log (rig/log).

    python3 bench/live_view_plot.py DUMP.json SUMMARY.json OUT.png

DUMP.json is what tests/foxglove/client.mjs --dump wrote, SUMMARY.json its
summary (its rig/config gives the support polygon). Needs matplotlib.
bench/live_view.sh runs the whole thing.
"""
import json
import math
import sys
import tomllib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

dump_path, summary_path, out_path = sys.argv[1:4]
dump = json.load(open(dump_path))
summary = json.load(open(summary_path))
config = tomllib.loads(summary["config"]["toml"])
edge_mm = 0.5 * config["model"]["c"] * 1e3

states = dump["state"]
t0 = int(states[0]["t"])
t = [(int(s["t"]) - t0) * 1e-9 for s in states]


def series(key, scale=1.0):
    return [s[key] * scale if s[key] is not None else math.nan for s in states]


fig, axes = plt.subplots(3, 2, figsize=(13, 10), constrained_layout=True)
fig.suptitle(
    "daq-foxglove to the official Foxglove client (@foxglove/ws-protocol): "
    f"{summary['state']['count']} ticks at full rate, {summary['state']['missing']} missing\n"
    "the layout's panels drawn from what the client received (E3 on the mock rig, disarmed by the service after 10 s)"
)

ax = axes[0][0]
ax.plot(t, series("q", 180 / math.pi), lw=0.8)
ax.set(title='q: "rig/state".q', xlabel="t [s]", ylabel="q [deg]")

ax = axes[0][1]
ax.plot(t, series("v_cmd"), lw=0.8, label="v_cmd")
ax.plot(t, series("v_applied"), lw=0.8, label="v_applied")
ax.set(title='v: "rig/state".v_cmd, .v_applied', xlabel="t [s]", ylabel="[V]")
ax.legend(loc="upper right")

ax = axes[1][0]
ax.plot(t, series("pxm", 1e3), lw=0.5, label="pxm (measured)", color="tab:green")
ax.plot(t, series("pxc", 1e3), lw=0.8, label="pxc (computed)", color="tab:blue")
for y in (-edge_mm, edge_mm):
    ax.axhline(y, color="black", lw=1)
ax.set(
    title=f"ZMPs against the support polygon (x within +-{edge_mm:.1f} mm)",
    xlabel="t [s]",
    ylabel="x [mm]",
    ylim=(-1.6 * edge_mm, 1.6 * edge_mm),
)
ax.legend(loc="upper right")

ax = axes[1][1]
ax.add_patch(
    plt.Rectangle((-edge_mm, -0.6 * edge_mm), 2 * edge_mm, 1.2 * edge_mm, fill=False, lw=1)
)
ax.scatter(series("pxm", 1e3), series("pym", 1e3), s=1, alpha=0.3, color="tab:green", label="measured (pxm, pym)")
ax.scatter(series("pxc", 1e3), [0.0] * len(t), s=1, alpha=0.3, color="tab:blue", label="computed (pxc)")
ax.set(
    title="ZMPs in the support polygon (as daq-monitor draws it)",
    xlabel="x [mm]",
    ylabel="y [mm]",
    xlim=(-1.6 * edge_mm, 1.6 * edge_mm),
    ylim=(-1.6 * edge_mm, 1.6 * edge_mm),
    aspect="equal",
)
ax.legend(loc="upper right", markerscale=8)

ax = axes[2][0]
ax.plot(t, series("wake_latency_ns", 1e-3), lw=0.5, color="tab:gray")
ax.set(title='wake-up latency: "rig/state".wake_latency_ns', xlabel="t [s]", ylabel="[us]", yscale="log")

ax = axes[2][1]
ax.axis("off")
ax.set_title("state log: rig/log (foxglove.Log)")
lines = [
    f"{(int(e['t']) - t0) * 1e-9:7.3f} s  {e['level']:<7} {e['message']}" for e in dump["log"]
]
ax.text(0.0, 1.0, "\n".join(lines) or "(none)", va="top", family="monospace", fontsize=10, transform=ax.transAxes)

fig.savefig(out_path, dpi=90)
print(out_path)
