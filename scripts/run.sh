#!/usr/bin/env bash
# Builds hawkeye and runs the pipeline on the simulated arena (the embedded default config).
# Extra arguments go to `hawkeye run`, e.g. scripts/run.sh --duration 10 --json
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release --workspace --bins
exec target/release/hawkeye run "$@"
