#!/usr/bin/env bash
# The main job on one machine: annotator + learner + N actors on the built-in world, under a small
# supervisor that restarts a crashed actor, stops everything on Ctrl-C (or when the learner or the
# annotator fails for good) and prints a status line.
#
#   deploy/local.sh --actors N [--task log|water|sand|wool|iron] [--preset paper|cpu|tiny]
#                   [--steps TOTAL_ENV_STEPS] [--run-dir DIR] [--debug] [-- extra --set k=v ...]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

ACTORS=1 TASK=log PRESET=cpu STEPS=0 RUN_DIR="" PROFILE=release EXTRA=()
usage() { sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --actors) ACTORS="${2:?--actors needs a number}"; shift 2 ;;
    --task) TASK="${2:?--task needs a name}"; shift 2 ;;
    --preset) PRESET="${2:?--preset needs a name}"; shift 2 ;;
    --steps) STEPS="${2:?--steps needs a number}"; shift 2 ;;
    --run-dir) RUN_DIR="${2:?--run-dir needs a path}"; shift 2 ;;
    --debug) PROFILE=debug; shift ;;
    -h|--help) usage; exit 0 ;;
    --) shift; EXTRA=("$@"); break ;;
    *) echo "local.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done
[[ "$ACTORS" =~ ^[0-9]+$ && "$ACTORS" -ge 1 ]] || { echo "local.sh: --actors must be a whole number ≥ 1, not '$ACTORS'" >&2; exit 2; }
[[ "$STEPS" =~ ^[0-9]+$ ]] || { echo "local.sh: --steps must be a whole number, not '$STEPS'" >&2; exit 2; }
RUN_DIR="${RUN_DIR:-runs/$TASK-$(date +%Y%m%d-%H%M%S)}"

"$ROOT/deploy/setup.sh"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
if [ "$PROFILE" = release ]; then
  echo "local: building (release)…" >&2
  cargo build --release --bins --locked -q
  BIN="$ROOT/target/release"
else
  cargo build --bins --locked -q
  BIN="$ROOT/target/debug"
fi

mkdir -p "$RUN_DIR/logs"
PREFIX="local-$$"
ARGS=(--preset "$PRESET" --run-dir "$RUN_DIR" --prefix "$PREFIX" --set "actor.count=$ACTORS" --set "world.task=\"$TASK\"")
for e in "${EXTRA[@]}"; do ARGS+=("$e"); done
# Validate the config once, up front, so a typo is one clear line instead of N crashed actors.
"$BIN/learner" "${ARGS[@]}" check-config >/dev/null

declare -A PID RESTARTS
STOPPING=0
per_actor_steps=0
[ "$STEPS" -gt 0 ] && per_actor_steps=$(( (STEPS + ACTORS - 1) / ACTORS ))

start() { # start NAME BINARY ARGS...
  local name=$1 bin=$2; shift 2
  "$BIN/$bin" "$@" "${ARGS[@]}" >>"$RUN_DIR/logs/$name.log" 2>&1 &
  PID[$name]=$!
}
stop_all() {
  STOPPING=1
  for n in "${!PID[@]}"; do [[ $n == actor-* ]] && kill -TERM "${PID[$n]}" 2>/dev/null || true; done
  for n in "${!PID[@]}"; do [[ $n == actor-* ]] && wait "${PID[$n]}" 2>/dev/null || true; done
  for n in annotator learner; do [ -n "${PID[$n]:-}" ] && kill -TERM "${PID[$n]}" 2>/dev/null || true; done
  for n in annotator learner; do [ -n "${PID[$n]:-}" ] && wait "${PID[$n]}" 2>/dev/null || true; done
}
trap 'echo; echo "local: stopping…" >&2; stop_all; "$BIN/learner" status --run-dir "$RUN_DIR" >&2 || true; echo "local: stopped; run dir $RUN_DIR" >&2; exit 0' INT TERM

echo "local: run dir $RUN_DIR, $ACTORS actor(s), task $TASK, preset $PRESET" >&2
start annotator annotator
start learner learner
# Mirror the learner's progress lines to the terminal.
tail -n +1 -F "$RUN_DIR/logs/learner.log" 2>/dev/null | sed -u 's/^/[learner] /' &
TAIL=$!
trap 'kill $TAIL 2>/dev/null || true' EXIT
for ((k = 0; k < ACTORS; k++)); do
  RESTARTS[actor-$k]=0
  start "actor-$k" actor --id "$k" --max-steps "$per_actor_steps"
done

last_status=0
while true; do
  sleep 1
  for n in learner annotator; do
    if ! kill -0 "${PID[$n]}" 2>/dev/null; then
      wait "${PID[$n]}" && rc=0 || rc=$?
      echo "local: the $n exited (status $rc); stopping the run — see $RUN_DIR/logs/$n.log" >&2
      tail -n 5 "$RUN_DIR/logs/$n.log" >&2 || true
      stop_all; exit 1
    fi
  done
  running=0
  for ((k = 0; k < ACTORS; k++)); do
    n="actor-$k"
    if kill -0 "${PID[$n]}" 2>/dev/null; then running=$((running + 1)); continue; fi
    [ "${PID[$n]}" = done ] && continue
    wait "${PID[$n]}" && rc=0 || rc=$?
    if [ "$rc" -eq 0 ]; then PID[$n]=done; continue; fi
    RESTARTS[$n]=$(( ${RESTARTS[$n]} + 1 ))
    echo "local: $n died (status $rc); restart #${RESTARTS[$n]}" >&2
    start "$n" actor --id "$k" --max-steps "$per_actor_steps"
    running=$((running + 1))
  done
  if [ "$running" -eq 0 ]; then
    echo "local: all actors finished their $per_actor_steps steps" >&2
    stop_all
    "$BIN/learner" status --run-dir "$RUN_DIR" >&2 || true
    exit 0
  fi
  now=$(date +%s)
  if [ $((now - last_status)) -ge 5 ]; then
    r=0; for ((k = 0; k < ACTORS; k++)); do r=$((r + ${RESTARTS[actor-$k]})); done
    echo "local: $("$BIN/learner" status --run-dir "$RUN_DIR" 2>/dev/null || echo 'starting…') restarts=$r" >&2
    last_status=$now
  fi
done
