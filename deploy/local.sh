#!/usr/bin/env bash
# The main job on one machine: the annotator's pipeline for the task the first time (collect →
# annotate → train the U-Net, cached per task and preset), then annotator + learner + N actors on
# the built-in world under a small supervisor that restarts a crashed actor or annotator, stops
# everything on Ctrl-C/SIGTERM (or when the learner fails) and prints a status line.
#
#   deploy/local.sh --actors N [--task water|log|sand|wool|iron] [--preset cpu|paper|tiny]
#                   [--steps TOTAL_ENV_STEPS] [--run-dir DIR] [--resume | --continue] [--no-long-term]
#                   [--no-intrinsic] [--no-annotator] [--debug] [-- extra --set k=v ...]
#
# --continue: --resume if DIR already holds a run, else start one there (for scripts).
# LSI_BIN_DIR=DIR uses binaries already built there (tests); LSI_ANNOTATOR_CACHE=DIR moves the
# U-Net cache (default runs/.annotator).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

ACTORS=1 TASK=water PRESET=cpu STEPS="" RUN_DIR="" PROFILE=release RESUME=0 CONTINUE=0 ANNOTATOR=1 EXTRA=() ABLATE=()
TASK_GIVEN=0 PRESET_GIVEN=0
usage() { sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; }
while [ $# -gt 0 ]; do
  case "$1" in
    --actors) ACTORS="${2:?--actors needs a number}"; shift 2 ;;
    --task) TASK="${2:?--task needs a name}"; TASK_GIVEN=1; shift 2 ;;
    --preset) PRESET="${2:?--preset needs a name}"; PRESET_GIVEN=1; shift 2 ;;
    --steps) STEPS="${2:?--steps needs a number}"; shift 2 ;;
    --run-dir) RUN_DIR="${2:?--run-dir needs a path}"; shift 2 ;;
    --resume) RESUME=1; shift ;;
    --continue) CONTINUE=1; shift ;;
    --no-long-term) ABLATE+=(--set model.no_long_term=true); shift ;;
    --no-intrinsic) ABLATE+=(--set behaviour.no_intrinsic=true); shift ;;
    --no-annotator) ANNOTATOR=0; shift ;;
    --debug) PROFILE=debug; shift ;;
    -h|--help) usage; exit 0 ;;
    --) shift; EXTRA=("$@"); break ;;
    *) echo "local.sh: unknown argument '$1'" >&2; usage >&2; exit 2 ;;
  esac
done
[[ "$ACTORS" =~ ^[0-9]+$ && "$ACTORS" -ge 1 ]] || { echo "local.sh: --actors must be a whole number ≥ 1, not '$ACTORS'" >&2; exit 2; }
[[ -z "$STEPS" || "$STEPS" =~ ^[0-9]+$ ]] || { echo "local.sh: --steps must be a whole number, not '$STEPS'" >&2; exit 2; }
if [ -z "$RUN_DIR" ]; then
  [ "$RESUME$CONTINUE" != 00 ] && { echo "local.sh: --resume and --continue need the --run-dir of the run to continue" >&2; exit 2; }
  RUN_DIR="runs/$TASK-$(date +%Y%m%d-%H%M%S)"
fi
# What a run leaves in its dir once it has trained or written an episode.
holds_run() { [ -f "$RUN_DIR/checkpoint/state.json" ] || compgen -G "$RUN_DIR/episodes/*.mcap" >/dev/null; }
if [ "$CONTINUE" = 1 ] && holds_run; then
  RESUME=1
  echo "local: --continue: continuing the run in $RUN_DIR" >&2
fi
if [ "$RESUME" = 1 ] && [ ! -d "$RUN_DIR/checkpoint" ] && [ ! -d "$RUN_DIR/episodes" ]; then
  echo "local.sh: --resume: $RUN_DIR holds no checkpoint or episodes to continue from" >&2; exit 2
fi
# A new run in the dir of an earlier one would write its episodes beside the earlier run's and
# replace its checkpoint.
if [ "$RESUME" = 0 ] && holds_run; then
  echo "local.sh: $RUN_DIR already holds a run (a checkpoint or episodes); pass --resume to continue it, or choose another --run-dir" >&2; exit 2
