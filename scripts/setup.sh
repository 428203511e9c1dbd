#!/usr/bin/env bash
# Create (or refresh) .venv with the pinned dependencies and lfd_nodes installed
# in editable mode. Safe to run again: it only reinstalls when a requirements
# file changed since the last successful run.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="$root/.venv"
stamp="$venv/.lfd_setup_stamp"
want="$(cat requirements.txt requirements-test.txt setup.py | sha256sum | cut -d' ' -f1)"
if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" && -x "$venv/bin/python" ]]; then
  exit 0
fi
python_bin="${PYTHON:-python3}"
if ! command -v "$python_bin" >/dev/null; then
  echo "setup.sh: need python3 (3.10+) on PATH, or PYTHON=/path/to/python" >&2
  exit 1
fi
if ! "$python_bin" -c 'import sys; sys.exit(sys.version_info < (3, 10))'; then
  echo "setup.sh: $python_bin is Python $("$python_bin" -c 'import platform; print(platform.python_version())');" \
       "lfd_nodes needs 3.10 or newer (PYTHON=/path/to/python3.x scripts/setup.sh)" >&2
  exit 1
fi
if [[ ! -x "$venv/bin/python" ]] && ! "$python_bin" -c 'import venv, ensurepip' 2>/dev/null; then
  echo "setup.sh: $python_bin cannot make a virtual environment (no venv/ensurepip module);" \
       "on Debian/Ubuntu: sudo apt install python3-venv" >&2
  exit 1
fi
echo "setup.sh: creating $venv (first run takes about a minute)" >&2
[[ -x "$venv/bin/python" ]] || "$python_bin" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip >/dev/null 2>&1 || true
log="$venv/setup.log"
if ! "$venv/bin/python" -m pip install --quiet -r requirements.txt -r requirements-test.txt > "$log" 2>&1 \
   || ! "$venv/bin/python" -m pip install --quiet --no-deps -e . >> "$log" 2>&1; then
  grep -v "is ignored: it is neither a file nor a directory" "$log" >&2
  echo "setup.sh: pip install failed (full log: $log)" >&2
  exit 1
fi
"$venv/bin/python" -c "import rclpy, mujoco, mcap, numpy, scipy" 
echo "$want" > "$stamp"
echo "setup.sh: .venv ready" >&2
