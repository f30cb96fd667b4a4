#!/usr/bin/env bash
# forstner_sums (hw/study/forstner_sums.v) co-simulated bit-exact against harrier-sim's
# locator::sums_at: crops of twelve photos of data/images and adversarial patterns, every
# sum of every interior window (hw/AREA.md, "The Förstner sums in the PL"). Verilator
# (--binary --timing; ~25 s to build, the run well under a second); --icarus runs the same
# bench on Icarus instead (several minutes).
#   usage: hw/study/tb/forstner/run.sh [--icarus]   (vectors and log in $CARGO_TARGET_DIR/forstner)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
rtl="$root/hw/rtl"
study="$root/hw/study"
work="${CARGO_TARGET_DIR:-$root/target-rtl}/forstner"
mkdir -p "$work"
(cd "$root" && cargo run -q -p harrier-sim --example forstner_vectors -- "$work") >"$work/vectors.txt"
srcs=("$here/cosim_forstner.v" "$rtl/pipe_delay.v" "$rtl/line_buffer.v" "$study/csd_sum.v"
      "${FORSTNER_SUMS:-$study/forstner_sums.v}")
if [[ "${1:-}" == "--icarus" ]]; then
    iverilog -g2005 -Wall -I"$work" -s cosim_forstner -o "$work/cosim_forstner.vvp" "${srcs[@]}"
    out="$(cd "$work" && vvp -n "$work/cosim_forstner.vvp")"
else
    verilator --binary --timing -j 1 -Wno-fatal -Wno-lint -Wno-style -I"$work" \
        --top-module cosim_forstner -Mdir "$work/obj_dir" -o cosim_forstner "${srcs[@]}" >"$work/verilator.log" 2>&1 \
        || { tail -20 "$work/verilator.log"; exit 1; }
    out="$(cd "$work" && "$work/obj_dir/cosim_forstner")"
fi
echo "$out" >"$work/cosim_forstner.log"
result="$(echo "$out" | grep "^cosim_forstner: ")"
echo "  forstner_sums: $result"
echo "$result" | grep -q "PASS" || { echo "$out" | head -12; exit 1; }
