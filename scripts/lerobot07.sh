# Sourced by scripts/test.sh after env.sh: LeRobot 0.7.x beside the venv's 0.6.1, for the tests that run the
# stock loop on both. A pip --target overlay that holds the lerobot distribution only; those tests put it
# first on PYTHONPATH. Exact, not an approximation: pip is asked first (--dry-run) what installing 0.7.x into
# this venv would change, and the overlay is built only when the answer is "lerobot, nothing else", i.e. it
# is what `pip install -U 'lerobot>=0.7,<0.8'` in this venv gives, without touching the venv (and in seconds,
# where a second venv costs minutes: torch alone is ~5 GB). Exports SPECTROBOT_LEROBOT07 (the overlay) when
# it is there; otherwise the 0.7 tests are skipped, or fail with CI=true (tests/system_parts.py).
source "$ROOT/scripts/overlay.sh"
LEROBOT07_WANT="${SPECTROBOT_LEROBOT07_WANT:-lerobot>=0.7,<0.8}"
LEROBOT07="$VENV/lerobot07"
LEROBOT07_STAMP="$(overlay_stamp "$LEROBOT07_WANT")"
if ! overlay_current "$LEROBOT07" "$LEROBOT07_STAMP"; then
  rm -rf "$LEROBOT07"
  # what pip would install into the venv for LeRobot 0.7: "name==version" per distribution
  LEROBOT07_PLAN="$(pip_plan "$LEROBOT07_WANT")"
  if [[ "$LEROBOT07_PLAN" =~ ^lerobot==0\.7\.[0-9]+$ ]]; then
    echo "spectrobot: adding $LEROBOT07_PLAN beside the venv's LeRobot (an overlay for the LeRobot 0.7 tests)" >&2
    overlay_install "$LEROBOT07" "$LEROBOT07_STAMP" lerobot "$LEROBOT07_PLAN"
  else
    echo "spectrobot: no LeRobot 0.7 overlay: installing '$LEROBOT07_WANT' into this venv would install" \
      "'${LEROBOT07_PLAN:-nothing, or pip failed}', not lerobot alone; the LeRobot 0.7 tests are skipped" >&2
  fi
fi
overlay_export SPECTROBOT_LEROBOT07 "$LEROBOT07"
