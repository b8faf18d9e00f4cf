"""Several hosts on one machine: Linux network namespaces joined by a bridge.

:class:`VirtualHosts` stands in for a small LAN: ``count`` network namespaces
(the "hosts"), each with one veth interface on a bridge that lives in a
namespace of its own (the "switch"), addresses ``10.<net>.0.<i+1>/24`` and
a multicast route, so that DDS discovery works across them as on one
subnet. Nothing is added to the machine's own network namespace, so no
traffic of a run leaves the namespaces it made, and everything goes when
the context exits. Run a command on host ``i`` with
:meth:`VirtualHosts.prefix` (``ip netns exec <name>``), for example as an
``agv-fleet demo --launch-prefix``.

Needs root (``CAP_SYS_ADMIN``) and iproute2's ``ip``;
:func:`unavailable_reason` says why not, for a test to skip with.
"""

from __future__ import annotations

import os
import shutil
import subprocess

from agv_fleet.processes import child_env

__all__ = ["NetnsError", "VirtualHosts", "unavailable_reason"]


class NetnsError(RuntimeError):
    """An ``ip`` command that set up the namespaces failed (its output is in the message)."""


def unavailable_reason() -> str | None:
    """None when :class:`VirtualHosts` can work here, else why not (one line)."""
    if shutil.which("ip") is None:
        return "iproute2's ip command is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"agvprobe{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"ip netns add failed: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "delete", probe], capture_output=True)
    return None


class VirtualHosts:
    """``count`` network namespaces on one bridge (a context manager).

    Parameters
    ----------
    count : int
        Number of hosts (1..250).
    tag : str, optional
        Start of every namespace's name (default ``agv<pid>``: runs of
        several processes do not clash). Names are ``<tag>h<i>`` for the
        hosts and ``<tag>sw`` for the switch.
    net : int
        Second byte of the hosts' addresses, ``10.<net>.0.<i+1>``; the
        addresses exist only inside the namespaces.
    multicast : bool
        False: every host drops the multicast it sends (an ``iptables``
        rule in its namespace), as a network that filters multicast would;
        DDS then finds peers only through static peers or a discovery
        server.

    Attributes
    ----------
    names : list of str
        The hosts' namespace names.
    addresses : list of str
        Their IPv4 addresses.

    Examples
    --------
    >>> with VirtualHosts(3) as hosts:  # doctest: +SKIP
    ...     subprocess.run([*hosts.prefix(1), "ip", "addr"])
    """

    def __init__(self, count: int, tag: str | None = None, net: int = 77, multicast: bool = True) -> None:
        if not 1 <= count <= 250:
            raise ValueError(f"count must be in 1..250, got {count}")
        if not 0 <= net <= 255:
            raise ValueError(f"net must be in 0..255, got {net}")
        self.tag = tag or f"agv{os.getpid()}"
        self.names = [f"{self.tag}h{i}" for i in range(count)]
        self.addresses = [f"10.{net}.0.{i + 1}" for i in range(count)]
        self.switch = f"{self.tag}sw"
        self.multicast = multicast
        self._made: list[str] = []

    def _ip(self, *args: str, ns: str | None = None) -> None:
        self._run(["ip", "netns", "exec", ns, "ip", *args] if ns else ["ip", *args])

    @staticmethod
    def _run(argv: list[str]) -> None:
        try:
            done = subprocess.run(argv, capture_output=True, text=True)
        except FileNotFoundError as exc:
            raise NetnsError(f"{' '.join(argv)}: {exc}") from None
        if done.returncode != 0:
            raise NetnsError(f"{' '.join(argv)}: {done.stderr.strip() or done.stdout.strip()}")

    def create(self) -> VirtualHosts:
        """Make the switch and the hosts (undone by :meth:`delete` on failure)."""
        try:
            self._ip("netns", "add", self.switch)
            self._made.append(self.switch)
            self._ip("link", "add", "br0", "type", "bridge", ns=self.switch)
            self._ip("link", "set", "br0", "up", ns=self.switch)
            for i, (name, addr) in enumerate(zip(self.names, self.addresses, strict=True)):
                self._ip("netns", "add", name)
                self._made.append(name)
                # one veth pair: "eth0" in the host, "p<i>" on the bridge
                self._ip("link", "add", "eth0", "netns", name, "type", "veth", "peer", "name", f"p{i}",
                         "netns", self.switch)
                self._ip("link", "set", f"p{i}", "master", "br0", ns=self.switch)
                self._ip("link", "set", f"p{i}", "up", ns=self.switch)
                self._ip("link", "set", "lo", "up", ns=name)
                self._ip("addr", "add", f"{addr}/24", "dev", "eth0", ns=name)
                self._ip("link", "set", "eth0", "up", ns=name)
                self._ip("route", "add", "224.0.0.0/4", "dev", "eth0", ns=name)  # DDS discovery's multicast
                if not self.multicast:
                    self._run(["ip", "netns", "exec", name, "iptables", "-A", "OUTPUT", "-d", "224.0.0.0/4",
                               "-j", "DROP"])
        except BaseException:
            self.delete()
            raise
        return self

    def delete(self) -> None:
        """Remove every namespace made (their interfaces go with them)."""
        for name in reversed(self._made):
            subprocess.run(["ip", "netns", "delete", name], capture_output=True)
        self._made.clear()

    def prefix(self, i: int) -> list[str]:
        """The command words that run a program on host ``i``."""
        return ["ip", "netns", "exec", self.names[i]]

    @staticmethod
    def child_env() -> dict[str, str]:
        """Environment of a ROS process on these hosts: discovery over the
        subnet, and UDP only (no shared memory between the "hosts" of one
        machine, so every message crosses the bridge)."""
        return child_env(discovery_range="SUBNET", extra={"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"})

    def traffic_bytes(self, i: int) -> tuple[int, int]:
        """(received, sent) bytes of host ``i``'s interface so far."""
        done = subprocess.run([*self.prefix(i), "cat", "/sys/class/net/eth0/statistics/rx_bytes",
                               "/sys/class/net/eth0/statistics/tx_bytes"], capture_output=True, text=True)
        if done.returncode != 0:
            raise NetnsError(done.stderr.strip())
        rx, tx = (int(v) for v in done.stdout.split())
        return rx, tx

    def __enter__(self) -> VirtualHosts:
        return self.create()

    def __exit__(self, *exc) -> None:
        self.delete()
