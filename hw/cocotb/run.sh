#!/usr/bin/env bash
# hw/cocotb: harris_core on Icarus, driven by cocotbext-axi (AXI-Lite master, AXI-Stream
# source and sink with random pauses), every output byte checked against harrier-sim.
# (Icarus, not Verilator: cocotb 2.x needs Verilator >= 5.036; Debian 13 has 5.006.)
#   hw/cocotb/run.sh                  # the CI run
#   hw/cocotb/run.sh --mutant         # with a planted bug (record FIFO overrun under
#                                     # backpressure) in a copy of the RTL: must FAIL
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target-rtl}"
work="$CARGO_TARGET_DIR/cocotb"
mkdir -p "$work"
rtl="$root/hw/rtl"
if [[ "${1:-}" == "--mutant" ]]; then
    rm -rf "$work/rtl-mutant"; cp -r "$rtl" "$work/rtl-mutant"; rtl="$work/rtl-mutant"
    before="$(md5sum < "$rtl/harris_recfifo.v")"
    sed -i -e 's/room       <= fifo_count <= FIFO_ROOM;/room       <= 1'"'"'b1;/' \
        -e 's/assign room_nx  = rst || (fifo_count <= FIFO_ROOM);/assign room_nx  = 1'"'"'b1;/' "$rtl/harris_recfifo.v"
    [[ "$(md5sum < "$rtl/harris_recfifo.v")" != "$before" ]] || { echo "cocotb: mutant did not apply" >&2; exit 1; }
    grep -q "room_nx  = 1'b1" "$rtl/harris_recfifo.v" || { echo "cocotb: mutant applied in part" >&2; exit 1; }
fi
python3 -c 'import cocotb, cocotbext.axi' 2>/dev/null \
    || { echo "cocotb: python packages cocotb, cocotbext-axi missing (scripts/setup.sh)" >&2; exit 1; }

cargo build -q -p harrier-sim --example expect --manifest-path "$root/Cargo.toml"
export HARRIER_EXPECT="$CARGO_TARGET_DIR/debug/examples/expect"
export HARRIER_IMAGES="$root/data/images" HARRIER_COCOTB_WORK="$work"
RTL="$rtl" WORK="$work" python3 "$here/runner.py"
