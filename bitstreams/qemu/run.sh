#!/usr/bin/env bash
# The Linux side on a real kernel: boots Debian's linux-source-6.1, built with the project's
# kernel config fragment (build-kernel.sh, cached), in QEMU's emulated Zynq-7000
# (xilinx-zynq-a9, the ZC702 device tree) with u-dma-buf and dtbocfg built from
# bitstreams/linux/modules, a busybox initramfs with the armv7 `harrier` and the driver's
# guest tests (driver/tests/guest.rs), and runs guest/init's tests in two boots:
#   boot:    harrier-boot-overlay merged into the tree (fdtoverlay), register windows in
#            reserved DDR preloaded with the cores' ID/VERSION/CAPS (-device loader);
#   runtime: the plain tree, harrier-overlay applied, removed and re-applied via configfs.
# Each test prints "HARRIER-TEST PASS|FAIL|XFAIL name: detail"; this script fails on a FAIL,
# a missing test, or a boot that does not finish within $QEMU_TIMEOUT seconds.
# Installs through scripts/setup.sh --qemu (qemu-system-arm, linux-source-6.1, busybox-static:armhf,
# flex, bison, bc, cpio, libssl-dev, libclang-dev). OUT_DIR keeps the work files.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="${OUT_DIR:-$(mktemp -d)}"
mkdir -p "$work"
timeout_s="${QEMU_TIMEOUT:-600}"
manifest="${HARRIER_MANIFEST:-$root/bitstreams/manifest.toml}"
target=armv7-unknown-linux-gnueabihf
cross=arm-linux-gnueabihf-
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
log() { echo "qemu: $*" >&2; }

"$root/scripts/setup.sh" --qemu
t0=$(date +%s)
kdir=$("$here/build-kernel.sh" | tail -n1)
log "kernel $kdir ($(($(date +%s) - t0)) s)"

# The out-of-tree modules, from the vendored sources, against that kernel.
for m in u-dma-buf dtbocfg; do
    rm -rf "$work/mod/$m" && mkdir -p "$work/mod" && cp -r "$root/bitstreams/linux/modules/$m" "$work/mod/$m"
    chmod -R u+w "$work/mod/$m"
    (cd "$work/mod/$m" && make -s KERNEL_SRC="$kdir" ARCH=arm CROSS_COMPILE=$cross >/dev/null)
done

# harrier (with the v4l2 source: bindgen needs libclang and the armhf headers) and the
# driver's guest tests, for the Cortex-A9.
export BINDGEN_EXTRA_CLANG_ARGS_armv7_unknown_linux_gnueabihf="--sysroot=/usr/arm-linux-gnueabihf"
cargo build -q --release --target $target -p harrier-runtime --features v4l2
guest_bin=$(cargo test -q --release --target $target -p harrier-driver --test guest --no-run \
    --message-format=json | sed -n 's/.*"executable":"\([^"]*\)".*/\1/p' | tail -n1)
[ -x "$guest_bin" ] || { log "no guest test binary"; exit 1; }

# Device trees: the ZC702's (with symbols) and the overlays.
base="$kdir/arch/arm/boot/dts/zynq-zc702.dtb"
for o in harrier-overlay harrier-boot-overlay; do
    dtc -q -@ -I dts -O dtb -o "$work/$o.dtbo" "$root/bitstreams/$o.dtso"
done
dtc -q -@ -I dts -O dtb -o "$work/amba_pl-overlay.dtbo" "$root/bitstreams/test/amba_pl-overlay.dtso"
# The run-time overlay as a board whose PL is already programmed uses it (no firmware-name:
# QEMU's devcfg cannot complete a configuration), and one naming a bitstream with no sync word.
cp "$work/harrier-overlay.dtbo" "$work/harrier-overlay-external.dtbo"
fdtput -d "$work/harrier-overlay-external.dtbo" /fragment@0/__overlay__ firmware-name
cp "$work/harrier-overlay.dtbo" "$work/harrier-overlay-nosync.dtbo"
fdtput -t s "$work/harrier-overlay-nosync.dtbo" /fragment@0/__overlay__ firmware-name harrier-nosync.bin

