#!/usr/bin/env bash
# The host's cost per frame on the Zynq-7000's Cortex-A9, as counted work: user-space
# instructions per frame under qemu-arm, with the device model's own instructions left
# out (scripts/qemu-plugin/insncount.c counts those between harrier_model_enter and
# harrier_model_leave apart), and the driver's counters (cache lines cleaned and
# invalidated, bytes copied) for a 1241x376 frame (data/images/wide_sail_1241x376.png),
# one frame at a time (before issue 17) and two in flight (copied in; in place, from a
# DMA-capable source writing the core's input slot; and from a camera's capture buffer,
# the path `harrier run`/`serve` take for `v4l2:DEV:GREY@harrier-capture`: the headline).
#
#   scripts/host-cost-arm.sh            # writes docs/bench/host-arm.json (minutes)
#   scripts/host-cost-arm.sh --smoke    # a 64x48 frame, checks the counts (seconds; CI)
#
# Per frame = (counts of a run of N frames - counts of a run of 3) / (N - 3): the frames
# of the steady state, without start-up and the first use of each buffer half.
# Needs: gcc, the armv7 target, gcc-arm-linux-gnueabihf, qemu-user (7.2: -plugin), python3.
set -euo pipefail
cd "$(dirname "$0")/.."
smoke=0
out=docs/bench/host-arm.json
case "${1:-}" in
    --smoke) smoke=1 ;;
    "") ;;
    *) echo "usage: $0 [--smoke]" >&2; exit 2 ;;
esac
target=armv7-unknown-linux-gnueabihf
for tool in gcc arm-linux-gnueabihf-gcc arm-linux-gnueabihf-nm qemu-arm python3; do
    command -v "$tool" >/dev/null || { echo "host-cost-arm: $tool is not installed" >&2; exit 1; }
done
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
gcc -O2 -shared -fPIC -fvisibility=hidden -Wall -Wextra -Werror \
    -o "$work/libinsncount.so" scripts/qemu-plugin/insncount.c
# Not position-independent, so that the symbols' addresses are the run's.
cargo rustc --quiet --release --target "$target" -p harrier-driver --example host_cost \
    -- -C relocation-model=static -C strip=none
cargo build --quiet --release --target "$target" -p harrier-sim --example relocate_cost
bin="${CARGO_TARGET_DIR:-target}/$target/release/examples/host_cost"
relocate="${CARGO_TARGET_DIR:-target}/$target/release/examples/relocate_cost"
sym() { arm-linux-gnueabihf-nm "$bin" | awk -v s="$1" '$3 == s { print "0x" $1 }'; }
enter="$(sym harrier_model_enter)"
leave="$(sym harrier_model_leave)"
[ -n "$enter" ] && [ -n "$leave" ] || { echo "host-cost-arm: no model markers in $bin" >&2; exit 1; }

if [ "$smoke" = 1 ]; then
    w=64; h=48; n=4
else
    w=1241; h=376; n=8
