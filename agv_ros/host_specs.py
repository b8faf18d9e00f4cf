"""The spec file of a process that hosts several formation nodes
(``python -m agv_ros.formation_node --spec-file FILE``,
:func:`agv_ros.formation_node.run_many`).

Two forms are read. A list, one entry per node::

    - namespace: /agv2
      parameters: {agent: agv2, role: follower, agents: [...], ...}

or a mapping whose ``common`` parameters every node shares, written once,
and whose ``nodes`` give each node's own (they win over ``common``)::

    common: {agents: [...], edges: [...], slots: [...], ...}
    nodes:
    - namespace: /agv2
      parameters: {agent: agv2, role: follower}

:func:`dump_host_specs` writes the second form. A formation's graph and
slots are the same for all its nodes and grow with the fleet: written per
node, the 300-AGV bench fleet's file held 6.7 MB, and PyYAML's pure-Python
loader took 71 s to read it (libyaml's 15 s; both cores busy, 2026-12-21),
before the process created its first node; written once, it holds 31 kB,
read in 0.02 s. Both functions use libyaml's C loader and dumper when
PyYAML has them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import yaml

__all__ = ["HostSpecError", "dump_host_specs", "load_host_specs"]

_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class HostSpecError(ValueError):
    """A spec file that does not describe hosted nodes (the message says where)."""


def dump_host_specs(specs: Sequence[Mapping[str, Any]]) -> str:
    """YAML text of ``specs`` (``[{"namespace": ..., "parameters": {...}}, ...]``)
    with the parameters equal in every node written once under ``common``."""
    nodes = [{"namespace": str(s["namespace"]), "parameters": dict(s.get("parameters", {}))} for s in specs]
    common: dict[str, Any] = {}
    if len(nodes) > 1:
        first = nodes[0]["parameters"]
        common = {k: v for k, v in first.items() if all(k in n["parameters"] and n["parameters"][k] == v
                                                         for n in nodes[1:])}
    for n in nodes:
        n["parameters"] = {k: v for k, v in n["parameters"].items() if k not in common}
    return yaml.dump({"common": common, "nodes": nodes}, Dumper=_DUMPER, sort_keys=False,
                     default_flow_style=None)


def load_host_specs(text: str, source: str = "spec file") -> list[dict[str, Any]]:
    """The node specs of a spec file's text, ``common`` merged into each node.

    Raises
    ------
    HostSpecError
        For text that is not YAML, or not one of the two forms of the module
        docstring (``source`` names the file in the message).
    """
    try:
        doc = yaml.load(text, Loader=_LOADER)  # noqa: S506 - a safe loader (CSafeLoader or SafeLoader)
    except yaml.YAMLError as exc:
        raise HostSpecError(f"{source}: not YAML: {exc}") from None
    common: Mapping[str, Any] = {}
    if isinstance(doc, Mapping):
        unknown = sorted(set(doc) - {"common", "nodes"})
        if unknown:
            raise HostSpecError(f"{source}: unknown key(s) {unknown}; a spec file has 'common' and 'nodes'")
        common = doc.get("common") or {}
        if not isinstance(common, Mapping):
            raise HostSpecError(f"{source}: 'common' must map parameter names to values, got {common!r}")
        doc = doc.get("nodes")
    if not isinstance(doc, list) or not doc:
        raise HostSpecError(f"{source}: no nodes: expected a list of {{namespace, parameters}} entries "
                            "(or a mapping with 'common' and 'nodes')")
    out = []
    for k, node in enumerate(doc):
        if not isinstance(node, Mapping) or not isinstance(node.get("namespace"), str):
            raise HostSpecError(f"{source}: node {k} must be a mapping with a 'namespace' string, got {node!r}")
        own = node.get("parameters") or {}
        if not isinstance(own, Mapping):
            raise HostSpecError(f"{source}: node {k} ({node['namespace']}): 'parameters' must be a mapping")
        out.append({**node, "parameters": {**common, **own}})
    return out
