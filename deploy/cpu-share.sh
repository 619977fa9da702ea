#!/usr/bin/env bash
# Where a running run's CPU goes: each process's CPU seconds over a window (from /proc), per env
# step and per update, read against the learner's own counters.
#
#   deploy/cpu-share.sh --run-dir DIR [--seconds 120]
#
# Run it beside `deploy/local.sh ... --run-dir DIR` once the learner trains (after the prefill).
set -euo pipefail
RUN_DIR="" SECONDS_WIN=120
while [ $# -gt 0 ]; do
  case "$1" in
    --run-dir) RUN_DIR="${2:?--run-dir needs a path}"; shift 2 ;;
    --seconds) SECONDS_WIN="${2:?--seconds needs a value}"; shift 2 ;;
    -h|--help) sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "cpu-share.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
[ -n "$RUN_DIR" ] || { echo "cpu-share.sh: --run-dir is required" >&2; exit 2; }
case "$SECONDS_WIN" in ''|*[!0-9]*|0) echo "cpu-share.sh: --seconds must be a whole number ≥ 1, not '$SECONDS_WIN'" >&2; exit 2 ;; esac
LOG="$RUN_DIR/logs/learner.log"
[ -f "$LOG" ] || { echo "cpu-share.sh: $LOG not found: is a run going in $RUN_DIR?" >&2; exit 2; }

# "<pid> <name> <cpu ticks>" for every process started with this run dir.
snapshot() {
  local pid name
  for pid in $(pgrep -f -- "--run-dir $RUN_DIR( |$)" || true); do
    [ "$pid" = $$ ] && continue
    name=$(tr '\0' ' ' 2>/dev/null <"/proc/$pid/cmdline" | awk '{c = ($1 ~ /(^|\/)bash$/) ? $2 : $1; n = split(c, p, "/"); print p[n]}') || continue
    [ -n "$name" ] || continue
    awk -v pid="$pid" -v name="$name" '{print pid, name, $14 + $15}' "/proc/$pid/stat" 2>/dev/null || true
  done
}
# "<updates> <env_steps>" from the learner's last `trained` line (it logs one every few updates,
# so the counts are those of the window's first and last such line).
counters() {
  grep -a ' trained ' "$LOG" | tail -1 | sed -n 's/.*updates=\([0-9]*\) env_steps=\([0-9]*\).*/\1 \2/p'
}
read -r U0 E0 < <(counters) || { echo "cpu-share.sh: the learner has not trained yet in $RUN_DIR" >&2; exit 2; }
A=$(snapshot) T0=$(date +%s.%N)
sleep "$SECONDS_WIN"
B=$(snapshot) T1=$(date +%s.%N)
read -r U1 E1 < <(counters)
join <(sort <<<"$A") <(sort <<<"$B") | python3 -c '
import sys
tick, t0, t1, du, de = (float(a) for a in sys.argv[1:6])
secs = t1 - t0
cpu = {}
for line in sys.stdin:
    pid, name, t0, _, t1 = line.split()
    cpu[name] = cpu.get(name, 0.0) + (float(t1) - float(t0)) / tick
print(f"window {secs:.0f} s: {du:.0f} updates ({du / secs:.2f}/s), {de:.0f} env steps ({de / secs:.1f}/s)")
print("| process | CPU s | cores | ms per env step | s per update |")
print("|---|---|---|---|---|")
for name, c in sorted(cpu.items()):
    per_step = f"{1000 * c / de:.1f}" if de else "-"
    per_update = f"{c / du:.2f}" if du else "-"
    print(f"| {name} | {c:.1f} | {c / secs:.2f} | {per_step} | {per_update} |")
print(f"| all | {sum(cpu.values()):.1f} | {sum(cpu.values()) / secs:.2f} | | |")
' "$(getconf CLK_TCK)" "$T0" "$T1" "$((U1 - U0))" "$((E1 - E0))"
