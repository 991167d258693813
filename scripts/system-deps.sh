#!/usr/bin/env bash
# The machine's own libraries the package and its tests use, from Debian's packages (sourced by env.sh).
#   FFmpeg's shared libraries: LeRobot's torchcodec video decoder (without them it prints a traceback per
#   process and falls back to PyAV); PortAudio + ALSA plugins + PulseAudio: the sound-card source and its
#   tests; Xvfb: the test of spectrobot-view's live window; gcc-arm-none-eabi (tests only): the Cortex-M7
#   build check of the Teensy firmware.
# Installs what is missing when it can (root with apt-get), otherwise says what to install. Never fails.
spectrobot_missing_packages() {
  local missing=() libs
  # the list read whole, then searched: `ldconfig -p | grep -q` under pipefail fails when grep stops early
  libs="$(ldconfig -p 2>/dev/null || true)"
  grep -qE 'libavutil\.so\.(56|57|58|59|60) ' <<< "$libs" || missing+=(libavutil57 libavcodec59 \
    libavformat59 libavdevice59 libavfilter8 libswscale6 libswresample4)
  grep -q 'libportaudio\.so\.2 ' <<< "$libs" || missing+=(libportaudio2)
  if [ "${SPECTROBOT_TEST_DEPS:-0}" = "1" ]; then
    [ -e /usr/lib/x86_64-linux-gnu/alsa-lib/libasound_module_pcm_pulse.so ] \
      || [ -e /usr/lib/aarch64-linux-gnu/alsa-lib/libasound_module_pcm_pulse.so ] || missing+=(libasound2-plugins)
    command -v pulseaudio >/dev/null 2>&1 || missing+=(pulseaudio)
    command -v parec >/dev/null 2>&1 || missing+=(pulseaudio-utils)
    command -v Xvfb >/dev/null 2>&1 || missing+=(xvfb)
    command -v arm-none-eabi-gcc >/dev/null 2>&1 || missing+=(gcc-arm-none-eabi)
  fi
  echo "${missing[@]:-}"
}
SPECTROBOT_MISSING="$(spectrobot_missing_packages)"
if [ -n "$SPECTROBOT_MISSING" ]; then
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    echo "spectrobot: installing Debian packages: $SPECTROBOT_MISSING" >&2
    # shellcheck disable=SC2086
    (timeout 300 apt-get update -qq && DEBIAN_FRONTEND=noninteractive timeout 600 apt-get install -y -qq \
      --no-install-recommends $SPECTROBOT_MISSING) >/dev/null 2>&1 \
      || echo "spectrobot: could not install $SPECTROBOT_MISSING; the features needing them are skipped" >&2
  else
    echo "spectrobot: for every feature install: sudo apt-get install --no-install-recommends $SPECTROBOT_MISSING" >&2
  fi
fi
