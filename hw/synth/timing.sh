#!/usr/bin/env bash
# Static timing of harris_core for the Zynq-7000 -1 at 166.67 MHz (6.0 ns): Yosys 0.23
# synth_xilinx (flattened, as Vivado synthesises) and hw/synth/xc7_sta.py, whose delay model
# is documented in its header. Fails when any register-to-register path exceeds the period.
#   usage: timing.sh [NETLIST.json [xc7_sta.py options]]   (a netlist from synth.sh's
#          SYNTH_JSON, or synthesise; e.g. --no-fail to print without failing)
#          timing.sh --self-test        (the checker against two designs with known answers)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="${CARGO_TARGET_DIR:-$root/target}/hw-timing"
mkdir -p "$work"
period="${PERIOD_NS:-6.0}"

if [[ "${1:-}" == "--self-test" ]]; then
    for t in sta_fast sta_slow; do
        yosys -q -p "read_verilog $here/test/sta_cases.v; synth_xilinx -family xc7 -flatten -top $t; write_json $work/$t.json" >/dev/null
    done
    python3 "$here/xc7_sta.py" "$work/sta_fast.json" sta_fast --period "$period" --paths 1 --fanout 0 >/dev/null \
        || { echo "timing self-test: a registered 16-bit add failed $period ns"; exit 1; }
    if python3 "$here/xc7_sta.py" "$work/sta_slow.json" sta_slow --period "$period" --paths 1 --fanout 0 >/dev/null; then
        echo "timing self-test: an unpipelined 32x32 multiply-add passed $period ns"; exit 1
    fi
    echo "timing self-test: PASS (fast design meets $period ns, slow design fails it)"
    exit 0
fi

net="${1:-}"
shift || true
if [[ -z "$net" ]]; then
    net="$work/harris_core.json"
    SYNTH_JSON="$net" "$here/synth.sh" harris_core "$work/synth_harris_core.log" >/dev/null
fi
python3 "$here/xc7_sta.py" "$net" harris_core --period "$period" --paths 5 "$@"