fi
# A resumed run continues with the settings it was started with (its config.toml, where every
# --set of the first launch is written), not with today's preset: only what is passed again
# (-- --set ...) changes. Its task and preset are its own; naming others is refused.
# toml_value SECTION KEY < TOML: the first value of KEY in SECTION ("" = the top level), quotes
# removed. It reads all its input, so a writer piping into it never meets a closed pipe.
toml_value() { awk -v want="$1" -v key="$2" '/^\[/ { sec = substr($0, 2, length($0) - 2); next }
  !done && sec == want && $1 == key && $2 == "=" { gsub(/"/, "", $3); print $3; done = 1 }'; }
SAVED=""
if [ "$RESUME" = 1 ] && [ -f "$RUN_DIR/config.toml" ]; then
  SAVED="$RUN_DIR/config.toml"
  saved() { toml_value "$1" "$2" <"$SAVED"; }
  same() { # same NAME SAVED_VALUE GIVEN_VALUE WAS_GIVEN
    if [ "$4" = 1 ] && [ "$2" != "$3" ]; then
      echo "local.sh: --resume: $RUN_DIR was run with $1 $2, not $3; drop --$1 or start a new run" >&2; exit 2
    fi
  }
  same task "$(saved world task)" "$TASK" "$TASK_GIVEN"
  same preset "$(saved "" preset)" "$PRESET" "$PRESET_GIVEN"
  TASK=$(saved world task) PRESET=$(saved "" preset)
fi

"$ROOT/deploy/setup.sh"
# Actors and annotator run one libtorch thread; the learner sets its own (learner.torch_threads),
# and with other processes on the same cores its idle OpenMP threads must sleep, not spin.
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}
if [ -n "${LSI_BIN_DIR:-}" ]; then
  BIN="$LSI_BIN_DIR"
elif [ "$PROFILE" = release ]; then
  echo "local: building (release)…" >&2
  cargo build --release --bins --locked -q
  BIN="$ROOT/target/release"
else
  cargo build --bins --locked -q
  BIN="$ROOT/target/debug"
fi

mkdir -p "$RUN_DIR/logs" "$RUN_DIR/pids"
PREFIX="local-$$"
if [ -n "$SAVED" ]; then
  ARGS=(--config "$SAVED" --run-dir "$RUN_DIR" --prefix "$PREFIX" --set "actor.count=$ACTORS")
else
  ARGS=(--preset "$PRESET" --run-dir "$RUN_DIR" --prefix "$PREFIX" --set "actor.count=$ACTORS" --set "world.task=\"$TASK\"")
fi
[ "$ANNOTATOR" = 0 ] && ARGS+=(--set actor.use_annotator=false)
# --steps is the run's budget (run.max_env_steps; each actor stops at its share of it). Without
# it a new run takes the preset's and a resumed run its own (0 = until stopped).
[ -n "$STEPS" ] && ARGS+=(--set "run.max_env_steps=$STEPS")
for e in "${ABLATE[@]}" "${EXTRA[@]}"; do ARGS+=("$e"); done
# Validate the config once, up front, so a typo is one clear line instead of N crashed actors.
BUDGET=$("$BIN/learner" "${ARGS[@]}" check-config | toml_value run max_env_steps)

# The annotator's data and U-Net live in a cache shared by runs with the same settings: its name
# holds a hash of everything that shapes the frames, labels and U-Net (Config::annotator_fingerprint),
# so `--set annotator.epochs=5` or a changed default trains a new U-Net instead of reusing one made
# otherwise.
if [ "$ANNOTATOR" = 1 ]; then
  CACHE="${LSI_ANNOTATOR_CACHE:-$ROOT/runs/.annotator}/$PRESET-$TASK-$("$BIN/learner" "${ARGS[@]}" annotator-fingerprint)"
  mkdir -p "$CACHE"
  if [ -e "$RUN_DIR/annotator" ] && [ ! -L "$RUN_DIR/annotator" ]; then
    echo "local: $RUN_DIR/annotator is the run's own annotator data; using it" >&2
  elif [ "$RESUME" = 1 ] && [ -f "$RUN_DIR/annotator/.ready" ]; then
    # A resumed run keeps the U-Net it was trained with, whatever the defaults are now.
    echo "local: --resume: keeping the run's annotator $(readlink "$RUN_DIR/annotator")" >&2
  else
    ln -sfn "$(cd "$CACHE" && pwd)" "$RUN_DIR/annotator"
  fi
  if [ ! -f "$RUN_DIR/annotator/.ready" ]; then
    echo "local: first run of task $TASK with preset $PRESET: collect → annotate → train the U-Net (cached in $CACHE)…" >&2
    "$BIN/annotator" "${ARGS[@]}" all --tasks "$TASK" 2>&1 | tee -a "$RUN_DIR/logs/annotator-pipeline.log" >&2
    [ "${PIPESTATUS[0]}" -eq 0 ] || { echo "local: the annotator pipeline failed; see $RUN_DIR/logs/annotator-pipeline.log" >&2; exit 1; }
    touch "$RUN_DIR/annotator/.ready"
  fi
fi

declare -A PID RESTARTS

start() { # start NAME BINARY ARGS...
  local name=$1 bin=$2; shift 2
  # A session of its own: a Ctrl-C (or a signal to this script's process group) reaches only this
  # script, whose trap stops the processes in order. Reached directly as well, a process would
  # take the trap's SIGTERM as a second signal and exit at once, without its last checkpoint.
  setsid "$BIN/$bin" "$@" "${ARGS[@]}" >>"$RUN_DIR/logs/$name.log" 2>&1 &
  PID[$name]=$!
  echo "${PID[$name]}" >"$RUN_DIR/pids/$name.pid"
}
stop_all() {
  local n
  for n in "${!PID[@]}"; do [[ $n == actor-* && ${PID[$n]} != done ]] && kill -TERM "${PID[$n]}" 2>/dev/null || true; done
  for n in "${!PID[@]}"; do [[ $n == actor-* && ${PID[$n]} != done ]] && wait "${PID[$n]}" 2>/dev/null || true; done
  for n in annotator learner; do [ -n "${PID[$n]:-}" ] && kill -TERM "${PID[$n]}" 2>/dev/null || true; done
  for n in annotator learner; do [ -n "${PID[$n]:-}" ] && wait "${PID[$n]}" 2>/dev/null || true; done
  rm -rf "$RUN_DIR/pids"
}
status_line() {
  local r=0 n
  for n in "${!RESTARTS[@]}"; do r=$((r + ${RESTARTS[$n]})); done
  echo "local: $("$BIN/learner" status --run-dir "$RUN_DIR" 2>/dev/null || echo 'starting…') restarts=$r"
}
on_stop() {
  # `|| true`: after a hang-up the terminal is gone, and a failed echo must not end the stop early.
  echo >&2 || true; echo "local: stopping…" >&2 || true
  stop_all
  status_line >&2 || true
  echo "local: stopped; run dir $RUN_DIR" >&2 || true
  exit 0
}
# HUP too: the processes have sessions of their own (see `start`), so a closed terminal reaches
# only this script, which must then stop them.
trap on_stop INT TERM HUP

echo "local: run dir $RUN_DIR, $ACTORS actor(s), task $TASK, preset $PRESET, budget $([ "${BUDGET:-0}" -gt 0 ] && echo "$BUDGET env steps" || echo "none (until stopped)")" >&2
RESTARTS[annotator]=0
# `finished` marks a run that went to its budget (experiment.sh evaluates only those); a resumed
# run has not, until it gets there again.
rm -f "$RUN_DIR/finished"
[ "$ANNOTATOR" = 1 ] && start annotator annotator
LEARNER_ARGS=()
[ "$RESUME" = 1 ] && LEARNER_ARGS=(--resume)
start learner learner "${LEARNER_ARGS[@]}"
# Mirror the learner's progress lines to the terminal.
tail -n +1 -F "$RUN_DIR/logs/learner.log" 2>/dev/null | sed -u 's/^/[learner] /' &
TAIL=$!
trap 'kill $TAIL 2>/dev/null || true' EXIT
for ((k = 0; k < ACTORS; k++)); do
  RESTARTS[actor-$k]=0
  start "actor-$k" actor --id "$k"
done

# A process that exited: 0 = done; otherwise restart it (actor, annotator) or stop (learner).
reap() { # reap NAME → sets rc
  wait "${PID[$1]}" && rc=0 || rc=$?
}
last_status=0
while true; do
  sleep 1
  if ! kill -0 "${PID[learner]}" 2>/dev/null; then
    reap learner
    echo "local: the learner exited (status $rc); stopping the run — see $RUN_DIR/logs/learner.log" >&2
    tail -n 5 "$RUN_DIR/logs/learner.log" >&2 || true
    stop_all; exit 1
  fi
  if [ "$ANNOTATOR" = 1 ] && ! kill -0 "${PID[annotator]}" 2>/dev/null; then
    reap annotator
    RESTARTS[annotator]=$(( ${RESTARTS[annotator]} + 1 ))
    echo "local: the annotator died (status $rc); actors wait for it; restart #${RESTARTS[annotator]}" >&2
    tail -n 3 "$RUN_DIR/logs/annotator.log" >&2 || true
    start annotator annotator
  fi
  running=0
  for ((k = 0; k < ACTORS; k++)); do
    n="actor-$k"
    [ "${PID[$n]}" = done ] && continue
    if kill -0 "${PID[$n]}" 2>/dev/null; then running=$((running + 1)); continue; fi
    reap "$n"
    if [ "$rc" -eq 0 ]; then PID[$n]=done; continue; fi
    RESTARTS[$n]=$(( ${RESTARTS[$n]} + 1 ))
    echo "local: $n died (status $rc); restart #${RESTARTS[$n]}" >&2
    start "$n" actor --id "$k"
    running=$((running + 1))
  done
  if [ "$running" -eq 0 ]; then
    echo "local: all actors finished their shares of the run's $BUDGET env steps" >&2
    stop_all
    status_line >&2
    touch "$RUN_DIR/finished"
    exit 0
  fi
  now=$(date +%s)
  if [ $((now - last_status)) -ge 5 ]; then
    status_line >&2
    last_status=$now
  fi
done
