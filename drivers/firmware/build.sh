#!/usr/bin/env bash
# Builds the DAQ board's firmware: the QEMU build (lm3s6965evb, Cortex-M3)
# and the Raspberry Pi Pico build (RP2040, Cortex-M0+), each with --locked,
# linted first by Debian's clippy with -D warnings, and prints each image's
# size. Installs the Debian packages it needs
# (Debian's own Rust, which ships the library source build-std compiles
# `core` from; the ARM linker; QEMU) when they are missing.
# See docs/board.md ("How CI builds it").
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"

packages=(rustc-web cargo-web rust-web-src rust-web-clippy binutils-arm-none-eabi qemu-system-arm)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
    echo "== installing ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# Debian's compiler and its library source must be one version: build-std
# compiles `core` from that source.
rustc_version="$(/usr/bin/rustc -V | awk '{print $2}')"
src_version="$(dpkg-query -W -f='${Version}' rust-web-src)"
case "$src_version" in
"$rustc_version"+*) ;;
*)
    echo "build.sh: /usr/bin/rustc is $rustc_version but rust-web-src is $src_version: they must match (apt-get install --only-upgrade rustc-web rust-web-src)" >&2
    exit 1
    ;;
esac

# rustup's proxies come first on PATH: call Debian's tools by full path.
export RUSTC=/usr/bin/rustc RUSTDOC=/usr/bin/rustdoc RUSTC_BOOTSTRAP=1
export CARGO_TARGET_DIR="$root/target/firmware"
unset RUSTFLAGS CARGO_BUILD_RUSTFLAGS

build() {
    local crate="$1" target="$2" bin="$3"
    echo "== firmware: $crate ($target), clippy -D warnings, then the build"
    # cargo finds `cargo clippy` on PATH, where rustup's comes first: put
    # Debian's (rust-web-clippy, the compiler's own version) before it.
    (cd "$here/$crate" && PATH="/usr/bin:$PATH" /usr/bin/cargo clippy --release --locked --quiet -- -D warnings)
    (cd "$here/$crate" && /usr/bin/cargo build --release --locked --quiet)
    local elf="$CARGO_TARGET_DIR/$target/release/$bin"
    arm-none-eabi-size "$elf"
}

build qemu thumbv7m-none-eabi daq-board-qemu
build pico thumbv6m-none-eabi daq-board-pico
pico_elf="$CARGO_TARGET_DIR/thumbv6m-none-eabi/release/daq-board-pico"
python3 "$here/pico/uf2.py" "$pico_elf" "$pico_elf.uf2"
echo "firmware images: $CARGO_TARGET_DIR/thumbv7m-none-eabi/release/daq-board-qemu, $pico_elf.uf2"
