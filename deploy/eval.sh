#!/usr/bin/env bash
# Evaluate a run's policy on held-out world seeds (success %, mean steps), with the run's own
# annotator serving maps when the run used one. Tables: <out>/results.md and results.csv.
#
#   deploy/eval.sh --run-dir DIR [--episodes 100] [--policy greedy|sample|random] [--label NAME]
#                  [--out DIR] [--workers 2] [-- extra --set k=v ...]
#
# --workers K: K evaluation processes share the episodes (the same episodes as one process) and
# the annotator batches their map requests; the table is the same, only sooner.
# LSI_BIN_DIR=DIR uses binaries already built there.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
RUN_DIR="" ARGS=() WORKERS=2 LABEL="" OUT=""
usage() { sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --run-dir) RUN_DIR="${2:?--run-dir needs a path}"; shift 2 ;;
    --episodes|--policy) ARGS+=("$1" "${2:?$1 needs a value}"); shift 2 ;;
    --label) LABEL="${2:?--label needs a value}"; shift 2 ;;
    --out) OUT="${2:?--out needs a value}"; shift 2 ;;
    --workers) WORKERS="${2:?--workers needs a value}"; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    --) shift; ARGS+=("$@"); break ;;
    *) echo "eval.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done
[ -n "$RUN_DIR" ] || { echo "eval.sh: --run-dir is required" >&2; usage >&2; exit 2; }
[ -f "$RUN_DIR/config.toml" ] || { echo "eval.sh: $RUN_DIR/config.toml not found: not a run dir" >&2; exit 2; }
case "$WORKERS" in ''|*[!0-9]*|0) echo "eval.sh: --workers must be a whole number ≥ 1, not '$WORKERS'" >&2; exit 2 ;; esac
LABEL="${LABEL:-$(basename "$RUN_DIR")}" OUT="${OUT:-$RUN_DIR/eval}"

"$ROOT/deploy/setup.sh"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
if [ -n "${LSI_BIN_DIR:-}" ]; then BIN="$LSI_BIN_DIR"; else cargo build --release --bins --locked -q; BIN="$ROOT/target/release"; fi

PREFIX="eval-$$"
# Each worker is one client of the annotator: its queues are sized for that many.
CFG=(--config "$RUN_DIR/config.toml" --run-dir "$RUN_DIR" --prefix "$PREFIX" --set "actor.count=$WORKERS")
ANN=""
if "$BIN/learner" "${CFG[@]}" check-config | grep -q '^use_annotator = true'; then
  "$BIN/annotator" "${CFG[@]}" serve >>"$RUN_DIR/logs/eval-annotator.log" 2>&1 &
  ANN=$!
fi
WPIDS=()
cleanup() {
  for p in "${WPIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  [ -n "$ANN" ] && kill -TERM "$ANN" 2>/dev/null && wait "$ANN" 2>/dev/null || true
}
trap cleanup EXIT
EVAL=(eval --run-dir "$RUN_DIR" --prefix "$PREFIX" --label "$LABEL" --out "$OUT" --set "actor.count=$WORKERS" "${ARGS[@]}")
if [ "$WORKERS" = 1 ]; then
  "$BIN/actor" "${EVAL[@]}"
  exit
fi
for ((i = 0; i < WORKERS; i++)); do
  "$BIN/actor" "${EVAL[@]}" --shard "$i" --shards "$WORKERS" &
  WPIDS+=($!)
done
FAILED=0
for p in "${WPIDS[@]}"; do wait "$p" || FAILED=1; done
WPIDS=()
[ "$FAILED" = 0 ] || { echo "eval.sh: an evaluation worker failed; no table written" >&2; exit 1; }
"$BIN/actor" eval-merge --out "$OUT" --label "$LABEL" --shards "$WORKERS"
