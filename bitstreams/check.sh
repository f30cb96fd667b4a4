#!/usr/bin/env bash
# Compiles the device-tree overlays with dtc (warnings are errors, except one that an
# overlay cannot avoid), applies each to test/zynq-base.dts (the zynq-7000.dtsi nodes they
# use, and PYNQ-Z2's IRQ_F2P[0] node) with fdtoverlay, and checks the result against EVERY
# manifest in this folder (manifest*.toml; boards may differ in part, bitstream and core
# count): each core's and DMA's UIO node under the PS bus &amba (an overlay's new bus gets
# no child devices at run time), with linux,uio-name = the manifest's name, its address and
# interrupt, FCLK0 as its clock at pl_clock_hz; no interrupt claimed twice; the u-dma-buf
# nodes with at least the manifest's sizes; the run-time overlay programs the FPGA region;
# the boot overlay keeps FCLK0 enabled (clkc fclk-enable) and fixes no pool in U-Boot's
# relocation window (0x1c000000-0x20000000).
# BITSTREAMS_DIR: check the overlays and manifests of another folder (the tests' copies).
# Needs: dtc, fdtoverlay, fdtget (Debian: device-tree-compiler), python3 (tomllib, 3.11+).
set -euo pipefail
cd "${BITSTREAMS_DIR:-$(dirname "$0")}"
out="${OUT_DIR:-$(mktemp -d)}"
mkdir -p "$out"
# avoid_unnecessary_addr_size: the boot overlay's __overlay__ for / must state #address-cells
# for reserved-memory's children, but dtc cannot see that the target (/) has children with reg.
allow=(-W no-avoid_unnecessary_addr_size)
fail=0
dtc -@ -I dts -O dtb -o "$out/zynq-base.dtb" test/zynq-base.dts
for src in harrier-overlay.dtso harrier-boot-overlay.dtso; do
    dtbo="$out/${src%.dtso}.dtbo"
    if ! dtc -@ "${allow[@]}" -I dts -O dtb -o "$dtbo" "$src" 2> "$out/dtc.err"; then
        cat "$out/dtc.err" >&2; echo "check.sh: $src does not compile" >&2; exit 1
    fi
    if [ -s "$out/dtc.err" ]; then
        cat "$out/dtc.err" >&2; echo "check.sh: $src: dtc warnings" >&2; fail=1
    fi
    fdtoverlay -i "$out/zynq-base.dtb" -o "$out/${src%.dtso}-applied.dtb" "$dtbo"
