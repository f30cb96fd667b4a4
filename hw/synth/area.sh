#!/usr/bin/env bash
# The area comparison of the paper's tables: factored vs naive N x N convolution and
# linear/logarithmic vs naive N x N NMS, N = 5, 7, 11, each synthesised alone with
# `synth_xilinx -family xc7` (line buffers of 2048 columns, 8-bit pixels, 32-bit scores).
#   usage: area.sh [LOGDIR]     prints a Markdown table
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
logs="${1:-${CARGO_TARGET_DIR:-$here/../../target-rtl}/area}"
mkdir -p "$logs"
echo "| design | N | LUT | FF | CARRY4 | DSP48E1 | RAMB36E1 | RAMB18E1 |"
echo "|---|---|---|---|---|---|---|---|"
row() {
    local label="$1" top="$2" n="$3"; shift 3
    local line
    line="$("$here/synth.sh" "$top" "$logs/${top}_${n}_$label.log" "N=$n" "$@" | head -1)"
    # "top LUT a FF b CARRY4 c DSP48E1 d RAMB36E1 e RAMB18E1 f LUTRAM g"
    read -r _ _ lut _ ff _ carry _ dsp _ b36 _ b18 _ _ <<<"$line"
    echo "| $label | $n | $lut | $ff | $carry | $dsp | $b36 | $b18 |"
}
for n in 5 7 11; do
    row "conv factored" conv_factored "$n"
    row "conv naive" conv_naive "$n"
done
for n in 5 7 11; do
    row "NMS logarithmic" nms_factored "$n" LOG=1
    row "NMS factored" nms_factored "$n" LOG=0
    row "NMS naive" nms_naive "$n"
done
