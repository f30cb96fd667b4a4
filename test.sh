#!/usr/bin/env bash
# The project's tests, all of them: `./test.sh` on a fresh machine (it installs what is
# missing first). One build directory is shared by every step so nothing is built twice.
set -euo pipefail
cd "$(dirname "$0")"
export CARGO_TERM_COLOR=never
# One target directory for every step (hw/ and driver/ scripts honour it).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"

scripts/setup.sh

step() { printf '\n=== %s\n' "$*"; }

step "Rust workspace (harrier-sim, harrier-driver, harrier-runtime, harrier-rtl)"
cargo test --workspace

step "the driver against the Verilated core behind the device model"
cargo test -p harrier-driver --features rtl --test driver rtl

step "the runtime's rtl backend: the behavioural suite and harrier detect --backend rtl"
cargo test -p harrier-runtime --features rtl --test detect_cli --test runtime --test bench_cli

step "harrier-sim for armv7 under qemu-arm (the fast path's portable build against the oracle)"
cargo test -p harrier-sim --target armv7-unknown-linux-gnueabihf

step "the decoders fuzzed (protocol, corner files), 25 s each from fuzz/corpus"
bash fuzz/run.sh 25

for s in hw/run-tests.sh driver/run-arm-tests.sh runtime/run-bench-arm.sh bitstreams/check.sh bitstreams/qemu/run.sh; do
  step "$s"
  bash "$s"
done
