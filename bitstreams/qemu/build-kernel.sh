#!/usr/bin/env bash
# Builds the Zynq kernel for the QEMU tests from Debian's linux-source-6.1: allnoconfig plus
# bitstreams/linux/harrier.cfg (the fragment a board's PetaLinux/Yocto build adds) plus
# qemu.cfg (the machine), zImage, zynq-zc702.dtb with symbols (-@, so overlays apply), and
# modules_prepare + Module.symvers for the out-of-tree modules.
# The result is cached in $HARRIER_CACHE/kernel-<key> (default /var/cache/harrier), the key
# hashing the two fragments, the source package's version and RECIPE below: an unchanged
# tree does not rebuild. Prints the cache directory on its last line.
set -euo pipefail
RECIPE=1 # bump when the steps below change what they build
here="$(cd "$(dirname "$0")" && pwd)"
frags=("$here/../linux/harrier.cfg" "$here/qemu.cfg")
cache="${HARRIER_CACHE:-/var/cache/harrier}"
tarball=/usr/src/linux-source-6.1.tar.xz
ver=$(dpkg-query -W -f='${Version}' linux-source-6.1 2>/dev/null) \
    || { echo "build-kernel: linux-source-6.1 is not installed (scripts/setup.sh --qemu)" >&2; exit 1; }
key=$( { echo "recipe $RECIPE linux-source-6.1 $ver"; cat "${frags[@]}"; } | sha256sum | cut -c1-16)
out="$cache/kernel-$key"
if [ -e "$out/.done" ]; then echo "$out"; exit 0; fi
mkdir -p "$cache"
# One build at a time per cache (two CI runs on this machine share it).
exec 9> "$cache/.lock"
flock 9
if [ -e "$out/.done" ]; then echo "$out"; exit 0; fi

src="$cache/linux-source-$ver"
if [ ! -e "$src/.done" ]; then
    echo "build-kernel: unpacking $tarball" >&2
    rm -rf "$src.tmp" && mkdir -p "$src.tmp"
    tar -xJf "$tarball" -C "$src.tmp" --strip-components=1
    touch "$src.tmp/.done" && rm -rf "$src" && mv "$src.tmp" "$src"
fi

echo "build-kernel: building $out (linux-source-6.1 $ver; several minutes)" >&2
tmp="$out.tmp"
rm -rf "$tmp"
# Start from the last kernel built from the same source, if any: kbuild then recompiles
# only what the changed options touch (a full build is ~25 min on 2 busy cores).
# (none, or none from this source: the pipeline fails, which set -e would make fatal)
seed=$(ls -dt "$cache"/kernel-*/.done 2>/dev/null | while read -r d; do
    d=${d%/.done}; [ "$(cat "$d/.source" 2>/dev/null)" = "$src" ] && echo "$d" && break; done) || seed=""
if [ -n "$seed" ]; then cp -a "$seed" "$tmp" && rm -f "$tmp/.done"; else mkdir -p "$tmp"; fi
echo "$src" > "$tmp/.source"
k=(make -s -C "$src" O="$tmp" ARCH=arm CROSS_COMPILE=arm-linux-gnueabihf- -j"$(nproc)")
"${k[@]}" allnoconfig >/dev/null
KCONFIG_CONFIG="$tmp/.config" "$src/scripts/kconfig/merge_config.sh" -m -O "$tmp" "$tmp/.config" "${frags[@]}" >/dev/null
"${k[@]}" olddefconfig >/dev/null
# Every option the fragments ask for must be in the result (a dependency Kconfig dropped
# silently would otherwise surface only as a missing device in the guest).
missing=0
while read -r opt; do
    grep -qx "$opt" "$tmp/.config" || { echo "build-kernel: $opt did not take (check its dependencies)" >&2; missing=1; }
done < <(grep -h '^CONFIG_' "${frags[@]}")
[ "$missing" = 0 ] || exit 1
"${k[@]}" zImage modules
"${k[@]}" DTC_FLAGS=-@ zynq-zc702.dtb
"${k[@]}" modules_prepare
touch "$tmp/.done"
rm -rf "$out" && mv "$tmp" "$out"
echo "$out"
