#!/usr/bin/env bash
# Installs what the build and the tests need, when it is missing: the RTL tools (Verilator,
# Icarus Verilog, Yosys), the device-tree compiler, the ARM cross toolchain and qemu-user
# (Debian packages), and the Rust pieces (rustfmt, clippy, the Zynq's armv7 target).
set -euo pipefail

pkgs=()
need() { command -v "$1" >/dev/null 2>&1 || pkgs+=("$2"); }
need verilator verilator
need iverilog iverilog
need yosys yosys
need dtc device-tree-compiler
need arm-linux-gnueabihf-gcc gcc-arm-linux-gnueabihf
need qemu-arm qemu-user
need python3 python3
[ -e /usr/arm-linux-gnueabihf/lib/libc.so.6 ] || pkgs+=(libc6-dev-armhf-cross)
if [ ${#pkgs[@]} -gt 0 ]; then
  echo "setup: installing ${pkgs[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${pkgs[@]}" >/dev/null
fi

if command -v rustup >/dev/null 2>&1; then
  for c in rustfmt clippy; do
    rustup component list --installed 2>/dev/null | grep -q "^$c" || rustup component add "$c"
  done
  rustup target list --installed | grep -q '^armv7-unknown-linux-gnueabihf$' \
    || rustup target add armv7-unknown-linux-gnueabihf
fi

# scripts/speed-vs-opencv.py times the model beside OpenCV's Harris (issue 12); the test
# sim-backend/tests/opencv_style.rs checks the Rust OpenCV-style baseline against it (issue 11).
if ! python3 -c "import cv2, numpy" >/dev/null 2>&1; then
  echo "setup: installing opencv-python-headless, numpy (pip)"
  python3 -m pip install -q opencv-python-headless numpy 2>/dev/null \
    || python3 -m pip install -q --break-system-packages opencv-python-headless numpy
fi
