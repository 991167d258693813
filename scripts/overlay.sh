# Sourced by scripts/lerobot07.sh and scripts/diffusers.sh: the parts of a pip --target overlay beside the
# venv that both build the same way. $WANT is env.sh's venv stamp: a rebuilt venv rebuilds its overlays.

# what pip would install into the venv for a requirement, asked with --dry-run (nothing is touched), as
# "name==version" per distribution, space-separated (empty when pip fails or nothing is missing)
pip_plan() {
  "$VENV/bin/python" -m pip install -q --dry-run --report - "$@" 2>/dev/null \
    | "$VENV/bin/python" -c 'import json, sys
print(" ".join(d["metadata"]["name"] + "==" + d["metadata"]["version"] for d in json.load(sys.stdin)["install"]))' \
    2>/dev/null || true
}

# overlay_stamp WANTED: the stamp an overlay of that requirement carries when it is current
overlay_stamp() { echo "$WANT $1" | sha256sum | cut -d' ' -f1; }

# overlay_current DIR STAMP: true when DIR holds an overlay built for STAMP
overlay_current() { [ -f "$1/.spectrobot-installed" ] && [ "$(cat "$1/.spectrobot-installed")" = "$2" ]; }

# overlay_install DIR STAMP MODULE DIST...: the distributions into DIR, stamped once MODULE is there
overlay_install() {
  local dir="$1" stamp="$2" module="$3"
  shift 3
  "$VENV/bin/python" -m pip install -q --no-deps --target "$dir" "$@" 2>&1 | grep -v "is ignored" >&2 || true
  if [ -d "$dir/$module" ]; then echo "$stamp" > "$dir/.spectrobot-installed"; fi
}

# overlay_export NAME DIR: export NAME=DIR when DIR holds an overlay, unset NAME otherwise
overlay_export() { if [ -f "$2/.spectrobot-installed" ]; then export "$1=$2"; else unset "$1"; fi; }
