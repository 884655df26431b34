"""Two hosts on one machine: two network namespaces joined by a veth pair, for the link bench
and the two-host test (``fjm_control.tools.twohost`` writes each host's Fast DDS profile)."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys

from fjm_control.tools.twohost import CTL_ADDRESS, PREFIX_LEN, RIG_ADDRESS


def unavailable() -> str | None:
    """Why two network namespaces cannot be made here, or None."""
    if sys.platform != "linux":
        return "network namespaces are Linux's"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2)"
    if os.geteuid() != 0:
        return "creating network namespaces needs root (CAP_NET_ADMIN)"
    name = f"fjm-check-{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` failed: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "delete", name], capture_output=True)
    return None


@dataclasses.dataclass(frozen=True)
class Host:
    """One namespace: its name, interface on the link, address and the other host's address."""

    netns: str
    interface: str
    address: str
    peer: str

    def command(self, argv: list[str]) -> list[str]:
        """``argv`` run inside this host (the environment passes through)."""
        return ["ip", "netns", "exec", self.netns, *argv]


class TwoHosts:
    """``rig`` and ``ctl``: two namespaces joined by a veth pair, removed on exit.

    ``cut()`` takes the controller host's end down (the rig's end loses its carrier but keeps
    its address, as with a pulled cable); ``restore()`` brings it up again."""

    def __init__(self, tag: str | None = None) -> None:
        tag = tag if tag is not None else str(os.getpid())
        self.rig = Host(f"fjm-rig-{tag}", f"fjmr{tag}"[:15], RIG_ADDRESS, CTL_ADDRESS)
        self.ctl = Host(f"fjm-ctl-{tag}", f"fjmc{tag}"[:15], CTL_ADDRESS, RIG_ADDRESS)

    @staticmethod
    def _ip(*args: str) -> None:
        p = subprocess.run(["ip", *args], capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"ip {' '.join(args)}: {p.stderr.strip()}")

    def __enter__(self) -> TwoHosts:
        try:
            for h in (self.rig, self.ctl):
                self._ip("netns", "add", h.netns)
            self._ip("link", "add", self.rig.interface, "type", "veth", "peer", "name", self.ctl.interface)
            for h in (self.rig, self.ctl):
                self._ip("link", "set", h.interface, "netns", h.netns)
                self._ip("-n", h.netns, "addr", "add", f"{h.address}/{PREFIX_LEN}", "dev", h.interface)
                self._ip("-n", h.netns, "link", "set", "lo", "up")
                self._ip("-n", h.netns, "link", "set", h.interface, "up")
        except BaseException:
            self.remove()
            raise
        return self

    def cut(self) -> None:
        """Take the link down at the controller host's end."""
        self._ip("-n", self.ctl.netns, "link", "set", self.ctl.interface, "down")

    def restore(self) -> None:
        """Bring the link up again."""
        self._ip("-n", self.ctl.netns, "link", "set", self.ctl.interface, "up")

    def remove(self) -> None:
        """Delete both namespaces (and with them the veth pair)."""
        for h in (self.rig, self.ctl):
            subprocess.run(["ip", "netns", "delete", h.netns], capture_output=True)

    def __exit__(self, *exc) -> None:
        self.remove()
