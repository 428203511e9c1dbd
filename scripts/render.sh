#!/usr/bin/env bash
# Turn a trial or demonstration bag of any rig (ball_in_box, pouring, table_assembly) into a video.
#   scripts/render.sh <bag.mcap> [--out FILE] [--fps 25]
# Replays the recorded joints and task objects (ball, leg) into the rig's MuJoCo model
# off-screen (MUJOCO_GL=egl, falling back to osmesa) and writes an MP4
# (imageio-ffmpeg), else a GIF (imageio), else PNG frames; prints which.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
if [[ $# -lt 1 ]]; then
  echo "usage: scripts/render.sh <bag.mcap> [--out FILE] [--fps 25]" >&2
  exit 2
fi
exec "$LFD_PY" -m lfd_nodes.eval.render "$@"
