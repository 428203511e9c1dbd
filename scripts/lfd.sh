#!/usr/bin/env bash
# The main job for a rig.
#   scripts/lfd.sh arm [--episodes N] [--seed S] [--out DIR]   record seeded demonstrations of the arm rig
#   scripts/lfd.sh ball_in_box [--name NAME] [--seed S]        calibrate, record the 40 demonstrations, learn, evaluate
#   scripts/lfd.sh pouring [--name NAME] [--seed S] [--reuse]  calibrate, record 3 executions of four 100 ml drinks,
#                                                              learn HMM + PHMM, reproduce through the graph -> results/pouring/
#   scripts/lfd.sh table_assembly [--name NAME] [--seed S] [--trials N]   calibrate, record 16 demonstrations, learn, reproduce, report
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
rig="${1:-}"
if [[ -z "$rig" ]]; then
  echo "usage: scripts/lfd.sh <rig> [options]   (rigs: arm, ball_in_box, pouring, table_assembly)" >&2
  exit 2
fi
shift
case "$rig" in
  arm)
    # The default --out first: argparse keeps the last one given, so the user's wins (and a
    # --out without its folder gets argparse's one-line error, not bash's "unbound variable").
    cd "$LFD_ROOT"
    exec "$LFD_PY" -m lfd_nodes.jobs.record --rig arm --out "data/arm/$(date +%Y%m%d-%H%M%S)" \
      --episodes 3 --duration 5 "$@"
    ;;
  ball_in_box)
    cd "$LFD_ROOT"
    exec "$LFD_PY" -m lfd_nodes.jobs.ball_in_box "$@"
    ;;
  pouring)
    cd "$LFD_ROOT"
    exec "$LFD_PY" -m lfd_nodes.jobs.pouring "$@"
    ;;
  table_assembly)
    cd "$LFD_ROOT"
    exec "$LFD_PY" -m lfd_nodes.jobs.table_assembly "$@"
    ;;
  *)
    echo "lfd.sh: unknown rig '$rig' (rigs: arm, ball_in_box, pouring, table_assembly)" >&2
    exit 2
    ;;
esac
