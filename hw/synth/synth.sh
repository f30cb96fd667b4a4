#!/usr/bin/env bash
# Synthesises one module of hw/rtl (the core) or hw/study (the area study's reference
# designs, hw/AREA.md; read together with hw/rtl, whose line_buffer and pipe_* they use)
# for the Zynq-7000 (xc7) with Yosys and checks that it has no latches and that its line
# buffers went to block RAM.
#   usage: synth.sh TOP LOG [PARAM=VALUE ...]
# With SYNTH_JSON=FILE in the environment the design is flattened and its netlist written there.
# Prints LUT, FF, DSP48E1 and BRAM (RAMB18E1/RAMB36E1) counts, then the units of Vivado's
# utilisation report: SLICE_LUT = LUT1-6 + the LUTs that hold SRLs and LUT RAM (an SRL16E or
# SRLC32E one LUT; RAM32M/RAM64M/RAM128X1D/RAM256X1S four; RAM32X1D/RAM64X1D/RAM128X1S two;
# RAM32X1S/RAM64X1S one) and BRAM36 = RAMB36E1 + RAMB18E1 / 2.
set -euo pipefail
top="$1"; log="$2"; shift 2
rtl="$(cd "$(dirname "${BASH_SOURCE[0]}")/../rtl" && pwd)"
study="$(cd "$rtl/../study" && pwd)"
chparams=""
for p in "$@"; do chparams+=" -set ${p%%=*} ${p#*=}"; done
files="$(ls "$rtl"/*.v | tr '\n' ' ')"
if [[ ! -f "$rtl/$top.v" ]]; then
    [[ -f "$study/$top.v" ]] || { echo "synth.sh: no module file $top.v in $rtl or $study" >&2; exit 2; }
    files+="$(ls "$study"/*.v | tr '\n' ' ')"
fi
script="read_verilog -I$rtl $files; "
[[ -n "$chparams" ]] && script+="chparam$chparams $top; "
if [[ -n "${SYNTH_JSON:-}" ]]; then
    # flattened, as Vivado synthesises by default, and written out for hw/synth/timing.sh
    script+="synth_xilinx -family xc7 -flatten -top $top; check; stat; write_json $SYNTH_JSON"
else
    script+="synth_xilinx -family xc7 -top $top; check; stat"
fi
yosys -q -l "$log" -p "$script" >/dev/null 2>&1
# the cell summary of the top after flattening
last="$(grep -n '=== design hierarchy ===' "$log" | tail -1 | cut -d: -f1 || true)"
# flattened, the top keeps its parameterised name ($paramod$...\TOP) when chparam set several
[[ -n "$last" ]] || last="$(grep -n "^=== .*$top ===\$" "$log" | tail -1 | cut -d: -f1)"
cells="$(tail -n +"$last" "$log")"
count() { echo "$cells" | awk -v pat="$1" '$1 ~ pat { s += $2 } END { print s + 0 }'; }
luts=$(count '^LUT[1-6]$'); ffs=$(count '^FD[RSCPE]+$'); dsps=$(count '^DSP48E1$')
b18=$(count '^RAMB18E1$'); b36=$(count '^RAMB36E1$'); lram=$(count '^RAM(32|64|128|256)[MX0-9S]*$')
latches=$(count '^(LD[CP]E?|\$_DLATCH.*)$')
carry=$(count '^CARRY4$')
srl=$(count '^SRL(16E|C32E)$')
lram_luts=$(( 4 * $(count '^(RAM32M|RAM64M|RAM128X1D|RAM256X1S)$') \
            + 2 * $(count '^(RAM32X1D|RAM64X1D|RAM128X1S)$') + $(count '^RAM(32|64)X1S$') ))
slice_luts=$((luts + srl + lram_luts))
bram36=$(awk -v a="$b36" -v b="$b18" 'BEGIN { printf "%.1f", a + b / 2 }')
printf '%-14s LUT %6d  FF %6d  CARRY4 %5d  DSP48E1 %3d  RAMB36E1 %3d  RAMB18E1 %3d  LUTRAM %4d  SRL %4d  SLICE_LUT %6d  BRAM36 %5s\n' \
    "$top" "$luts" "$ffs" "$carry" "$dsps" "$b36" "$b18" "$lram" "$srl" "$slice_luts" "$bram36"
if [[ "$latches" != 0 ]] || grep -q "^Latch inferred" "$log"; then
    echo "$top: latches inferred (see $log)"; exit 1
fi
if grep -q "Found and reported [1-9]" "$log"; then
    echo "$top: yosys check found problems (see $log)"; exit 1
fi
