#!/bin/sh
# The first-board checklist (docs/bringup.md, "The first-board checklist"), run on the board:
# `harrier selftest --board` with its report saved where you say, plus the kernel log beside
# it. Attach the three files to the first-board issue.
#
#   scripts/first-board.sh [--manifest manifest-z7020.toml] [--report DIR/NAME.json] [...]
#
# Every argument goes to `harrier selftest --board` (see `harrier selftest --help`). The
# exit code is harrier's: non-zero if any step failed. POSIX sh: the board's busybox runs it.
set -u
harrier=${HARRIER:-}
if [ -z "$harrier" ]; then
    harrier=$(command -v harrier || true)
    here=$(cd "$(dirname "$0")/.." && pwd)
    for b in "$here/target/release/harrier" "$here/target/armv7-unknown-linux-gnueabihf/release/harrier"; do
        [ -n "$harrier" ] || { [ -x "$b" ] && harrier=$b; }
    done
fi
[ -n "$harrier" ] || { echo "first-board: no harrier on PATH (or set HARRIER=/path/to/harrier)" >&2; exit 1; }

report=""
prev=""
for a in "$@"; do
    [ "$prev" = --report ] && report=$a
    case $a in --report=*) report=${a#--report=};; esac
    prev=$a
done
if [ -z "$report" ]; then
    report="harrier-first-board-$(date -u +%Y-%m-%dT%H%M%SZ).json"
    set -- "$@" --report "$report"
fi

"$harrier" selftest --board "$@"
rc=$?
# The kernel's log (root only on most kernels: CONFIG_SECURITY_DMESG_RESTRICT).
dmesg > "${report%.json}.dmesg.txt" 2>&1 || echo "(dmesg not readable as $(id -un))" > "${report%.json}.dmesg.txt"
echo "first-board: exit $rc; attach $report, ${report%.json}.txt and ${report%.json}.dmesg.txt to the issue"
exit $rc
