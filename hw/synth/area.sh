#!/usr/bin/env bash
# The area comparison of the paper's tables (hw/AREA.md): the factored against the naive
# N x N convolution (the naive one folded by the kernel's mirror symmetry, SYM=1),
# constant and programmable taps, and the logarithmic and factored against the naive N x N
# NMS (the reference designs of hw/study), each synthesised alone with Yosys
# `synth_xilinx -family xc7` (hw/synth/synth.sh: 2048-column line buffers, 8-bit pixels,
# 12-bit taps, 32-bit scores), beside the shipped modules harris_deriv (7x7), harris_smooth
# (5x5, its horizontal pass) and harris_nms (5x5) and harris_core as they are in this tree.
# Every row counts LUT1-6, FF, DSP48E1, block RAM, SRL and LUT RAM cells and SLICE_LUT =
# LUT1-6 + SRL + LUT RAM, the unit of Vivado's utilisation report (synth.sh).
#   usage: area.sh [--quick | --core | --nms | --conv | --shipped] [--resume] [OUT]
#     full:    conv and NMS N = 3 5 7 11 15 21; writes OUT (default hw/build/area.json), area_fit.json
#              (log-log growth exponents) and area.svg beside it; prints the tables
#     --quick: the convolutions at N = 5 7, the NMS at 7, no harris_core; OUT defaults to
#              $CARGO_TARGET_DIR/area-quick/area.json; fails unless factored < naive where the
#              paper says so (hw/synth/area.py ORDER)
#     --resume: keep the rows of an interrupted run and synthesise only the missing ones
#     --core:  synthesise harris_core only and replace its row in OUT (after RTL changes)
#     --nms:   synthesise the NMS designs only (the logarithmic and factored forms at every
#              N first, then nms_naive by growing N) and replace their rows in OUT;
#              area_fit.json and area.svg are rewritten from the merged rows
#     --conv:  the same for the convolutions (conv_factored, conv_naive, every N, both tap modes)
#     --shipped: the same for harris_deriv, harris_smooth, harris_nms and the three NMS
#              designs at the shipped NMS's N = 5 (beside it, from the same run)
# Logs: $CARGO_TARGET_DIR/area/*.log (CARGO_TARGET_DIR defaults to target-rtl). A
# synthesis that takes longer than AREA_LIMIT seconds (1200) is recorded as skipped.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
quick=0 resume=0 core=0 nms=0
if [[ "${1:-}" == "--quick" ]]; then quick=1; shift; fi
if [[ "${1:-}" == "--core" ]]; then core=1; shift; fi
if [[ "${1:-}" == "--nms" ]]; then nms=1; shift; fi
conv=0 shipped=0
if [[ "${1:-}" == "--conv" ]]; then conv=1; shift; fi
if [[ "${1:-}" == "--shipped" ]]; then shipped=1; shift; fi
if [[ "${1:-}" == "--resume" ]]; then resume=1; shift; fi
logs="${CARGO_TARGET_DIR:-$root/target-rtl}/area"
[[ $quick == 1 ]] && logs+="-quick"
mkdir -p "$logs"
if [[ $quick == 1 ]]; then
    sizes=(5 7); nms_sizes=(7); out="${1:-$logs/area.json}"
else
    sizes=(3 5 7 11 15 21); nms_sizes=(3 5 7 11 15 21); out="${1:-$root/hw/build/area.json}"
fi
mkdir -p "$(dirname "$out")"
rows="$logs/rows.jsonl" skipped="$logs/skipped.jsonl"
# a partial run keeps its rows apart: the full run's stay for --resume
if [[ $core == 1 ]]; then rows="$logs/core.jsonl" skipped="$logs/core-skipped.jsonl"; fi
if [[ $nms == 1 ]]; then rows="$logs/nms.jsonl" skipped="$logs/nms-skipped.jsonl"; fi
if [[ $conv == 1 ]]; then rows="$logs/conv.jsonl" skipped="$logs/conv-skipped.jsonl"; fi
if [[ $shipped == 1 ]]; then rows="$logs/shipped.jsonl" skipped="$logs/shipped-skipped.jsonl"; fi
if [[ $resume == 0 ]]; then : >"$rows"; : >"$skipped"; fi
limit="${AREA_LIMIT:-1200}"  # seconds a synthesis may take (2 shared cores)

