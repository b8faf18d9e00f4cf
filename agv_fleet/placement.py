"""Which nodes of a fleet a command starts, and how: one fleet over several hosts.

A fleet spreads over several machines by starting a part of it on each
(``agv-fleet up FLEET --only PATTERNS``, the same fleet file everywhere),
or, from one machine, by giving nodes a launch prefix that runs them
elsewhere (``--launch-prefix 'PATTERNS=COMMAND'``, as the ``prefix`` of a
ROS 2 launch ``Node``): ``ip netns exec host2`` puts them into another
network namespace, ``taskset -c 1`` on one core. A prefix must keep the
environment (``ROS_DOMAIN_ID``, the discovery settings) and exec the node
in its place, so that signals reach it; ``ip netns exec``, ``taskset``,
``nice`` and ``env`` do, a plain ``ssh`` does not.

PATTERNS is a comma-separated list of node labels or shell-style globs
(``agv_sim``, ``planner``, ``agv2/formation``, ``*/formation``,
``agv[45]/*``); :func:`node_labels` lists a fleet's labels. Running it on
real machines: msgs_doc/multihost.md.
"""

from __future__ import annotations

import argparse
import fnmatch
import shlex
from collections.abc import Sequence
from dataclasses import replace

from agv_fleet.fleet import NodeSpec

__all__ = ["PlacementError", "add_placement_arguments", "apply_launch_prefixes", "node_labels", "parse_launch_prefix",
           "select_nodes"]


class PlacementError(ValueError):
    """A node pattern or launch prefix that cannot be applied (the message says why)."""


def node_labels(specs: Sequence[NodeSpec]) -> list[str]:
    """The labels of ``specs`` in start order (``agv_sim``, the planners, ``<agv>/formation``)."""
    return [s.name for s in specs]


def _patterns(text: str, where: str) -> list[str]:
    pats = [p.strip() for p in text.split(",") if p.strip()]
    if not pats:
        raise PlacementError(f"{where}: no node pattern given")
    return pats


def _matching(specs: Sequence[NodeSpec], pats: Sequence[str], where: str) -> list[str]:
    labels = node_labels(specs)
    hit: list[str] = []
    for p in pats:
        found = fnmatch.filter(labels, p)
        if not found:
            raise PlacementError(f"{where}: {p!r} matches no node of this fleet (its nodes: {', '.join(labels)})")
        hit += [label for label in found if label not in hit]
    return hit


def select_nodes(specs: Sequence[NodeSpec], only: str) -> list[NodeSpec]:
    """The specs whose labels match ``only`` (``--only``), in start order.

    Raises
    ------
    PlacementError
        When ``only`` is empty or one of its patterns matches no node.
    """
    keep = set(_matching(specs, _patterns(only, "--only"), "--only"))
    return [s for s in specs if s.name in keep]


def parse_launch_prefix(rule: str) -> tuple[list[str], list[str]]:
    """``'PATTERNS=COMMAND'`` -> (patterns, command words).

    The first ``=`` splits the rule; COMMAND is split as a shell would
    (``shlex``), without running a shell.

    Raises
    ------
    PlacementError
        When there is no ``=``, no pattern or no command.
    """
    if "=" not in rule:
        raise PlacementError(f"--launch-prefix {rule!r}: expected PATTERNS=COMMAND, "
                             f"e.g. '*/formation=ip netns exec host2'")
    left, right = rule.split("=", 1)
    pats = _patterns(left, f"--launch-prefix {rule!r}")
    try:
        words = shlex.split(right)
    except ValueError as exc:
        raise PlacementError(f"--launch-prefix {rule!r}: {exc}") from None
    if not words:
        raise PlacementError(f"--launch-prefix {rule!r}: no command after '='")
    return pats, words


def apply_launch_prefixes(specs: Sequence[NodeSpec], rules: Sequence[str]) -> list[NodeSpec]:
    """``specs`` with each rule's command put in front of the command lines
    (first and restart) of the nodes it matches.

    Parameters
    ----------
    specs : sequence of NodeSpec
        From :func:`agv_fleet.fleet.node_commands` (not modified).
    rules : sequence of str
        ``'PATTERNS=COMMAND'`` each (:func:`parse_launch_prefix`).

    Raises
    ------
    PlacementError
        For a malformed rule, a pattern that matches no node, or a node
        that two rules match (which prefix would win is not obvious).
    """
    prefix: dict[str, tuple[str, list[str]]] = {}
    for rule in rules:
        pats, words = parse_launch_prefix(rule)
        for label in _matching(specs, pats, f"--launch-prefix {rule!r}"):
            if label in prefix:
                raise PlacementError(f"node {label} is matched by two launch prefixes: "
                                     f"{prefix[label][0]!r} and {rule!r}")
            prefix[label] = (rule, words)
    out = []
    for s in specs:
        if s.name not in prefix:
            out.append(s)
            continue
        words = prefix[s.name][1]
        out.append(replace(s, argv=[*words, *s.argv],
                           restart_argv=[*words, *s.restart_argv] if s.restart_argv else []))
    return out


def add_placement_arguments(parser: argparse.ArgumentParser, clients: str = "every node") -> None:
    """``--launch-prefix`` and ``--discovery-server``, as ``agv-fleet up`` and
    ``agv-fleet demo`` take them; ``clients``: who becomes a client of the
    discovery server (for the help text)."""
    parser.add_argument("--launch-prefix", action="append", default=[], metavar="PATTERNS=COMMAND",
                        help="run the matching nodes under COMMAND, e.g. '*/formation=ip netns exec host2' "
                             "(repeatable; agv_fleet/placement.py, msgs_doc/multihost.md)")
    parser.add_argument("--discovery-server", default=None, metavar="ADDRESS[:PORT]",
                        help=f"use this Fast DDS discovery server ({clients} its clients; no multicast needed); "
                             "started here when ADDRESS is one of this host's (agv_fleet/discovery.py)")
