#!/usr/bin/env bash
# Provision, build and run the whole test suite. Extra arguments go to the test runner.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
"$ROOT/deploy/setup.sh"
# libtorch shares 2 cores with everything else in tests: one thread is much faster (docs/libtorch).
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
export RUST_BACKTRACE=1
echo "test: building the workspace" >&2
cargo build --workspace --bins --locked
if command -v cargo-nextest >/dev/null 2>&1; then
  # Multi-process tests share 2 cores; two at a time keeps them within their timeouts.
  cargo nextest run --workspace --locked --test-threads 2 --no-fail-fast "$@"
  cargo test --workspace --doc --locked
else
  cargo test --workspace --locked --no-fail-fast "$@" -- --test-threads 2
fi
