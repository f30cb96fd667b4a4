#!/usr/bin/env bash
# The project's tests, all of them: `./test.sh` on a fresh machine (it installs what is
# missing first). One build directory is shared by every step so nothing is built twice.
set -euo pipefail
cd "$(dirname "$0")"
export CARGO_TERM_COLOR=never
# One target directory for every step (hw/ and driver/ scripts honour it).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"

scripts/setup.sh --qemu

step() { printf '\n=== %s (at %d s)\n' "$*" "$SECONDS"; }

# The QEMU step's kernel (bitstreams/qemu/build-kernel.sh, cached by its inputs) builds from
# the start at the lowest priority, on the CPU the steps before it leave idle (most of hw/
# runs on one core). bitstreams/qemu/run.sh takes the cache's lock, so it waits for this
# build, and builds again, with its errors on the console, if this one failed. Stopped with
# its make if a step fails first. Job control (set -m) gives it a process group of its own
# to stop, in this session: a new session (setsid) is a new scheduler autogroup, where nice
# no longer yields to the steps (measured: the steps before hw/ ran 10 min slower).
mkdir -p "$CARGO_TARGET_DIR"
set -m
nice -n 19 bitstreams/qemu/build-kernel.sh >"$CARGO_TARGET_DIR/build-kernel.log" 2>&1 &
kbuild=$!
set +m
trap 'kill -- -"$kbuild" 2>/dev/null || true' EXIT

step "Rust workspace (harrier-sim, harrier-driver, harrier-runtime, harrier-bench, harrier, harrier-rtl)"
cargo test --workspace
# The Zynq build without the bench feature links no plotting crate (cargo's resolved graph).
zynq_deps="$(cargo tree -q -p harrier --no-default-features -e normal --prefix none)"
grep -q '^harrier-runtime ' <<<"$zynq_deps"  # the graph was read
if grep -E '^(plotters|harrier-bench) ' <<<"$zynq_deps"; then
  echo "harrier --no-default-features links the plotting (above)"; exit 1
fi

step "the Python package: pip install ./python (maturin, this target dir), pytest python/tests"
# The dev profile: the dependencies cargo test just built are reused (release would build
# them all again). numpy, maturin and pytest come from scripts/setup.sh; a Debian Python
# needs the override.
MATURIN_PEP517_ARGS="--profile dev" PIP_BREAK_SYSTEM_PACKAGES=1 \
  python3 -m pip install -q --no-build-isolation --no-deps --force-reinstall ./python
HARRIER_BIN="$CARGO_TARGET_DIR/debug/harrier" python3 -m pytest -q python/tests

step "the driver against the Verilated core behind the device model"
cargo test -p harrier-driver --features rtl --test driver rtl

step "the runtime's rtl backend: the behavioural suite and harrier detect --backend rtl"
cargo test -p harrier-runtime --features rtl --test runtime
cargo test -p harrier --features rtl --test detect_cli --test cli --test bench_cli

step "harrier-sim for armv7 under qemu-arm (the fast path's portable build against the oracle)"
cargo test -p harrier-sim --target armv7-unknown-linux-gnueabihf

step "the decoders fuzzed (protocol, corner files), 25 s each from fuzz/corpus"
bash fuzz/run.sh 25

for s in hw/run-tests.sh driver/run-arm-tests.sh runtime/run-bench-arm.sh "scripts/host-cost-arm.sh --smoke" bitstreams/check.sh bitstreams/qemu/run.sh; do
  step "$s"
  bash $s
done
step "all passed"
