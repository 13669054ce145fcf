#!/usr/bin/env bash
# Installs daqd and its tools on the lab PC: binaries, the system user, the
# units, the udev rule and the configuration. Run from the repository as
# root:  sudo systemd/install.sh        (DESTDIR=/some/root to stage it)
#
# Afterwards:  systemctl enable --now daqd daq-log
set -euo pipefail
cd "$(dirname "$0")/.."
dest=${DESTDIR:-}
bindir=$dest/usr/local/bin

if [ -z "${SKIP_BUILD:-}" ]; then
    echo "== building (release)"
    cargo build --release -q -p daq -p tools -p calib --bins
fi
echo "== binaries -> $bindir"
install -d "$bindir"
for b in daqd daqctl daq-calib daq-log daq-export daq-plot daq-replay daq-monitor daq-experiment; do
    install -m 0755 "target/release/$b" "$bindir/$b"
done
echo "== units, udev rule, configuration"
install -d "$dest/etc/systemd/system" "$dest/etc/udev/rules.d" "$dest/etc/daqd" "$dest/usr/local/share/doc/balance-rig"
install -m 0644 systemd/daqd.service systemd/daq-log.service "$dest/etc/systemd/system/"
install -m 0644 systemd/99-daq-board.rules "$dest/etc/udev/rules.d/"
if [ -e "$dest/etc/daqd/daqd.toml" ]; then
    echo "   /etc/daqd/daqd.toml exists: kept (the new default is daqd.toml.new)"
    install -m 0644 systemd/daqd.toml "$dest/etc/daqd/daqd.toml.new"
else
    install -m 0644 systemd/daqd.toml "$dest/etc/daqd/daqd.toml"
fi
install -m 0644 README.md docs/*.md "$dest/usr/local/share/doc/balance-rig/"

if [ -z "$dest" ]; then
    echo "== system user daqd (group daqd, in dialout)"
    getent group daqd >/dev/null || groupadd --system daqd
    id daqd >/dev/null 2>&1 || useradd --system --gid daqd --groups dialout --no-create-home --shell /usr/sbin/nologin daqd
    "$bindir/daqd" --config /etc/daqd/daqd.toml --print-config >/dev/null
    if command -v systemctl >/dev/null && [ -d /run/systemd/system ]; then
        systemctl daemon-reload
        udevadm control --reload-rules 2>/dev/null || true
        echo "== done: systemctl enable --now daqd daq-log"
    else
        echo "== done (no running systemd here: enable the units on the lab PC)"
    fi
else
    echo "== staged under $dest (no user created, systemd not touched)"
fi
