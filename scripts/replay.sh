#!/usr/bin/env bash
# Play recorded bags onto their topics with /clock (never beside sim: one clock per domain).
#   scripts/replay.sh <bag-or-folder> [--rate F] [--loop] [--start S] [--topics a,b]
#                     [--remap from:=to]... [--no-clock] [--wait-for-subscribers N] [--ros-args ...]
# Exit code 0 at the end of the playlist, 1 if a bag cannot be played.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
if [[ $# -eq 0 ]]; then
  # (the node without arguments would start and then refuse its empty bag parameter)
  "$LFD_PY" -m lfd_nodes.nodes.replay --help >&2
  exit 2
fi
if [[ "$1" == "-h" || "$1" == "--help" ]]; then
  exec "$LFD_PY" -m lfd_nodes.nodes.replay --help
fi
exec "$LFD_PY" -m lfd_nodes.nodes.replay "$@"