# boot: the boot overlay merged; each core's and DMA's reg moved into a reserved, unmapped
# DDR range that QEMU preloads (core i at 0x1d000000 + i*0x10000, its DMA at 0x1d080000 +
# i*0x10000), and the GIC distributor as one more UIO device for raising interrupt lines.
regs=0x1d000000
boot_dtb="$work/boot.dtb"
fdtoverlay -i "$base" -o "$boot_dtb" "$work/harrier-boot-overlay.dtbo"
fdtput -p -t x "$boot_dtb" /reserved-memory/harrier-regs@1d000000 reg $regs 0x100000
fdtput -t s "$boot_dtb" /reserved-memory/harrier-regs@1d000000 no-map ""
fdtput -p -t s "$boot_dtb" /axi/harrier-test-gicd compatible generic-uio
fdtput -t s "$boot_dtb" /axi/harrier-test-gicd linux,uio-name harrier-test-gicd
fdtput -t x "$boot_dtb" /axi/harrier-test-gicd reg 0xf8f01000 0x1000
mkdir -p "$work/boot" "$work/runtime"
python3 - "$manifest" "$work" $regs <<'PY'
import sys, tomllib, struct, subprocess
mpath, work, regs = sys.argv[1], sys.argv[2], int(sys.argv[3], 16)
m = tomllib.load(open(mpath, "rb"))
image = bytearray(0x100000)
expect = []
for i, c in enumerate(m["core"]):
    core, dma = regs + i * 0x10000, regs + 0x80000 + i * 0x10000
    for kind, addr, size in (("core", core, 0x1000), ("dma", dma, 0x10000)):
        node = f"/axi/{c[kind + '_uio']}@{c[kind + '_base']:x}"
        subprocess.run(["fdtput", "-t", "x", f"{work}/boot.dtb", node, "reg", hex(addr), hex(size)], check=True)
        expect.append(f"uio {c[kind + '_uio']} {size:#x} {c[kind + '_irq']}")
    for kind in ("input", "output"):
        expect.append(f"buf {c[kind + '_buffer']} {c[kind + '_bytes']:#x}")
    struct.pack_into("<3I", image, core - regs, c["id"], c["version"], c.get("caps", 0))
open(f"{work}/regs.bin", "wb").write(image)
for mode in ("boot", "runtime"):
    open(f"{work}/{mode}/expect", "w").write("\n".join(expect) + "\n")
    open(f"{work}/{mode}/pl_clock_hz", "w").write(f"{m['pl_clock_hz']}\n")
PY

