#!/usr/bin/env bash
# The paper's comparison on the built-in world: LS-Imagine against its --no-long-term ablation
# (DreamerV3 with the same affordance rewards), same env-step budget and seeds, then each policy
# on the same held-out world seeds, next to the random policy.
#
#   deploy/experiment.sh [--tasks "log wool"] [--seeds "0 1 2"] [--steps 30000] [--actors 2]
#                        [--preset cpu] [--episodes 50] [--policy greedy|sample] [--out runs/experiment-<time>]
#
# --policy: how the trained policies act in the evaluation (greedy = the paper's argmax).
# Run again with the same --out, it skips what is evaluated and continues a run left unfinished.
# Tables: <out>/eval/results.md (every run) and <out>/summary.md (mean ± sd over seeds); curves of
# all runs of a task side by side: <out>/<task>-success.png and <out>/<task>-jump-frequency.png.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
TASKS="log wool" SEEDS="0 1 2" STEPS=30000 ACTORS=2 PRESET=cpu EPISODES=50 POLICY=greedy OUT="runs/experiment-$(date +%Y%m%d-%H%M%S)"
while [ $# -gt 0 ]; do
  case "$1" in
    --tasks) TASKS="$2"; shift 2 ;;
    --seeds) SEEDS="$2"; shift 2 ;;
    --steps) STEPS="$2"; shift 2 ;;
    --actors) ACTORS="$2"; shift 2 ;;
    --preset) PRESET="$2"; shift 2 ;;
    --episodes) EPISODES="$2"; shift 2 ;;
    --policy) POLICY="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    -h|--help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "experiment.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
case "$POLICY" in greedy|sample) ;; *) echo "experiment.sh: --policy must be greedy or sample, not '$POLICY'" >&2; exit 2 ;; esac
BIN="${LSI_BIN_DIR:-$ROOT/target/release}"
mkdir -p "$OUT"
echo "experiment: tasks [$TASKS], seeds [$SEEDS], $STEPS env steps each, $ACTORS actors, preset $PRESET, $POLICY evaluation → $OUT" >&2
for task in $TASKS; do
  for seed in $SEEDS; do
    for variant in ls-imagine dreamerv3; do
      run="$OUT/$task-$variant-s$seed"
      flags=(); [ "$variant" = dreamerv3 ] && flags=(--no-long-term)
      if [ ! -f "$run/eval.done" ]; then
        echo "experiment: $task $variant seed $seed" >&2
        # --continue: a run that an earlier invocation left unfinished goes on to its budget.
        # LSI_LOCAL_SH: another script in local.sh's place (the tests' stand-in for a stopped run).
        "${LSI_LOCAL_SH:-deploy/local.sh}" --actors "$ACTORS" --task "$task" --preset "$PRESET" --steps "$STEPS" --run-dir "$run" --continue "${flags[@]}" \
          -- --set "run.seed=$seed" >>"$OUT/$task-$variant-s$seed.log" 2>&1
        # local.sh exits 0 when stopped by a signal too: a run stopped short of its budget must
        # not be evaluated and counted as done.
        if [ ! -f "$run/finished" ]; then
          echo "experiment: $run stopped before its $STEPS env steps (see $OUT/$task-$variant-s$seed.log); run the same command again to continue it" >&2
          exit 1
        fi
        deploy/eval.sh --run-dir "$run" --episodes "$EPISODES" --policy "$POLICY" --label "$variant-s$seed" --out "$OUT/eval/$task" >&2
        touch "$run/eval.done"
      fi
    done
  done
  deploy/eval.sh --run-dir "$OUT/$task-ls-imagine-s${SEEDS%% *}" --episodes "$EPISODES" --policy random --label random \
    --out "$OUT/eval/$task" >&2
  # The training curves of every run of the task in one figure each.
  RUNS=()
  for seed in $SEEDS; do for variant in ls-imagine dreamerv3; do RUNS+=(--run "$variant-s$seed=$OUT/$task-$variant-s$seed"); done; done
  "$BIN/learner" compare "${RUNS[@]}" --title "$task: success rate (EMA over training episodes)" --out "$OUT/$task-success.png"
  "$BIN/learner" compare "${RUNS[@]}" --metric episode/jump_frequency --title "$task: jump frequency" --out "$OUT/$task-jump-frequency.png"
done
python3 - "$OUT" <<'PY'
import csv, pathlib, statistics, sys
out = pathlib.Path(sys.argv[1])
rows = {}
for f in sorted(out.glob("eval/*/results.csv")):
    for r in csv.DictReader(f.open()):
        variant = r["run"].rsplit("-s", 1)[0] if r["run"] != "random" else "random"
        rows.setdefault((r["task"], variant), []).append(r)
lines = ["| task | agent | seeds | success % (mean ± sd) | mean steps |", "|---|---|---|---|---|"]
for (task, variant), rs in sorted(rows.items()):
    s = [100 * float(r["success_rate"]) for r in rs]
    st = [float(r["mean_steps"]) for r in rs]
    sd = statistics.stdev(s) if len(s) > 1 else 0.0
    lines.append(f"| {task} | {variant} | {len(rs)} | {statistics.mean(s):.1f} ± {sd:.1f} | {statistics.mean(st):.0f} |")
(out / "summary.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
PY
