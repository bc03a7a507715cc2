#!/usr/bin/env bash
# The whole test suite: formatting, lints, unit tests, then the multi-process tests (one at a
# time: each starts real pipelines on its own iceoryx2 instance).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo fmt --all -- --check
cargo build --release --workspace --all-targets
cargo clippy --release --workspace --all-targets -- -D warnings
cargo test --release --workspace --exclude hawkeye-e2e
cargo test --release -p hawkeye-e2e -- --test-threads=1
