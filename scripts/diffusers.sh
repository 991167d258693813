# Sourced by scripts/test.sh after env.sh: diffusers (LeRobot's `diffusion` extra) beside the venv, for the one
# test that analyses a diffusion policy. Not in the venv itself: where diffusers is importable, every LeRobot
# 0.6.1 process imports it at start-up (lerobot.policies loads fastwam's modeling, which loads diffusers'
# models), ~2 CPU-s more per lerobot-record/-train/-eval of the suite. A pip --target overlay of what
# `pip install 'diffusers>=0.38,<0.40'` would add to this venv, built only when that adds distributions and
# upgrades none (so the overlay shadows nothing). Exports SPECTROBOT_DIFFUSERS (the overlay) when it is there.
source "$ROOT/scripts/overlay.sh"
DIFFUSERS_WANT="diffusers>=0.38,<0.40"
DIFFUSERS="$VENV/diffusers"
DIFFUSERS_STAMP="$(echo "$WANT $DIFFUSERS_WANT" | sha256sum | cut -d' ' -f1)"  # $WANT: env.sh's venv stamp
if [ ! -f "$DIFFUSERS/.spectrobot-installed" ] || [ "$(cat "$DIFFUSERS/.spectrobot-installed")" != "$DIFFUSERS_STAMP" ]; then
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
    "$VENV/bin/python" -m pip install -q --no-deps --target "$DIFFUSERS" $DIFFUSERS_PLAN 2>&1 | grep -v "is ignored" >&2 || true
    [ -d "$DIFFUSERS/diffusers" ] && echo "$DIFFUSERS_STAMP" > "$DIFFUSERS/.spectrobot-installed"
  elif [ -z "$DIFFUSERS_PLAN" ] && "$VENV/bin/python" -c 'import diffusers' 2>/dev/null; then
    : # the venv has diffusers itself (installed by hand): the test uses it there
  else
    echo "spectrobot: no diffusers overlay: installing '$DIFFUSERS_WANT' into this venv would install" \
      "'${DIFFUSERS_PLAN:-nothing, or pip failed}'; the diffusion-policy test is skipped" >&2
  fi
fi
if [ -f "$DIFFUSERS/.spectrobot-installed" ]; then export SPECTROBOT_DIFFUSERS="$DIFFUSERS"; else unset SPECTROBOT_DIFFUSERS; fi
