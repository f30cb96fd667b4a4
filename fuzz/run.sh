#!/usr/bin/env bash
# Fuzzes the decoders (fuzz/fuzz_targets: the protocol, the corner files) with libFuzzer
# for a bounded time each, starting from the corpus kept in fuzz/corpus/ (new inputs go to
# a scratch folder, not the repository). Usage: fuzz/run.sh [SECONDS_PER_TARGET, default 25]
#
# Needs the nightly toolchain (installed here if missing: `rustup toolchain install
# nightly --profile minimal`). Builds the targets as cargo-fuzz does (SanitizerCoverage,
# --cfg fuzzing), without installing cargo-fuzz itself; no sanitizer, the code is safe Rust.
set -euo pipefail
cd "$(dirname "$0")"
secs="${1:-25}"
rustup run nightly rustc --version >/dev/null 2>&1 \
  || rustup toolchain install nightly --profile minimal >/dev/null
host="$(rustc -vV | sed -n 's/^host: //p')"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/../target}/fuzz"
export RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions -Coverflow-checks"
cargo +nightly build --quiet --release --target "$host" --bins
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
for t in protocol_decode corner_file; do
  mkdir -p "$scratch/$t"
  echo "fuzz: $t for ${secs}s"
  "$CARGO_TARGET_DIR/$host/release/$t" "$scratch/$t" "corpus/$t" \
    -max_total_time="$secs" -max_len=8192 -timeout=10 -rss_limit_mb=1024 \
    -artifact_prefix="$scratch/" -print_final_stats=1 2>"$scratch/$t.log" \
    || { tail -40 "$scratch/$t.log"; cp "$scratch"/crash-* . 2>/dev/null; exit 1; }
  grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$scratch/$t.log" | sed "s/^/  /"
done
