#!/usr/bin/env bash
# Run a command inside a private network namespace: loopback only, plus an address-less veth pair so
# openDAQ's mDNS discovery has an interface to (not) talk on. No packet can leave the machine.
# Usage: scripts/netns.sh CMD [ARGS...]
set -euo pipefail
if [ "${SPECTROBOT_NETNS:-}" = "1" ]; then exec "$@"; fi
exec unshare -rn sh -c 'ip link set lo up && ip link add v0 type veth peer name v1 && ip link set v0 up && ip link set v1 up && SPECTROBOT_NETNS=1 exec "$@"' sh "$@"
