# Sourced by the other scripts: create or reuse the project's virtual environment (.venv).
# Reinstalls only when pyproject.toml or the LeRobot pin changed since the last install.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${SPECTROBOT_VENV:-$ROOT/.venv}"
# pyproject.toml admits LeRobot 0.6.1 and 0.7.x; the main venv resolves the one the full suite is tested
# on; SPECTROBOT_LEROBOT (pip constraint lines) picks another (the tests reach 0.7.x without a second venv:
# scripts/lerobot07.sh)
LEROBOT_PIN="${SPECTROBOT_LEROBOT:-lerobot==0.6.1}"
find_python() {
  for py in python3.12 "$HOME/.pyenv/versions/3.12"*/bin/python3.12 /usr/bin/python3.12; do
    if command -v "$py" >/dev/null 2>&1 && "$py" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
      command -v "$py"; return 0
    fi
  done
  echo "spectrobot: Python 3.12 is required (LeRobot 0.6 needs it); install it and retry" >&2
  return 1
}
if [ ! -x "$VENV/bin/python" ]; then
  PY="$(find_python)"
  echo "spectrobot: creating $VENV with $PY" >&2
  "$PY" -m venv "$VENV"
fi
STAMP="$VENV/.spectrobot-installed"
WANT="$( (cat "$ROOT/pyproject.toml"; echo "$LEROBOT_PIN") | sha256sum | cut -d' ' -f1)"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$WANT" ]; then
  # torch's CUDA build and its libraries take ~6.5 GB in the venv; pip's wheel cache would double that, and a
  # full disk otherwise shows up as a pip OSError in the middle of its output
  NEED_GB=8
  FREE_GB=$(df -P -BG "$VENV" | awk 'NR == 2 {sub("G", "", $4); print $4}')
  if [ ! -d "$VENV/lib/python3.12/site-packages/torch" ] && [ "${FREE_GB:-0}" -lt "$NEED_GB" ]; then
    echo "spectrobot: installing needs about $NEED_GB GB free on the disk of $VENV; it has ${FREE_GB:-0} GB (free some space, or set SPECTROBOT_VENV to a folder on a larger disk)" >&2
    exit 1
  fi
  echo "spectrobot: installing the package and its test tools into $VENV (first time: a few minutes)" >&2
  "$VENV/bin/python" -m pip install -q --upgrade pip 2>&1 | grep -v "is ignored" >&2 || true
  PIP_NO_CACHE_DIR=1 "$VENV/bin/python" -m pip install -q -e "$ROOT[dev]" -c <(echo "$LEROBOT_PIN") 2>&1 | grep -v "is ignored" >&2 || true
  # setuptools leaves src/*.egg-info behind, and the editable install puts src/ on sys.path: LeRobot would
  # find the distribution twice and import (and log) the plugin twice per process
  rm -rf "$ROOT"/src/*.egg-info
  "$VENV/bin/python" -c 'import spectrobot_lerobot, lerobot' || { echo "spectrobot: install failed" >&2; exit 1; }
  echo "$WANT" > "$STAMP"
fi
source "$ROOT/scripts/system-deps.sh"
export PATH="$VENV/bin:$PATH"
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}"
