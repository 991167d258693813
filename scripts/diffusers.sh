# Sourced by scripts/test.sh after env.sh: diffusers (LeRobot's `diffusion` extra) beside the venv, for the one
# test that analyses a diffusion policy. Not in the venv itself: where diffusers is importable, every LeRobot
# 0.6.1 process imports it at start-up (lerobot.policies loads fastwam's modeling, which loads diffusers'
# models): `import lerobot.scripts.lerobot_record` 9.9 CPU-s with it, 8.7 without. A pip --target overlay of what
# `pip install 'diffusers>=0.38,<0.40'` would add to this venv, built only when that adds distributions and
# upgrades none (so the overlay shadows nothing). Exports SPECTROBOT_DIFFUSERS (the overlay) when it is there.
source "$ROOT/scripts/overlay.sh"
DIFFUSERS_WANT="diffusers>=0.38,<0.40"
DIFFUSERS="$VENV/diffusers"
DIFFUSERS_STAMP="$(overlay_stamp "$DIFFUSERS_WANT")"
if ! overlay_current "$DIFFUSERS" "$DIFFUSERS_STAMP"; then
  rm -rf "$DIFFUSERS"
  DIFFUSERS_PLAN="$(pip_plan "$DIFFUSERS_WANT")"
  # every planned distribution must be new to the venv: the overlay adds, it never replaces
  if [[ "$DIFFUSERS_PLAN" == *diffusers==* ]] && "$VENV/bin/python" -c '
import sys
from importlib.metadata import PackageNotFoundError, version
for planned in sys.argv[1:]:
    name = planned.partition("==")[0]
    try:
        sys.exit(f"{planned}: the venv has {name} {version(name)}")
    except PackageNotFoundError:
        pass' $DIFFUSERS_PLAN; then
    echo "spectrobot: adding $DIFFUSERS_PLAN beside the venv (an overlay for the diffusion-policy test)" >&2
    # shellcheck disable=SC2086  # one argument per distribution
    overlay_install "$DIFFUSERS" "$DIFFUSERS_STAMP" diffusers $DIFFUSERS_PLAN
  elif [ -z "$DIFFUSERS_PLAN" ] && "$VENV/bin/python" -c 'import diffusers' 2>/dev/null; then
    : # the venv has diffusers itself (installed by hand): the test uses it there
  else
    echo "spectrobot: no diffusers overlay: installing '$DIFFUSERS_WANT' into this venv would install" \
      "'${DIFFUSERS_PLAN:-nothing, or pip failed}'; the diffusion-policy test is skipped" >&2
  fi
fi
overlay_export SPECTROBOT_DIFFUSERS "$DIFFUSERS"
