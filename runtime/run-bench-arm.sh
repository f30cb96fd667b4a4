#!/usr/bin/env bash
# Cross-builds `harrier` for armv7-unknown-linux-gnueabihf (the Zynq-7000's Cortex-A9) and
# runs `harrier bench --quick` under qemu-arm on two of the repository's photos, checking
# that the JSON has every row and field of issue 11 (no timing bounds).
# Needs: the armv7 target, gcc-arm-linux-gnueabihf, qemu-user (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
target=armv7-unknown-linux-gnueabihf
for tool in arm-linux-gnueabihf-gcc qemu-arm python3; do
    command -v "$tool" >/dev/null || { echo "run-bench-arm: $tool is not installed" >&2; exit 1; }
done
cargo build --release --target "$target" -p harrier
bin="${CARGO_TARGET_DIR:-target}/$target/release/harrier"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
qemu-arm -L /usr/arm-linux-gnueabihf "$bin" bench --quick \
    --input data/images/skimage_camera.png --input data/images/sporco_sail.png \
    --backends sim,cpu,opencv-style,fpga --device-model --threads 2 \
    --json "$out/bench.json" --report "$out/report"
# the model's cycles for the quick mode's 256x192 crops: W·H + W + PIPE_LATENCY (SPEC §6)
# (spec::PIPE_LATENCY, as the generated hw/rtl/harris_latency.vh carries it: drift-tested)
latency=$(sed -n 's/^localparam integer SPEC_PIPE_LATENCY = \([0-9]*\);/\1/p' hw/rtl/harris_latency.vh)
[[ -n "$latency" ]] || { echo "run-bench-arm: no SPEC_PIPE_LATENCY in hw/rtl/harris_latency.vh" >&2; exit 1; }
python3 - "$out/bench.json" "$((256 * 192 + 256 + latency))" <<'PY'
import json, sys
v = json.load(open(sys.argv[1]))
assert v["machine"]["arch"] == "arm", v["machine"]
rows = {(r["name"], r["threads"]): r for r in v["backends"]}
for b in ["sim", "cpu", "opencv-style", "fpga"]:
    for t in (1, 2):
        r = rows[(b, t)]
        for f in ["frames", "fps", "mpix_s", "latency_ms_p50", "latency_ms_p99", "precision",
                  "recall", "subpixel_rms", "repeatability", "shift_error_px"]:
            assert f in r, (b, f)
        assert r["frames"] == 2 and r["fps"] > 0 and 0 <= r["recall"] <= 1, r
# The model's answers on the Cortex-A9 are the x86 ones: all of the float reference's corners.
assert rows[("sim", 1)]["recall"] > 0.99 and rows[("sim", 1)]["cycles_per_frame"] == int(sys.argv[2])
assert all(p["projected"] and p["name"].startswith("PROJECTION") for p in v["projections"])
print("run-bench-arm: harrier bench --quick under qemu-arm: %d rows, JSON fields as issue 11" % len(rows))
PY
