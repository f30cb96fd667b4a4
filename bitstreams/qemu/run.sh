#!/usr/bin/env bash
# The Linux side on a real kernel: boots Debian's linux-source-6.1, built with the project's
# kernel config fragment (build-kernel.sh, cached), in QEMU's emulated Zynq-7000
# (xilinx-zynq-a9, the ZC702 device tree) with u-dma-buf, dtbocfg and fclkcfg built from
# bitstreams/linux/modules, a busybox initramfs with the armv7 `harrier` and the driver's
# guest tests (driver/tests/guest.rs), and runs guest/init's tests in three boots:
#   boot:    harrier-boot-overlay merged into the tree (fdtoverlay), register windows in
#            reserved DDR preloaded with the cores' ID/VERSION/CAPS (-device loader);
#   runtime: the plain tree, harrier-overlay applied, removed and re-applied via configfs.
#   dma:     PetaLinux-style xlnx,axi-dma nodes bound by xilinx_dma (CONFIG_XILINX_DMA), the
#            conflict harrier probe names, and the documented fix.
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
for m in u-dma-buf dtbocfg fclkcfg; do
    rm -rf "$work/mod/$m" && mkdir -p "$work/mod" && cp -r "$root/bitstreams/linux/modules/$m" "$work/mod/$m"
    chmod -R u+w "$work/mod/$m"
    (cd "$work/mod/$m" && make -s KERNEL_SRC="$kdir" ARCH=arm CROSS_COMPILE=$cross >/dev/null)
done

# harrier (with the v4l2 source: bindgen needs libclang and the armhf headers) and the
# driver's guest tests, for the Cortex-A9.
export BINDGEN_EXTRA_CLANG_ARGS_armv7_unknown_linux_gnueabihf="--sysroot=/usr/arm-linux-gnueabihf"
cargo build -q --release --target $target -p harrier --no-default-features --features v4l2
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
# i*0x10000, but core0's DMA at 0xe2000000, below), and the GIC distributor as one more UIO
# device for raising interrupt lines.
regs=0x1d000000
boot_dtb="$work/boot.dtb"
fdtoverlay -i "$base" -o "$boot_dtb" "$work/harrier-boot-overlay.dtbo"
fdtput -p -t x "$boot_dtb" /reserved-memory/harrier-regs@1d000000 reg $regs 0x100000
fdtput -t s "$boot_dtb" /reserved-memory/harrier-regs@1d000000 no-map ""
fdtput -p -t s "$boot_dtb" /axi/harrier-test-gicd compatible generic-uio
fdtput -t s "$boot_dtb" /axi/harrier-test-gicd linux,uio-name harrier-test-gicd
fdtput -t x "$boot_dtb" /axi/harrier-test-gicd reg 0xf8f01000 0x1000
mkdir -p "$work/boot" "$work/runtime" "$work/dma"
python3 - "$manifest" "$work" $regs <<'PY'
import sys, tomllib, struct, subprocess
mpath, work, regs = sys.argv[1], sys.argv[2], int(sys.argv[3], 16)
m = tomllib.load(open(mpath, "rb"))
image = bytearray(0x100000)
expect = []
for i, c in enumerate(m["core"]):
    core, dma = regs + i * 0x10000, regs + 0x80000 + i * 0x10000
    # core0's DMA in QEMU's NOR flash window (reads 0, writes ignored): its reset bit reads
    # back clear, so Core::open's DMA reset and start complete (guest.rs core_opens_as_this_user).
    dma = 0xE2000000 if i == 0 else dma
    for kind, addr, size in (("core", core, 0x1000), ("dma", dma, 0x10000)):
        node = f"/axi/{c[kind + '_uio']}@{c[kind + '_base']:x}"
        subprocess.run(["fdtput", "-t", "x", f"{work}/boot.dtb", node, "reg", hex(addr), hex(size)], check=True)
        expect.append(f"uio {c[kind + '_uio']} {size:#x} {c[kind + '_irq']}")
    for kind in ("input", "output"):
        expect.append(f"buf {c[kind + '_buffer']} {c[kind + '_bytes']:#x}")
    struct.pack_into("<3I", image, core - regs, c["id"], c["version"], c.get("caps", 0))
