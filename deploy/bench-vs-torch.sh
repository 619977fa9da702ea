#!/usr/bin/env bash
# Interleaved rounds of the learner's pure-DreamerV3 update (nets `dreamer` case) against the
# PyTorch reference at the same sizes (deploy/bench-torch.sh), so both see the same machine state.
# Per round: nets with glibc's malloc defaults, nets as the learner runs it (nets::alloc), PyTorch.
#
#   deploy/bench-vs-torch.sh [--rounds N] [--threads T]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ROUNDS=5 THREADS=1
while [ $# -gt 0 ]; do
  case "$1" in
    --rounds) ROUNDS="${2:?--rounds needs a number}"; shift 2 ;;
    --threads) THREADS="${2:?--threads needs a number}"; shift 2 ;;
    *) echo "bench-vs-torch: unknown argument $1 (known: --rounds N, --threads T)" >&2; exit 2 ;;
  esac
done
cd "$ROOT"
"$ROOT/deploy/setup.sh" >/dev/null
export OMP_NUM_THREADS="$THREADS" NETS_BENCH_THREADS="$THREADS" NETS_BENCH_ITERS=5
cargo bench -q -p nets --bench update --no-run >/dev/null 2>&1 || cargo bench -p nets --bench update --no-run
wall() { awk -F'|' '/^\| (dreamer|cpu) /{w=$6} END{gsub(/ /,"",w); print w}'; }
echo "| round | load | nets, glibc defaults (s) | nets (s) | PyTorch (s) | ratio, defaults | ratio |"
echo "|---|---|---|---|---|---|---|"
for r in $(seq 1 "$ROUNDS"); do
  load=$(cut -d' ' -f1 /proc/loadavg)
  plain=$(NETS_BENCH_PLAIN_MALLOC=1 cargo bench -q -p nets --bench update -- dreamer 2>/dev/null | wall)
  tuned=$(cargo bench -q -p nets --bench update -- dreamer 2>/dev/null | wall)
  torch=$("$ROOT/deploy/bench-torch.sh" --preset cpu --iters 5 --threads "$THREADS" 2>/dev/null | wall)
  awk -v r="$r" -v l="$load" -v p="$plain" -v n="$tuned" -v t="$torch" \
    'BEGIN{printf "| %s | %s | %.3f | %.3f | %.3f | %.2f× | %.2f× |\n", r, l, p, n, t, t/p, t/n}'
done
