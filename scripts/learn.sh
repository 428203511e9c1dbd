#!/usr/bin/env bash
# Learn a model from a dataset folder of demonstration bags.
#   scripts/learn.sh <rig> <dataset> [--out models/<rig>/<name>.npz] [--rate HZ] [--states 2:10] [--states-cap 20]
#                    [--selection mifs_u|threshold] [--k 3] [--phi 0.4] [--seed 0] [--no-sensitivity]
# Prints one line per fitted number of states, then the selected inputs with
# their mutual information, the BIC pick and the model path. Paths are
# relative to the current folder; the default model goes to models/ in the checkout.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
if [[ $# -lt 2 && "${1:-}" != "-h" && "${1:-}" != "--help" ]]; then
  echo "usage: scripts/learn.sh <rig> <dataset folder> [options]   (--help for the options)" >&2
  exit 2
fi
exec "$LFD_PY" -m lfd_nodes.jobs.learn "$@"