open(f"{work}/regs.bin", "wb").write(image)
for mode in ("boot", "runtime", "dma"):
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
    # The kernel's config where Debian installs it (harrier selftest --board reads it).
    mkdir -p "$ir/boot" && cp "$kdir/.config" "$ir/boot/config-$(cat "$kdir/include/config/kernel.release" 2>/dev/null || make -s -C "$kdir" kernelrelease)"
    cp "$CARGO_TARGET_DIR/$target/release/harrier" "$guest_bin" "$ir/harrier/"
    mv "$ir/harrier/$(basename "$guest_bin")" "$ir/harrier/guest-tests"
    ${cross}strip --strip-debug "$ir/harrier/harrier" "$ir/harrier/guest-tests"
    # Their shared libraries (glibc, libgcc_s) from the cross toolchain's sysroot.
    for lib in $(${cross}readelf -d "$ir/harrier/harrier" "$ir/harrier/guest-tests" | sed -n 's/.*NEEDED.*\[\(.*\)\]/\1/p' | sort -u); do
        cp -L "/usr/arm-linux-gnueabihf/lib/$lib" "$ir/lib/"
    done
    cp "$work"/mod/*/*.ko "$work"/*.dtbo "$ir/harrier/"
    cp "$work/$1/expect" "$work/$1/pl_clock_hz" "$ir/harrier/"
    cp "$manifest" "$ir/harrier/manifest.toml"
    [ ! -e "$work/$1/manifest.toml" ] || cp "$work/$1/manifest.toml" "$ir/harrier/$1-manifest.toml"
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

# dma: a PetaLinux base tree (an xlnx,axi-dma node for core0's and core1's DMA, as its
# device-tree generator writes them; this kernel has CONFIG_XILINX_DMA like linux-xlnx's)
# plus the overlay's UIO nodes for the same two DMAs; core1's PetaLinux node deleted as
# docs/bringup.md says (/delete-node/, in the source). The DMA windows sit in QEMU's NOR
# flash window at 0xe2000000 (reads 0, writes ignored), so the engines' reset bit reads back
# clear and xilinx_dma's probe completes; on plain memory it stays set and that probe fails
# ("reset timeout"), binding nothing.
dma_dtb="$work/dma.dtb"
cp "$base" "$dma_dtb"
intc=$(fdtget -t x "$dma_dtb" /axi/interrupt-controller@f8f01000 phandle)
clkc=$(fdtget -t x "$dma_dtb" /axi/slcr@f8000000/clkc@100 phandle)
mkdir -p "$work/dma"
sed -e '0,/^dma_base = 0x4040_0000/s//dma_base = 0xE200_0000/' -e '0,/^dma_base = 0x4041_0000/s//dma_base = 0xE201_0000/' \
    "$manifest" > "$work/dma/manifest.toml"
for i in 0 1; do
    a=$(printf %x $((0xe2000000 + i * 0x10000))) spi=$((31 + 2 * i))
    n=/axi/dma@$a u=/axi/harrier-dma$i@$a
    fdtput -p -t s "$dma_dtb" $n compatible xlnx,axi-dma-7.1 xlnx,axi-dma-1.00.a
    fdtput -t x "$dma_dtb" $n reg 0x$a 0x10000
    fdtput -t x "$dma_dtb" $n interrupt-parent "$intc"
    fdtput -t u "$dma_dtb" $n interrupts 0 $spi 4
    fdtput -t s "$dma_dtb" $n clock-names s_axi_lite_aclk m_axi_mm2s_aclk m_axi_s2mm_aclk
    fdtput -t x "$dma_dtb" $n clocks "$clkc" 15 "$clkc" 15 "$clkc" 15
    fdtput -t x "$dma_dtb" $n xlnx,addrwidth 0x20
    fdtput -t x "$dma_dtb" $n '#dma-cells' 1
    for ch in mm2s:$a s2mm:$(printf %x $((0x$a + 0x30))); do
        c=$n/dma-channel@${ch#*:}
        fdtput -p -t s "$dma_dtb" $c compatible xlnx,axi-dma-${ch%%:*}-channel
        fdtput -t u "$dma_dtb" $c interrupts 0 $spi 4
        fdtput -t x "$dma_dtb" $c xlnx,datawidth 0x40
    done
    fdtput -p -t s "$dma_dtb" $u compatible generic-uio
    fdtput -t s "$dma_dtb" $u linux,uio-name harrier-dma$i
    fdtput -t x "$dma_dtb" $u reg 0x$a 0x10000
    fdtput -t x "$dma_dtb" $u interrupt-parent "$intc"
    fdtput -t u "$dma_dtb" $u interrupts 0 $spi 4
done
{ dtc -q -I dtb -O dts "$dma_dtb"; echo '/delete-node/ &{/axi/dma@e2010000};'; } > "$work/dma.dts"
dtc -q -I dts -O dtb -o "$dma_dtb" "$work/dma.dts"
boot dma "$dma_dtb"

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
expect_tests boot boot-cma-pool boot-overlay-devices pl-programmed fclk0-enabled harrier-probe fclk-model user-grant user-probe user-core-open \
    driver-os-layer v4l2-grey v4l2-yuyv v4l2-dma board-selftest
expect_tests runtime runtime-overlay-amba_pl runtime-gone-after-old runtime-unprogrammed-refused \
    runtime-bad-bitstream-refused pl-programmed runtime-overlay-apply runtime-overlay-devices runtime-fclk0 runtime-probe runtime-board-selftest \
    runtime-user-grant runtime-user-no-fclkcfg runtime-user-probe runtime-overlay-remove runtime-gone-after-remove runtime-overlay-reapply \
    runtime-overlay-devices-again runtime-overlay-remove-again harrier-load-refused
expect_tests dma dma-driver-bound dma-conflict-named dma-fixed-uio
if [ "$fail" != 0 ]; then
    log "FAILED; serial logs: $work/boot.log $work/runtime.log $work/dma.log"
    [ -n "${OUT_DIR:-}" ] || { tail -n 60 "$work/boot.log" "$work/runtime.log" "$work/dma.log" >&2; }
    exit 1
fi
log "all guest tests passed ($(($(date +%s) - t0)) s)"