done
python3 - "$out" manifest*.toml <<'PY' || fail=1
import subprocess, sys, tomllib
out, manifests = sys.argv[1], sys.argv[2:]
errors = []
def err(msg): errors.append(msg); print("check.sh: " + msg, file=sys.stderr)
def fdt(dtb, *args):
    r = subprocess.run(["fdtget", *args, dtb], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else None
def get(dtb, node, prop, t=None):
    r = subprocess.run(["fdtget"] + (["-t", t] if t else []) + [dtb, node, prop], capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else None
def nodes(dtb, path):
    r = subprocess.run(["fdtget", "-l", dtb, path], capture_output=True, text=True)
    return r.stdout.split() if r.returncode == 0 else []
base = f"{out}/zynq-base.dtb"
base_buses = {"/", "/axi"}  # populated at boot: the only parents an overlay's devices may have
for src in ("harrier-overlay", "harrier-boot-overlay"):
    dtb = f"{out}/{src}-applied.dtb"
    # Every generic-uio node the overlay adds, wherever it is.
    added = [(p, n) for p in ("/", "/axi") for n in nodes(dtb, p) if n not in nodes(base, p)]
    for p, n in added if src == "harrier-overlay" else []:
        path = p.rstrip("/") + "/" + n
        kids = nodes(dtb, path)
        if kids and "simple-bus" in (get(dtb, path, "compatible") or ""):
            err(f"{src}: adds a bus node {path}: at run time its children {kids[:2]}... get no devices (put them under &amba)")
    # Interrupts: none claimed twice, the base tree's included (PYNQ-Z2 has SPI 29).
    def walk(path):
        yield path
        for n in nodes(dtb, path):
            yield from walk(path.rstrip("/") + "/" + n)
    irq_owner = {}
    for path in walk("/"):
        c = (get(dtb, path, "interrupts", "u") or "").split()
        for i in range(0, len(c) - 2, 3):
            spi = int(c[i + 1])
            if spi in irq_owner:
                err(f"{src}: SPI {spi} (GIC {spi + 32}) claimed by {irq_owner[spi]} and {path}")
            irq_owner[spi] = path
    if src == "harrier-overlay":
        fw = get(dtb, "/fpga-full", "firmware-name")
        if not fw:
            err(f"{src}: no fragment on the FPGA region with firmware-name: applying it does not program the PL")
    else:
        # Xilinx U-Boot relocates the device tree and initrd below fdt_high/initrd_high
        # (0x20000000): a fixed pool in 0x1c000000-0x20000000 sits on them. Let the kernel
        # place it (size + alignment, no reg).
        for n in nodes(dtb, "/reserved-memory"):
            reg = (get(dtb, f"/reserved-memory/{n}", "reg", "x") or "").split()
            for k in range(0, len(reg) - 1, 2):
                lo, size = int(reg[k], 16), int(reg[k + 1], 16)
                if lo < 0x20000000 and lo + size > 0x1c000000:
                    err(f"{src}: /reserved-memory/{n} is fixed at 0x{lo:x}+0x{size:x}, inside U-Boot's relocation window 0x1c000000-0x20000000 (fdt_high/initrd_high): give size and alignment, no reg")
        fe = get(dtb, "/axi/slcr@f8000000/clkc@100", "fclk-enable", "u")
        if not fe or not int(fe) & 1:
            err(f"{src}: clkc fclk-enable bit 0 not set: the kernel gates FCLK0 at boot (clk: Disabling unused clocks)")
    # The camera's capture buffer (v4l2:DEV:GREY@harrier-capture): at least two slots of
    # the largest frame a manifest's input buffer takes, in whole pages.
    cap = "/harrier-capture"
    if get(dtb, cap, "device-name") != "harrier-capture":
        err(f"{src}: no u-dma-buf harrier-capture (a camera's frames are then copied)")
    else:
        cap_size = int(get(dtb, cap, "size", "u") or 0)
        if cap_size < 2 * 1241 * 376 or cap_size % 4096:
            err(f"{src}: harrier-capture is {cap_size} bytes: two 1241x376 frames in whole pages need {2 * 466944}")
    for mpath in manifests:
        with open(mpath, "rb") as f:
            m = tomllib.load(f)
        checked = 0
        for core in m["core"]:
            for kind in ("core", "dma"):
                name, addr, irq = core[f"{kind}_uio"], core[f"{kind}_base"], core[f"{kind}_irq"]
                node = f"/axi/{name}@{addr:x}"
                if get(dtb, node, "compatible") != "generic-uio":
                    err(f"{src} vs {mpath}: no generic-uio node {node}"); continue
                if get(dtb, node, "linux,uio-name") != name:
                    err(f"{src} vs {mpath}: {node}: linux,uio-name is not {name!r} (6.10+ names it {name}@{addr:x})")
                reg = get(dtb, node, "reg", "x")
                if not reg or int(reg.split()[0], 16) != addr:
                    err(f"{src} vs {mpath}: {node}: reg {reg}, manifest 0x{addr:x}")
                it = (get(dtb, node, "interrupts", "u") or "x x x").split()
                if it[0] != "0" or int(it[1]) + 32 != irq:
                    err(f"{src} vs {mpath}: {node}: interrupts {it}, manifest GIC {irq}")
                if not get(dtb, node, "clocks", "x"):
                    err(f"{src} vs {mpath}: {node}: no clocks (FCLK0)")
                if kind == "core":
                    # Near pl_clock_hz and not below it: the kernel keeps the highest rate
                    # not above the request, so the request must reach PLL / 6 rounded up
                    # (driver/tests/driver/bitstreams.rs checks it on every board's PLL).
                    rate = get(dtb, node, "assigned-clock-rates", "u")
                    want = m["pl_clock_hz"]
                    if rate is None or not want <= int(rate) <= want + want // 200:
                        err(f"{src} vs {mpath}: {node}: assigned-clock-rates {rate}, manifest pl_clock_hz {want} (ask at least that, within 0.5%)")
                checked += 1
            for kind in ("input", "output"):
                buf = core[f"{kind}_buffer"]
                if get(dtb, f"/{buf}", "device-name") != buf:
                    err(f"{src} vs {mpath}: u-dma-buf {buf} missing"); continue
                size = int(get(dtb, f"/{buf}", "size", "u") or 0)
                if size < core[f"{kind}_bytes"]:
                    err(f"{src} vs {mpath}: {buf} is {size} bytes, manifest {kind}_bytes {core[kind + '_bytes']}")
        print(f"check.sh: {src}.dtso vs {mpath}: {len(m['core'])} cores, {checked} UIO nodes checked")
sys.exit(1 if errors else 0)
PY
exit $fail
