#!/usr/bin/env bash
# Inspect, validate and recover bags.
#   scripts/bag.sh info <bag>... [--json]     topics, types, counts, rates, duration, lfd_demo metadata
#   scripts/bag.sh check <bag>... [--no-cdr]  exit 0 valid, 2 problems (first named by byte offset), 1 unreadable
#   scripts/bag.sh recover <bag> [out]        exit 0 nothing lost, 3 something lost, 1 nothing recovered
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
if [[ $# -eq 0 ]]; then
  "$LFD_PY" -m lfd_nodes.bag --help >&2
  exit 2
fi
exec "$LFD_PY" -m lfd_nodes.bag "$@"
