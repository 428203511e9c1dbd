#!/usr/bin/env bash
# Identify a rig's tool (mass, centre of mass, inertia, sensor bias) from static
# poses and a wrist motion, and write data/calibration/<rig>.json for ft_filter.
#   scripts/calibrate.sh <arm|ball_in_box|pouring|table_assembly> [--out FILE] [--unit-seed N] [--seed S] [--no-inertia]
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
rig="${1:-}"
if [[ -z "$rig" ]]; then
  echo "usage: scripts/calibrate.sh <arm|ball_in_box|pouring|table_assembly> [--out FILE] [--unit-seed N] [--seed S] [--no-inertia]" >&2
  exit 2
fi
shift
cd "$LFD_ROOT"
exec "$LFD_PY" -m lfd_nodes.jobs.calibrate --rig "$rig" "$@"
