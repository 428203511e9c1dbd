#!/usr/bin/env bash
# Learn models from a dataset folder of demonstration bags; each rig has its learner.
#   scripts/learn.sh ball_in_box <dataset> [--out models/ball_in_box/<name>.npz] [--rate HZ] [--states 2:10]
#                    [--states-cap 20] [--selection mifs_u|threshold] [--k 3] [--phi 0.4] [--seed 0]
#                    [--no-sensitivity]                          (also the arm rig; lfd_nodes.jobs.learn)
#   scripts/learn.sh pouring <dataset> [--out-dir models/pouring/<name>] [--rate 5] [--states 2:10]
#                    [--states-cap 20] [--k 3] [--seed 0] [--hmm-sequences drinks|executions]
#                                                                (hmm.npz + phmm.npz; lfd_nodes.jobs.learn_pouring)
#   scripts/learn.sh table_assembly <dataset> [--out models/table_assembly/<name>] [--rate HZ]
#                    [--components 5] [--phi 0.4] [--seed 0]     (one .npz per variant; lfd_nodes.jobs.learn_table)
# Each prints its progress (one line per fitted number of states or model), the selected inputs and
# where the models went. Paths are relative to the current folder; by default the models go to
# models/<rig>/ in the checkout.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
if [[ $# -lt 2 && "${1:-}" != "-h" && "${1:-}" != "--help" ]]; then
  echo "usage: scripts/learn.sh <rig> <dataset folder> [options]   (--help for the options)" >&2
  exit 2
fi
case "$1" in
  pouring) shift; exec "$LFD_PY" -m lfd_nodes.jobs.learn_pouring "$@" ;;
  table_assembly)
    shift
    # learn_table takes the dataset as --dataset; `learn.sh table_assembly --help` goes straight through.
    if [[ "$1" == "-h" || "$1" == "--help" ]]; then exec "$LFD_PY" -m lfd_nodes.jobs.learn_table --help; fi
    if [[ "$1" == -* ]]; then   # (learn_table would say "argument --dataset: expected one argument")
      echo "learn.sh table_assembly: the dataset folder comes first, then the options (got '$1')" >&2
      exit 2
    fi
    dataset="$1"; shift; exec "$LFD_PY" -m lfd_nodes.jobs.learn_table --dataset "$dataset" "$@" ;;
  *) exec "$LFD_PY" -m lfd_nodes.jobs.learn "$@" ;;
esac
