"""Is this process inside the private network namespace that openDAQ tests must run in?

openDAQ sends mDNS queries whenever an Instance adds a device; none may leave the machine. The test
command therefore runs pytest under
  unshare -rn sh -c 'ip link set lo up; ip link add v0 type veth peer name v1; ip link set v0 up; \
                     ip link set v1 up; exec .venv/bin/python -m pytest'
which leaves exactly three interfaces: lo and the address-less veth pair v0/v1.
"""

from __future__ import annotations

from pathlib import Path

PRIVATE_INTERFACES = {"lo", "v0", "v1"}
WRAPPER = ("unshare -rn sh -c 'ip link set lo up; ip link add v0 type veth peer name v1; "
           "ip link set v0 up; ip link set v1 up; exec .venv/bin/python -m pytest ...'")


def interfaces() -> set[str]:
    lines = Path("/proc/net/dev").read_text().splitlines()[2:]
    return {line.split(":", 1)[0].strip() for line in lines if ":" in line}


def in_private_netns() -> bool:
    """True only in the namespace the wrapper builds: nothing but lo and the veth pair."""
    try:
        names = interfaces()
    except OSError:
        return False
    return names == PRIVATE_INTERFACES
