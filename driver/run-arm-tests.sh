#!/usr/bin/env bash
# Builds harrier-driver and its tests for armv7-unknown-linux-gnueabihf (the Zynq-7000's
# Cortex-A9) and runs them under qemu-arm (the runner in .cargo/config.toml).
# Needs: rustup target add armv7-unknown-linux-gnueabihf; apt-get install gcc-arm-linux-gnueabihf qemu-user.
set -euo pipefail
cd "$(dirname "$0")/.."
target=armv7-unknown-linux-gnueabihf
if ! rustup target list --installed 2>/dev/null | grep -qx "$target"; then
    rustup target add "$target"
fi
for tool in arm-linux-gnueabihf-gcc qemu-arm; do
    command -v "$tool" >/dev/null || { echo "run-arm-tests: $tool is not installed" >&2; exit 1; }
done
cargo test -p harrier-driver --target "$target" "$@"
