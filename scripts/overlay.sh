# Sourced by scripts/lerobot07.sh and scripts/diffusers.sh: what pip would install into the venv for a
# requirement, asked with --dry-run (nothing is touched), as "name==version" per distribution, space-separated
# (empty when pip fails or nothing is missing).
pip_plan() {
  "$VENV/bin/python" -m pip install -q --dry-run --report - "$@" 2>/dev/null \
    | "$VENV/bin/python" -c 'import json, sys
print(" ".join(d["metadata"]["name"] + "==" + d["metadata"]["version"] for d in json.load(sys.stdin)["install"]))' \
    2>/dev/null || true
}
