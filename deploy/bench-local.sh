#!/usr/bin/env bash
# Whole-system benchmarks through deploy/local.sh, with the annotator in the loop.
#
#   deploy/bench-local.sh [--train] [--preset cpu] [--task log] [--steps-per-actor 500] [--actors "1 4"]
#
# Default (actor benchmark): the learner trains once and then only receives, so the figures are
# the actors': env steps/s per actor and where a step's time goes (world step + render,
# annotator round trips for M_t and M′, the policy's forward pass, sending tuples).
# --train (end-to-end): the preset's train ratio (16), so actors wait for the learner as in a real
# run; env steps/s and updates/s over the whole run's wall time, start-up included.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PRESET=cpu TASK=log PER=500 COUNTS="1 4" TRAIN=0
while [ $# -gt 0 ]; do
  case "$1" in
    --train) TRAIN=1; shift ;;
    --preset) PRESET="$2"; shift 2 ;;
    --task) TASK="$2"; shift 2 ;;
    --steps-per-actor) PER="$2"; shift 2 ;;
    --actors) COUNTS="$2"; shift 2 ;;
    *) echo "bench-local.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
MODE=$([ "$TRAIN" = 1 ] && echo e2e || echo actors)
OUT="runs/bench-$MODE-$PRESET-$TASK"
rm -rf "$OUT"; mkdir -p "$OUT"
SETS=(--set learner.prefill_steps=64)
[ "$TRAIN" = 0 ] && SETS+=(--set learner.max_updates=1 --set learner.pretrain_updates=1)
for n in $COUNTS; do
  t0=$(date +%s%N)
  deploy/local.sh --actors "$n" --preset "$PRESET" --task "$TASK" --steps $((n * PER)) --run-dir "$OUT/actors-$n" -- "${SETS[@]}" \
    >"$OUT/actors-$n.log" 2>&1
  echo $(( $(date +%s%N) - t0 )) >"$OUT/actors-$n.wall"
done
python3 - "$OUT" "$TRAIN" $COUNTS <<'PY'
import json, pathlib, statistics, sys
out, train, counts = pathlib.Path(sys.argv[1]), sys.argv[2] == "1", sys.argv[3:]
if train:
    print("| actors | env steps | updates | wall s | env steps/s | updates/s |")
    print("|---|---|---|---|---|---|")
else:
    print("| actors | env steps/s per actor (median) | all actors | world ms/step | annotator ms/step | policy ms/step | send ms/step | long-term tuples % |")
    print("|---|---|---|---|---|---|---|---|")
for n in counts:
    run = out / f"actors-{n}"
    stats = [json.loads(p.read_text()) for p in sorted((run / "stats").glob("actor-*.json"))]
    steps = sum(s["env_steps"] for s in stats)
    if train:
        ls = json.loads((run / "stats" / "learner.json").read_text())
        wall = int((out / f"actors-{n}.wall").read_text()) / 1e9
        print(f"| {n} | {ls['env_steps']} | {ls['updates']} | {wall:.0f} | {ls['env_steps'] / wall:.1f} | {ls['updates'] / wall:.2f} |")
        continue
    ms = lambda k: 1000 * sum(s[k] for s in stats) / max(steps, 1)
    sps = [s["steps_per_sec"] for s in stats]
    longs = 100 * sum(s["long_tuples"] for s in stats) / max(steps, 1)
    print(f"| {n} | {statistics.median(sps):.1f} | {sum(sps):.1f} | {ms('secs_world'):.2f} | {ms('secs_annotator'):.2f} | {ms('secs_policy'):.2f} | {ms('secs_send'):.3f} | {longs:.1f} |")
PY