# one synthesis: design label, coeffs label, top, n, parameters; appends a JSON row
row() {
    local design="$1" coeffs="$2" top="$3" n="$4"; shift 4
    local log="$logs/${design}_${n}_${coeffs}.log" line t0 t1
    local nj="$n" cj="\"$coeffs\""
    [[ "$n" == "-" ]] && nj=null
    [[ "$coeffs" == "-" ]] && cj=null
    if grep -qF "{\"design\": \"$design\", \"n\": $nj, \"coeffs\": $cj," "$rows"; then
        return 0  # --resume: already there
    fi
    t0=$(date +%s)
    if ! line="$(timeout "$limit" "$here/synth.sh" "$top" "$log" "$@" | head -1)" || [[ -z "$line" ]]; then
        if (( $(date +%s) - t0 < limit )); then
            echo "area: $design N=$n $coeffs: synthesis failed (see $log)" >&2; exit 1
        fi
        echo "area: $design N=$n $coeffs: no result within ${limit} s (see $log)" >&2
        printf '{"design": "%s", "n": "%s", "coeffs": "%s", "limit_seconds": %d}\n' \
            "$design" "$n" "$coeffs" "$limit" >>"$skipped"
        return 0
    fi
    t1=$(date +%s)
    # "top LUT a FF b CARRY4 c DSP48E1 d RAMB36E1 e RAMB18E1 f LUTRAM g SRL h SLICE_LUT i BRAM36 j"
    read -r _ _ lut _ ff _ carry _ dsp _ b36 _ b18 _ lram _ srl _ slice _ <<<"$line"
    printf '{"design": "%s", "n": %s, "coeffs": %s, "lut": %d, "ff": %d, "dsp": %d, "bram18": %d, "bram36": %d, "carry4": %d, "lutram": %d, "srl": %d, "slice_lut": %d, "seconds": %d}\n' \
        "$design" "$nj" "$cj" "$lut" "$ff" "$dsp" "$b18" "$b36" "$carry" "$lram" "$srl" "$slice" $((t1 - t0)) | tee -a "$rows" >&2
}

if [[ $core == 1 ]]; then
    row harris_core - harris_core -
    exec python3 "$here/area.py" merge "$rows" "$skipped" "$out"
fi

nms_rows() {  # the factored forms at every size first: nms_naive grows fastest
    for n in "${nms_sizes[@]}"; do
        row nms_logarithmic - nms_factored "$n" "N=$n" LOG=1
        row nms_factored - nms_factored "$n" "N=$n" LOG=0
    done
    for n in "${nms_sizes[@]}"; do
        row nms_naive - nms_naive "$n" "N=$n"
    done
}
if [[ $nms == 1 ]]; then
    nms_rows
    exec python3 "$here/area.py" merge "$rows" "$skipped" "$out"
fi

conv_rows() {  # conv_naive with SYM=1: the Gaussian's mirror symmetry folded (hw/AREA.md)
    for n in "${sizes[@]}"; do
        taps="$(python3 "$here/area.py" taps "$n")"
        row conv_factored constant conv_factored "$n" "N=$n" "U=$taps" "V=$taps"
        row conv_factored programmable conv_factored "$n" "N=$n" PROG=1
        row conv_naive constant conv_naive "$n" "N=$n" "U=$taps" "V=$taps" SYM=1
        row conv_naive programmable conv_naive "$n" "N=$n" PROG=1 SYM=1
    done
}
shipped_rows() {  # the core's modules with their defaults (MAX_WIDTH 2048, NMS_LOG 1)
    row harris_deriv constant harris_deriv 7
    row harris_smooth constant harris_smooth 5
    row harris_nms - harris_nms 5
}
if [[ $conv == 1 ]]; then
    conv_rows
    exec python3 "$here/area.py" merge "$rows" "$skipped" "$out"
fi
if [[ $shipped == 1 ]]; then
    shipped_rows
    nms_sizes=(5); nms_rows
    exec python3 "$here/area.py" merge "$rows" "$skipped" "$out"
fi

conv_rows
if [[ $quick == 0 ]]; then
    row harris_core - harris_core -
    shipped_rows
fi
nms_rows

args=("$rows" "$skipped" "$out")
[[ $quick == 1 ]] && args+=(--quick)
python3 "$here/area.py" report "${args[@]}"
