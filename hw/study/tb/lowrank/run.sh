#!/usr/bin/env bash
# conv_factored with RANK > 1 co-simulated bit-exact (Icarus) against harrier-sim's model
# of the same quantised low-rank taps: a 7x7 Laplacian of Gaussian (rank 3), a 7x7
# derivative of Gaussian rotated by 30 degrees (rank 2), a full-rank 5x5 (rank 4).
#   usage: hw/study/tb/lowrank/run.sh        (vectors and logs in $CARGO_TARGET_DIR/lowrank)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
rtl="$root/hw/rtl"
study="$root/hw/study"
work="${CARGO_TARGET_DIR:-$root/target-rtl}/lowrank"
mkdir -p "$work"
(cd "$root" && cargo run -q -p harrier-sim --example conv_vectors -- "$work")
for d in "$work"/*/; do
    name="$(basename "$d")"
    iverilog -g2005 -Wall -I"$d" -s cosim_lowrank -o "$work/$name.vvp" "$here/cosim_lowrank.v" \
        "$study/add_tree.v" "$rtl/line_buffer.v" "$study/conv_factored.v"
    out="$(cd "$d" && vvp -n "$work/$name.vvp")"
    echo "  $name: $(echo "$out" | tail -1)"
    echo "$out" | tail -1 | grep -q "PASS" || { echo "$out"; exit 1; }
done
