#!/usr/bin/env bash
# Compiles the device-tree overlays with dtc (warnings are errors, except one that an
# overlay cannot avoid), applies them to a minimal Zynq base tree with fdtoverlay, and
# checks that every UIO and u-dma-buf node the manifests name is in the result with the
# manifest's address and interrupt. Needs: dtc, fdtoverlay, fdtget (Debian: device-tree-compiler).
set -euo pipefail
cd "$(dirname "$0")"
out="${OUT_DIR:-$(mktemp -d)}"
mkdir -p "$out"
# avoid_unnecessary_addr_size: an overlay's __overlay__ node must state #address-cells for
# its children's reg, but dtc cannot see that the target (/) has children with reg.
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
    merged="$out/${src%.dtso}-applied.dtb"
    fdtoverlay -i "$out/zynq-base.dtb" -o "$merged" "$dtbo"
    # Every node of the manifest, with its address and GIC interrupt.
    nodes=0
    while read -r name base irq; do
        nodes=$((nodes + 1))
        node="/amba_pl/$name@$(printf '%08x' "$base")"
        compat=$(fdtget "$merged" "$node" compatible)
        [ "$compat" = "generic-uio" ] || { echo "$src: $node is not generic-uio" >&2; fail=1; }
        reg=$(fdtget -tx "$merged" "$node" reg | awk '{print $1}')
        [ "$((16#$reg))" = "$((base))" ] || { echo "$src: $node reg $reg" >&2; fail=1; }
        spi=$(fdtget "$merged" "$node" interrupts | awk '{print $2}')
        [ "$((spi + 32))" = "$irq" ] || { echo "$src: $node interrupt SPI $spi, manifest GIC $irq" >&2; fail=1; }
    done < <(awk -F' *= *' '
        /^core_uio/ {gsub(/"/,"",$2); cu=$2} /^dma_uio/ {gsub(/"/,"",$2); du=$2}
        /^core_base/ {split($2,a," "); gsub(/_/,"",a[1]); cb=a[1]} /^dma_base/ {split($2,a," "); gsub(/_/,"",a[1]); db=a[1]}
        /^core_irq/ {split($2,a," "); ci=a[1]} /^dma_irq/ {split($2,a," "); print cu, cb, ci; print du, db, a[1]}
    ' manifest.toml)
    bufs=0
    for buf in $(sed -n 's/^\(input\|output\)_buffer = "\(.*\)"/\2/p' manifest.toml); do
        bufs=$((bufs + 1))
        name=$(fdtget "$merged" "/$buf" device-name)
        [ "$name" = "$buf" ] || { echo "$src: u-dma-buf $buf missing" >&2; fail=1; }
    done
    if [ "$nodes" != 10 ] || [ "$bufs" != 10 ]; then
        echo "check.sh: $src: checked $nodes UIO nodes and $bufs buffers, expected 10 and 10" >&2; fail=1
    fi
    echo "check.sh: $src: $nodes UIO nodes and $bufs u-dma-buf nodes match manifest.toml ($(stat -c %s "$dtbo") bytes)"
done
cmp <(grep -v '^part\|^bitstream\|^#' manifest.toml) <(grep -v '^part\|^bitstream\|^#' manifest-z7020.toml) \
    || { echo "check.sh: the two manifests differ beyond part and bitstream" >&2; fail=1; }
exit $fail