# The initramfs: busybox (armhf, static), guest/init, harrier, the guest tests, the modules,
# the overlays, the manifest, and a bitstream for the FPGA manager (a .bin: the sync word
# the Zynq driver looks for, then no-ops; QEMU's devcfg does not configure anything).
initramfs() { # initramfs MODE
    local ir="$work/ir-$1"
    rm -rf "$ir" && mkdir -p "$ir"/{bin,sbin,dev,proc,sys,tmp,lib/firmware,harrier/firmware}
    cp /bin/busybox "$ir/bin/busybox"
    [ "$(od -An -tx1 -j18 -N1 /bin/busybox | tr -d ' ')" = 28 ] \
        || { log "/bin/busybox is not ARM (apt-get install busybox-static:armhf)"; exit 1; }
    cp "$here/guest/init" "$ir/init"
    cp "$CARGO_TARGET_DIR/$target/release/harrier" "$guest_bin" "$ir/harrier/"
    mv "$ir/harrier/$(basename "$guest_bin")" "$ir/harrier/guest-tests"
    ${cross}strip --strip-debug "$ir/harrier/harrier" "$ir/harrier/guest-tests"
    # Their shared libraries (glibc, libgcc_s) from the cross toolchain's sysroot.
    for lib in $(${cross}readelf -d "$ir/harrier/harrier" "$ir/harrier/guest-tests" | sed -n 's/.*NEEDED.*\[\(.*\)\]/\1/p' | sort -u); do
        cp -L "/usr/arm-linux-gnueabihf/lib/$lib" "$ir/lib/"
    done
    cp "$work/mod/u-dma-buf/u-dma-buf.ko" "$work/mod/dtbocfg/dtbocfg.ko" "$work"/*.dtbo "$ir/harrier/"
    cp "$work/$1/expect" "$work/$1/pl_clock_hz" "$ir/harrier/"
    cp "$manifest" "$ir/harrier/manifest.toml"
    python3 -c 'import sys; sys.stdout.buffer.write(b"\xff" * 32 + bytes.fromhex("bb000000 44002211 ffffffff ffffffff 665599aa 00000020") + b"\x00\x00\x00\x20" * 64)' \
        > "$ir/harrier/firmware/harrier.bin"
    cp "$ir/harrier/firmware/harrier.bin" "$ir/lib/firmware/harrier.bin"
    head -c 312 /dev/zero > "$ir/lib/firmware/harrier-nosync.bin"
    mknod "$ir/dev/console" c 5 1
    (cd "$ir" && find . | cpio -o -H newc --quiet) | gzip -1 > "$work/$1.cpio.gz"
}

boot() { # boot MODE DTB [QEMU ARGS...]: the guest's serial log in $work/MODE.log
    local mode=$1 dtb=$2; shift 2
    initramfs "$mode"
    log "booting ($mode)"
    local t=$(date +%s) rc=0
    timeout "$timeout_s" qemu-system-arm -M xilinx-zynq-a9 -m 512M -nographic -no-reboot \
        -monitor none -serial null -serial stdio \
        -kernel "$kdir/arch/arm/boot/zImage" -dtb "$dtb" -initrd "$work/$mode.cpio.gz" \
        -append "console=ttyPS0,115200 rdinit=/init uio_pdrv_genirq.of_id=generic-uio cma=64M harrier.mode=$mode" \
        "$@" < /dev/null > "$work/$mode.log" 2>&1 || rc=$?
    log "$mode: qemu exit $rc after $(($(date +%s) - t)) s"
    [ "$rc" != 124 ] || echo "HARRIER-TEST FAIL $mode-boot: no DONE within $timeout_s s (hung?)" >> "$work/$mode.log"
}

boot boot "$boot_dtb" -device loader,file="$work/regs.bin",addr=$regs,force-raw=on
# runtime: the plain ZC702 tree, with fclk-enable as a mainline base tree needs it (the
# run-time overlay cannot hold FCLK0 on; see README.md).
cp "$base" "$work/runtime.dtb"
fdtput -t x "$work/runtime.dtb" /axi/slcr@f8000000/clkc@100 fclk-enable 0x1
boot runtime "$work/runtime.dtb"

fail=0
expect_tests() { # MODE NAME...: each must PASS (or XFAIL) in MODE's log
    local mode=$1; shift
    grep -a '^HARRIER-TEST' "$work/$mode.log" | sed "s/^/[$mode] /" >&2
    grep -aq '^HARRIER-TEST DONE' "$work/$mode.log" || { log "$mode: the guest did not finish"; fail=1; }
    ! grep -aq '^HARRIER-TEST FAIL' "$work/$mode.log" || fail=1
    for n in "$@"; do
        grep -aEq "^HARRIER-TEST (PASS|XFAIL) $n:" "$work/$mode.log" || { log "$mode: $n did not pass"; fail=1; }
    done
}
expect_tests boot boot-overlay-devices pl-programmed fclk0-enabled harrier-probe driver-os-layer v4l2-grey v4l2-yuyv
expect_tests runtime runtime-overlay-amba_pl runtime-gone-after-old runtime-unprogrammed-refused \
    runtime-bad-bitstream-refused pl-programmed runtime-overlay-apply runtime-overlay-devices runtime-fclk0 runtime-probe \
    runtime-overlay-remove runtime-gone-after-remove runtime-overlay-reapply \
    runtime-overlay-devices-again runtime-overlay-remove-again harrier-load-refused
if [ "$fail" != 0 ]; then
    log "FAILED; serial logs: $work/boot.log $work/runtime.log"
    [ -n "${OUT_DIR:-}" ] || { tail -n 60 "$work/boot.log" "$work/runtime.log" >&2; }
    exit 1
fi
log "all guest tests passed ($(($(date +%s) - t0)) s)"
