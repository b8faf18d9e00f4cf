"""``--discovery-server``: address parsing, the server's command line, its
start and restart (agv_fleet/discovery.py). The fleet over three hosts with
a discovery server is in tests/ros/test_multihost.py."""

from __future__ import annotations

import time

import pytest

from agv_fleet.discovery import (
    DEFAULT_PORT,
    DiscoveryError,
    DiscoveryServer,
    fleet_discovery,
    is_local_address,
    parse_server,
    server_command,
)


def test_an_address_with_and_without_a_port():
    assert parse_server("127.0.0.1:12000") == ("127.0.0.1", 12000)
    assert parse_server("localhost") == ("127.0.0.1", DEFAULT_PORT)


@pytest.mark.parametrize(("text", "message"), [
    ("", "expected ADDRESS"),
    (":11811", "expected ADDRESS"),
    ("10.0.0.5:port", "the port must be a number"),
    ("10.0.0.5:70000", "in 1..65535"),
    ("no-such-host.invalid", "does not resolve"),
])
def test_a_bad_address_says_what_is_wrong(text, message):
    with pytest.raises(DiscoveryError, match=message):
        parse_server(text)


def test_only_an_address_of_this_host_starts_a_server():
    assert is_local_address("127.0.0.1")
    assert not is_local_address("192.0.2.1")  # TEST-NET-1: no host has it
    env, server = fleet_discovery("192.0.2.1:11811")
    assert env == {"ROS_DISCOVERY_SERVER": "192.0.2.1:11811"} and server is None
    env, server = fleet_discovery("127.0.0.1:11811")
    assert env == {"ROS_DISCOVERY_SERVER": "127.0.0.1:11811"} and isinstance(server, DiscoveryServer)


def test_the_server_command_listens_where_asked_and_finds_its_libraries():
    argv, env = server_command("127.0.0.1", 12001, base={"LD_LIBRARY_PATH": "/opt/x"})
    assert argv[0].endswith("fast-discovery-server")
    assert argv[1:] == ["-i", "0", "-l", "127.0.0.1", "-p", "12001"]
    assert env["LD_LIBRARY_PATH"].endswith(":/opt/x") and "ros_fastrtps.libs" in env["LD_LIBRARY_PATH"]


def test_a_server_that_cannot_start_is_refused_and_one_that_dies_is_restarted(tmp_path):
    first = DiscoveryServer("127.0.0.1", 12002, tmp_path / "first.log").start()
    try:
        with pytest.raises(DiscoveryError, match="12002: fast-discovery-server exited with code 1"):
            DiscoveryServer("127.0.0.1", 12002, tmp_path / "second.log").start()  # the port is taken
        first.child.kill()
        deadline = time.monotonic() + 10.0
        while first.restarts == 0 and time.monotonic() < deadline:
            first.check()
            time.sleep(0.05)
        assert first.restarts == 1 and first.child.poll() is None  # serving again
    finally:
        first.stop()
