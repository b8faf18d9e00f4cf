"""The Fast DDS discovery server for a fleet: ``--discovery-server ADDRESS:PORT``.

Without one, every DDS participant announces itself to every other by
multicast (or to each ``ROS_STATIC_PEERS`` address). With a discovery
server the participants are its clients: each talks to the server only,
which needs no multicast and scales to large fleets. ``agv-fleet up`` and
``agv-fleet demo`` take ``--discovery-server ADDRESS:PORT``; when ADDRESS
belongs to this host (it can be bound here) they start the server
(``fast-discovery-server``, shipped with the ROS wheels) as a child
process of the fleet, else they use the one running there. Either way every
node gets ``ROS_DISCOVERY_SERVER=ADDRESS:PORT``. A tool that must see the
whole graph (``agv-fleet topic list``) needs ``ROS_SUPER_CLIENT=TRUE``
besides. Running it across machines: msgs_doc/multihost.md.

Standard library only (no rclpy): safe to import before ``rclpy.init``.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import socket
import subprocess
import sys
import sysconfig
import time
from collections.abc import Callable

from agv_fleet.processes import ChildProcess

__all__ = ["DEFAULT_PORT", "DiscoveryError", "DiscoveryServer", "client_env", "fleet_discovery", "is_local_address",
           "parse_server", "server_command"]

#: The server's UDP port when none is given (Fast DDS's default).
DEFAULT_PORT = 11811


class DiscoveryError(ValueError):
    """A discovery-server address that cannot be used (the message says why)."""


def parse_server(text: str) -> tuple[str, int]:
    """``'ADDRESS[:PORT]'`` -> (address, port); the port defaults to :data:`DEFAULT_PORT`.

    Raises
    ------
    DiscoveryError
        For an empty address, a port that is not a number in 1..65535, or a
        name that does not resolve to an IPv4 address.
    """
    host, _, port_text = text.strip().partition(":")
    if not host:
        raise DiscoveryError(f"--discovery-server {text!r}: expected ADDRESS[:PORT], e.g. 10.0.0.5:11811")
    try:
        port = int(port_text) if port_text else DEFAULT_PORT
    except ValueError:
        raise DiscoveryError(f"--discovery-server {text!r}: the port must be a number") from None
    if not 1 <= port <= 65535:
        raise DiscoveryError(f"--discovery-server {text!r}: the port must be in 1..65535")
    try:
        address = socket.gethostbyname(host)
    except OSError as exc:
        raise DiscoveryError(f"--discovery-server {text!r}: {host!r} does not resolve ({exc})") from None
    return address, port


def is_local_address(address: str) -> bool:
    """True when ``address`` is one of this host's (a UDP socket can be bound to it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((address, 0))
        except OSError:
            return False
    return True


def client_env(address: str, port: int) -> dict[str, str]:
    """The variables that make a node a client of the server at ``address:port``."""
    return {"ROS_DISCOVERY_SERVER": f"{address}:{port}"}


def _binary() -> pathlib.Path | None:
    beside = pathlib.Path(sys.executable).parent / "fast-discovery-server"  # the venv of the ROS wheels
    if beside.exists():
        return beside
    found = shutil.which("fast-discovery-server")  # a system ROS 2 installation
    return pathlib.Path(found) if found else None


