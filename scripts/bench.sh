#!/usr/bin/env bash
# Run the benchmarks listed below (bench_teacher_ball_in_box.py, diag_*, proto_* and offline_* are run
# on their own) and print one table (figure, target, value,
# pass/fail) with the machine it ran on. Long: the realtime graph alone runs
# 60 s of sim time. Run it on an otherwise idle machine.
#   scripts/bench.sh [--quick]     --quick: 10 s realtime, 5 s lockstep
set -uo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$LFD_ROOT"
graph_args=()
# Anything but --quick used to be ignored, and the full hour of benchmarks ran.
if [[ $# -gt 1 || ( $# -eq 1 && "$1" != "--quick" ) ]]; then
  echo "bench.sh: unknown option(s) '$*' (it takes only --quick)" >&2
  exit 2
fi
[[ "${1:-}" == "--quick" ]] && graph_args=(--seconds 10 --lockstep-seconds 5)
out="$(mktemp -d)"
# Some benches need the ball-in-box tool calibration (made once, ~30 s).
[[ -f data/calibration/ball_in_box.json ]] || "$LFD_PY" -m lfd_nodes.jobs.calibrate --rig ball_in_box >&2
status=0
for b in bench/bench_graph.py bench/bench_sim_table_assembly.py bench/bench_graph_trial.py bench/bench_graph_publish.py bench/bench_bag.py bench/bench_filter.py bench/bench_compensation.py bench/bench_filter_bags.py bench/bench_tick_costs.py bench/bench_sim_pouring.py bench/bench_hmm.py bench/bench_gmra.py; do
  [[ -f "$b" ]] || continue
  echo "== $b" >&2
  args=()
  [[ "$b" == bench/bench_graph.py ]] && args=("${graph_args[@]}")
  if ! "$LFD_PY" "$b" "${args[@]}" > "$out/$(basename "$b").txt" 2> "$out/$(basename "$b").err"; then
    status=1
  fi
  grep -E '^(machine|cpu):' "$out/$(basename "$b").txt" >&2 || true
done
echo
echo "machine: $("$LFD_PY" -c 'import sys; sys.path.insert(0, "bench"); from common import machine; print(machine())')"
echo "date: $(date -u +%Y-%m-%dT%H:%MZ), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
echo
echo "| figure | target | value | result |"
echo "|---|---|---|---|"
cat "$out"/*.txt | grep -E '^[^|]+ \| [^|]+ \| [^|]+ \| ([Pp][Aa][Ss][Ss]|[Ff][Aa][Ii][Ll]|n/a)' | sed 's/^/| /; s/$/ |/'
exit $status
