#!/usr/bin/env bash
# Static timing of harris_core for the Zynq-7000 -1 at 166.67 MHz (6.0 ns): Yosys 0.23
# synth_xilinx (flattened, as Vivado synthesises) and hw/synth/xc7_sta.py, whose delay model
# is documented in its header and pessimistic on purpose (Vivado-typical flip-flop and routing
# figures, unreplicated high-fanout nets, ports through AXI register slices). Fails when any
# path exceeds 90% of the period (MAX_PATH_NS, default 5.4 ns at 6.0 ns): a 10% margin.
#   usage: timing.sh [NETLIST.json [xc7_sta.py options]]   (a netlist from synth.sh's
#          SYNTH_JSON, or synthesise; e.g. --no-fail to print without failing)
#          timing.sh --self-test        (the checker against five designs with known answers)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="${CARGO_TARGET_DIR:-$root/target}/hw-timing"
mkdir -p "$work"
period="${PERIOD_NS:-6.0}"
# every path within 90% of the period (5.4 ns at 6.0), under the pessimistic model
limit="${MAX_PATH_NS:-$(python3 -c "print(round(0.9 * $period, 3))")}"

if [[ "${1:-}" == "--self-test" ]]; then
    # design, the limit (ns), whether it must meet it, what it shows
    cases=("sta_fast $limit pass a registered 16-bit add"
           "sta_slow $limit fail an unpipelined 32x32 multiply-add"
           "sta_fanout 4.0 fail a 600-load enable (an unreplicated net)"
           "sta_fanout_rep 3.0 pass a 600-load enable with max_fanout 300 (replicated)"
           "sta_port $limit fail a multiply from the input ports (through the register slice)")
    for c in "${cases[@]}"; do
        read -r t lim want what <<<"$c"
        yosys -q -p "read_verilog $here/test/sta_cases.v; synth_xilinx -family xc7 -flatten -top $t; write_json $work/$t.json" >/dev/null
        got=fail
        python3 "$here/xc7_sta.py" "$work/$t.json" "$t" --period "$period" --max-path "$lim" \
            --paths 1 --fanout 0 >"$work/$t.sta" && got=pass
        [[ "$got" == "$want" ]] || { echo "timing self-test: $what: ${got}ed $lim ns (see $work/$t.sta)"; exit 1; }
    done
    echo "timing self-test: PASS (${#cases[@]} designs: each meets or fails its limit as it must)"
    exit 0
fi

net="${1:-}"
shift || true
if [[ -z "$net" ]]; then
    net="$work/harris_core.json"
    SYNTH_JSON="$net" "$here/synth.sh" harris_core "$work/synth_harris_core.log" >/dev/null
fi
python3 "$here/xc7_sta.py" "$net" harris_core --period "$period" --max-path "$limit" --paths 5 "$@"