fi
# The frame: the PNG's 8-bit grey pixels (a smoke run takes its top-left corner).
python3 - data/images/wide_sail_1241x376.png "$work/frame.raw" "$w" "$h" <<'PY'
import struct, sys, zlib
src, dst, w, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
d = open(src, "rb").read()
assert d[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
i, idat = 8, b""
while i < len(d):
    n, = struct.unpack(">I", d[i:i + 4]); t = d[i + 4:i + 8]; c = d[i + 8:i + 8 + n]; i += 12 + n
    if t == b"IHDR":
        W, H, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", c)
        assert (depth, colour, interlace) == (8, 0, 0), "an 8-bit grey, non-interlaced PNG"
    elif t == b"IDAT":
        idat += c
raw, rows, prev = zlib.decompress(idat), [], bytearray(W)
for y in range(H):
    f, line = raw[y * (W + 1)], bytearray(raw[y * (W + 1) + 1:(y + 1) * (W + 1)])
    for x in range(W):
        a = line[x - 1] if x else 0
        b = prev[x]
        c = prev[x - 1] if x else 0
        if f == 1: line[x] = (line[x] + a) & 255
        elif f == 2: line[x] = (line[x] + b) & 255
        elif f == 3: line[x] = (line[x] + (a + b) // 2) & 255
        elif f == 4:
            p = a + b - c; pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
    rows.append(bytes(line)); prev = line
assert w <= W and h <= H
open(dst, "wb").write(b"".join(r[:w] for r in rows[:h]))
PY

run() { # mode frames
    qemu-arm -L /usr/arm-linux-gnueabihf \
        -plugin "$work/libinsncount.so,enter=$enter,leave=$leave,out=$work/count-$1-$2.txt" \
        "$bin" "$work/frame.raw" "$w" "$h" "$2" "$1" > "$work/drv-$1-$2.json"
}
for mode in serial pingpong inplace capture; do
    run "$mode" 3
    run "$mode" "$n"
done
# The host's Förstner step (locator = forstner on the rtl and fpga backends): the fit's
# records of the frame located 1 and 3 times, the difference halved.
for reps in 1 3; do
    qemu-arm -L /usr/arm-linux-gnueabihf -plugin "$work/libinsncount.so,out=$work/count-relocate-$reps.txt" \
        "$relocate" "$work/frame.raw" "$w" "$h" "$reps" > "$work/relocate-$reps.json"
done
command="scripts/host-cost-arm.sh"
[ "$smoke" = 1 ] && command="$command --smoke"
python3 - "$work" "$n" "$w" "$h" "$smoke" "$out" "$command" <<'PY'
import json, sys
work, n, w, h, smoke, out, command = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5] == "1", sys.argv[6], sys.argv[7]
def counts(mode, frames):
    c = dict(l.split() for l in open(f"{work}/count-{mode}-{frames}.txt"))
    return {k: int(v) for k, v in c.items()}
res = {}
for mode in ["serial", "pingpong", "inplace", "capture"]:
    a, b = counts(mode, 3), counts(mode, n)
    drv = json.loads(open(f"{work}/drv-{mode}-{n}.json").read())
    assert drv["violations"] == 0 and drv["frames_ok"] == n, drv
    k = n - 3
    res[mode] = {
        "user_instructions_per_frame": (b["total"] - a["total"]) // k,
        "outside_model_instructions_per_frame": (b["outside"] - a["outside"]) // k,
        "lines_cleaned_per_frame": drv["lines_cleaned_per_frame"],
        "lines_invalidated_per_frame": drv["lines_invalidated_per_frame"],
        "user_copy_bytes_per_frame": drv["user_copy_bytes_per_frame"],
        "s2mm_bytes_per_frame": drv["s2mm_bytes_per_frame"],
        "corners_per_frame": drv["corners_per_frame"],
    }
    assert b["entries"] > a["entries"] > 0, (mode, a, b)
    assert 0 < res[mode]["outside_model_instructions_per_frame"] < res[mode]["user_instructions_per_frame"], res[mode]
lines = -(-w * h // 32)
r1, r3 = counts("relocate", 1), counts("relocate", 3)
relocated = json.loads(open(f"{work}/relocate-3.json").read())
relocate = {"user_instructions_per_frame": (r3["total"] - r1["total"]) // 2,
            "records_per_frame": relocated["records"]}
# (the smoke run's 64x48 corner of the frame has no corners: only the count is checked)
assert (smoke or relocated["records"] > 0) and relocate["user_instructions_per_frame"] > 0, relocate
print(f"host-cost-arm: {w}x{h} the host's Förstner step: {relocate}")
for mode, r in res.items():
    print(f"host-cost-arm: {w}x{h} {mode}: {r}")
pp, ip, se, cp = res["pingpong"], res["inplace"], res["serial"], res["capture"]
# What the driver must hold to (issue 17): the pixels copied once in a copying mode and
# never in place, the records never (decoded where S2MM put them); lines maintained within
# the frame's lines plus the bytes received.
assert se["user_copy_bytes_per_frame"] == w * h, se
assert pp["user_copy_bytes_per_frame"] == w * h, pp
assert ip["user_copy_bytes_per_frame"] == 0, ip
assert cp["user_copy_bytes_per_frame"] == 0, cp
assert ip["lines_cleaned_per_frame"] == 0 and pp["lines_cleaned_per_frame"] == lines, (ip, pp)
# A captured frame is cleaned whole once (DmaBuffer::lend_written: the camera may have
# written it with the CPU), and nothing else of it is maintained.
assert cp["lines_cleaned_per_frame"] == lines, cp
for r in res.values():
    assert r["lines_cleaned_per_frame"] + r["lines_invalidated_per_frame"] <= lines + r["s2mm_bytes_per_frame"], r
if smoke:
    print("host-cost-arm --smoke: the plugin counts, the markers split, the driver's counters hold")
    sys.exit(0)
doc = {
    "frame": f"{w}x{h}",
    # The headline: two frames in flight from a camera's capture buffer, the path
    # `harrier run`/`serve` take for a V4L2 GREY camera captured into harrier-capture (no
    # copy of the frame; its lines cleaned once).
    **{k: cp[k] for k in ["user_instructions_per_frame", "outside_model_instructions_per_frame",
                          "lines_cleaned_per_frame", "lines_invalidated_per_frame",
                          "user_copy_bytes_per_frame"]},
    "command": command,
    "mode": "capture: DmaBuffer::lend_written + Core::submit_from + Core::complete, two frames in flight, the frame in harrier-capture",
    "inplace": dict(ip, mode="inplace: Core::submit_in_place + Core::complete, two in flight, the frame written into the core's input slot by a device (no clean)"),
    "before": dict(se, mode="serial: Core::run_frame_report, the frame copied in, one frame in flight"),
    "pingpong_copy": dict(pp, mode="pingpong: Core::submit + Core::complete, the frame copied in, two in flight"),
    "s2mm_bytes_per_frame": cp["s2mm_bytes_per_frame"],
    "corners_per_frame": cp["corners_per_frame"],
    "host_locator": dict(relocate, what="locator = forstner on the rtl and fpga backends: harrier_sim::locator::relocate over the fit's records (sim-backend/examples/relocate_cost.rs), on top of the above; (run locating 3 times - run locating once) / 2"),
    "counted": f"(run of {n} frames - run of 3) / {n - 3}, qemu-arm 7.2 with scripts/qemu-plugin/insncount.c; "
               "outside the model: without the instructions between harrier_model_enter and harrier_model_leave",
    "goal": {"outside_model_instructions_per_frame_max": 50000,
             "lines_maintained_max": lines + cp["s2mm_bytes_per_frame"],
             "user_copy_bytes_of_the_frame": 0},
}
open(out, "w").write(json.dumps(doc, indent=2) + "\n")
print(f"host-cost-arm: wrote {out}")
PY
