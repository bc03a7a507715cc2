#!/usr/bin/env bash
# scripts/fuzz.sh [TARGET] [SECONDS]: run the fuzz targets of fuzz/ (cargo-fuzz, libFuzzer).
#   TARGET   one of `cargo fuzz list` (serial_frames, config_toml, live_value, mcap_reader,
#            control_request, calibration_csv);
#            all of them, one after the other, when absent or "all"
#   SECONDS  how long each target runs (default 60)
# Starts from the committed seeds (fuzz/corpus/TARGET) and the crash inputs kept after their
# fix (fuzz/regressions/TARGET); what the fuzzer adds goes to fuzz/target/corpus/TARGET, never
# into the committed seeds. A crash stops the run and is saved under fuzz/artifacts/TARGET/:
# copy it into fuzz/regressions/TARGET/, fix the decoder, and the stable replay tests
# (docs/testing.md, "Fuzzing") keep it fixed. Exit status: cargo fuzz's (0 when nothing
# crashed). Needs cargo-fuzz (`cargo install cargo-fuzz`); runs on the stable toolchain with
# RUSTC_BOOTSTRAP=1 (cargo-fuzz's sanitizer flags are nightly-only).
set -euo pipefail
cd "$(dirname "$0")/../fuzz"

target="${1:-all}"
seconds="${2:-60}"
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || [ "$seconds" -lt 1 ]; then
    echo "fuzz.sh: SECONDS must be a positive whole number, not '$seconds'" >&2
    exit 2
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz.sh: cargo-fuzz is not installed (cargo install cargo-fuzz)" >&2
    exit 2
fi
export RUSTC_BOOTSTRAP=1

all=$(cargo fuzz list)
if [ "$target" = all ]; then
    targets=$all
elif grep -qx -- "$target" <<<"$all"; then
    targets=$target
else
    echo "fuzz.sh: unknown target '$target'; the targets are:" $all >&2
    exit 2
fi

for t in $targets; do
    scratch="target/corpus/$t"
    mkdir -p "$scratch" "corpus/$t" "regressions/$t"
    echo "fuzz.sh: $t for ${seconds} s" >&2
    # cargo fuzz's default build: optimised, with debug assertions and overflow checks (an
    # arithmetic overflow on a crafted length is a finding), AddressSanitizer on.
    cargo fuzz run "$t" "$scratch" "corpus/$t" "regressions/$t" -- \
        -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1
done
