#!/usr/bin/env bash
# Evaluate a run's policy on held-out world seeds (success %, mean steps), with the run's own
# annotator serving maps when the run used one. Tables: <out>/results.md and results.csv.
#
#   deploy/eval.sh --run-dir DIR [--episodes 100] [--policy greedy|sample|random] [--label NAME]
#                  [--out DIR] [-- extra --set k=v ...]
#
# LSI_BIN_DIR=DIR uses binaries already built there.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
RUN_DIR="" ARGS=()
usage() { sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --run-dir) RUN_DIR="${2:?--run-dir needs a path}"; shift 2 ;;
    --episodes|--policy|--label|--out) ARGS+=("$1" "${2:?$1 needs a value}"); shift 2 ;;
    -h|--help) usage; exit 0 ;;
    --) shift; ARGS+=("$@"); break ;;
    *) echo "eval.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done
[ -n "$RUN_DIR" ] || { echo "eval.sh: --run-dir is required" >&2; usage >&2; exit 2; }
[ -f "$RUN_DIR/config.toml" ] || { echo "eval.sh: $RUN_DIR/config.toml not found: not a run dir" >&2; exit 2; }

"$ROOT/deploy/setup.sh"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
if [ -n "${LSI_BIN_DIR:-}" ]; then BIN="$LSI_BIN_DIR"; else cargo build --release --bins --locked -q; BIN="$ROOT/target/release"; fi

PREFIX="eval-$$"
CFG=(--config "$RUN_DIR/config.toml" --run-dir "$RUN_DIR" --prefix "$PREFIX")
ANN=""
if "$BIN/learner" "${CFG[@]}" check-config | grep -q '^use_annotator = true'; then
  "$BIN/annotator" "${CFG[@]}" serve >>"$RUN_DIR/logs/eval-annotator.log" 2>&1 &
  ANN=$!
fi
trap '[ -n "$ANN" ] && kill -TERM "$ANN" 2>/dev/null && wait "$ANN" 2>/dev/null || true' EXIT
"$BIN/actor" eval --run-dir "$RUN_DIR" --prefix "$PREFIX" "${ARGS[@]}"