def server_command(address: str, port: int, server_id: int = 0,
                   base: dict[str, str] | None = None) -> tuple[list[str], dict[str, str]]:
    """Command line and environment of a discovery server listening on ``address:port``.

    The binary of the PyPI wheels finds its libraries only when they are on
    ``LD_LIBRARY_PATH`` (``<venv>/lib`` and the ``ros_fastrtps.libs`` folder
    of site-packages); those are added when they exist.

    Raises
    ------
    DiscoveryError
        When no ``fast-discovery-server`` is installed.
    """
    exe = _binary()
    if exe is None:
        raise DiscoveryError("--discovery-server: no fast-discovery-server found beside the Python "
                             f"({sys.executable}) or on PATH; it comes with the PyPI package ros-fastrtps "
                             "(ros-jazzy-rclpy[fastrtps]) or a system ROS 2")
    env = dict(os.environ if base is None else base)
    libs = [exe.parent.parent / "lib", pathlib.Path(sysconfig.get_paths()["purelib"]) / "ros_fastrtps.libs"]
    found = [str(p) for p in libs if p.is_dir()]
    if found:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(found + [p for p in env.get("LD_LIBRARY_PATH", "").split(os.pathsep)
                                                          if p])
    return [str(exe), "-i", str(server_id), "-l", address, "-p", str(port)], env


class DiscoveryServer:
    """A discovery server run beside a fleet, restarted whenever it exits.

    A Fast DDS client keeps pinging its server until it answers, so the
    nodes find a restarted server again; that the fleet goes on across a
    server restart is not tested here (only the restart itself is).

    Parameters
    ----------
    address, port :
        Where it listens (an address of this host).
    log_path : path-like, optional
        Its output (default: discarded).
    say : callable, optional
        Where its start / exit / restart lines go.

    Raises
    ------
    DiscoveryError
        From :func:`server_command` (no binary).
    """

    #: Seconds between a server's exit and its restart.
    RESTART_DELAY_S = 0.5

    def __init__(self, address: str, port: int, log_path=None, say: Callable[[str], None] | None = None) -> None:
        self.argv, self.env = server_command(address, port)
        self.where = f"{address}:{port}"
        self.log_path = log_path
        self.say = say or (lambda _s: None)
        self.child: ChildProcess | None = None
        self.restarts = 0
        self._due: float | None = None

    def _spawn(self, append: bool) -> None:
        self.child = ChildProcess(self.argv, env=self.env, log_path=self.log_path, label="discovery_server",
                                  append=append).start()

    def start(self) -> DiscoveryServer:
        """Start it; raises :class:`DiscoveryError` when it exits at once (port taken, bad address)."""
        self._spawn(append=False)
        try:
            code = self.child.wait(timeout_s=0.5)
        except subprocess.TimeoutExpired:  # still running after 0.5 s: it is serving
            self.say(f"discovery server on {self.where} (pid {self.child.pid})")
            return self
        out = self.child.output().strip().splitlines()
        raise DiscoveryError(f"--discovery-server {self.where}: fast-discovery-server exited with code {code}"
                             + (f": {out[-1]}" if out else ""))

    def check(self) -> None:
        """Restart it when it has exited (call from the fleet's loop)."""
        if self.child is None:
            return
        now = time.monotonic()
        if self._due is None and self.child.poll() is not None:
            self._due = now + self.RESTART_DELAY_S
            self.say(f"discovery server exited with code {self.child.returncode}; restarting")
        elif self._due is not None and now >= self._due:
            self._due = None
            self._spawn(append=True)
            self.restarts += 1
            self.say(f"discovery server restarted (pid {self.child.pid})")

    def stop(self) -> None:
        """Stop it (SIGTERM, then SIGKILL)."""
        if self.child is not None:
            self.child.stop(grace_s=2.0)


def fleet_discovery(text: str, log_path=None,
                    say: Callable[[str], None] | None = None) -> tuple[dict[str, str], DiscoveryServer | None]:
    """What ``--discovery-server ADDRESS[:PORT]`` means here.

    Returns
    -------
    env : dict
        The variables every node (and the calling process) needs
        (:func:`client_env`).
    server : DiscoveryServer or None
        A server to start, when ADDRESS belongs to this host; None when the
        server runs elsewhere.

    Raises
    ------
    DiscoveryError
        For a bad address, or a local one with no server binary.
    """
    address, port = parse_server(text)
    server = DiscoveryServer(address, port, log_path=log_path, say=say) if is_local_address(address) else None
    return client_env(address, port), server
