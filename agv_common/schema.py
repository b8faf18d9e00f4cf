"""Declarative parameter rows: one place for a parameter's name, type,
default, range, units and meaning.

A node declares its ROS parameters from its :class:`Schema` (with
``ParameterDescriptor`` ranges), validates every start-up value and every
run-time set against the same rows, the fleet loader validates a fleet
file's sections against them before any process starts, and msgs_doc's
reference is generated from them. Nothing here imports ROS: the ROS side
(descriptors, callbacks) is :mod:`agv_ros.params`.

A row's default is written once: :func:`core_default` reads it from the
frozen dataclass of the core the parameter feeds, where one exists.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from agv_common.errors import ParameterError

__all__ = ["Param", "ParamError", "Schema", "TYPES", "core_default"]

#: ROS parameter types a row may have (rclpy's names in msgs_doc).
TYPES = ("bool", "int", "double", "string", "int[]", "double[]", "string[]")

_INT64 = 2**63 - 1


class ParamError(ParameterError):
    """A parameter value is refused; ``param`` names it, ``reason`` says why.

    Parameters
    ----------
    param : str
        The parameter's name.
    reason : str
        Why the value is refused (``"must be > 0, got -3"``).
    """

    def __init__(self, param: str, reason: str) -> None:
        super().__init__(f"parameter '{param}' {reason}")
        self.param = param
        self.reason = reason


def core_default(cls: type, field_name: str) -> Any:
    """The default of ``field_name`` in the frozen dataclass ``cls``.

    Raises
    ------
    KeyError
        If ``cls`` has no such field or the field has no default.
    """
    for f in dataclasses.fields(cls):
        if f.name == field_name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            break
    raise KeyError(f"{cls.__name__}.{field_name} has no default")


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _fmt(v: float) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


@dataclass(frozen=True)
class Param:
    """One parameter of one node.

    Parameters
    ----------
    name : str
        ROS parameter name.
    type : str
        One of :data:`TYPES`.
    default : object
        Default value; None for an array that has no default (the node
        treats it as empty and refuses what it cannot work without).
    doc : str
        What it means (one sentence; msgs_doc shows it).
    units : str, optional
        Units (``"m"``, ``"s"``, ``"m/s"``, ...), "" for none.
    min, max : float, optional
        Bounds of a number; None for unbounded on that side.
    min_open, max_open : bool, optional
        The bound itself is refused (``> min`` rather than ``>= min``).
    choices : tuple of str, optional
        The only values a string may take.
    settable : bool, optional
        Changeable at run time (default False: read-only after start-up).
    fleet : str, optional
        The fleet-file section (``"planner"``, ``"control"``, ``"sim"``)
        where a user may set it; None when the bring-up sets it from the
        fleet's AGVs and graph, or it is for tests and tools only.
    feeds : str, optional
        The core field the value becomes (``"LeaderGains.lookahead_m"``).
    """

    name: str
    type: str
    default: Any
    doc: str
    units: str = ""
    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    choices: tuple[str, ...] = ()
    settable: bool = False
    fleet: str | None = None
    feeds: str = ""

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ValueError(f"{self.name}: type must be one of {TYPES}, got {self.type!r}")
        if self.default is not None:
            object.__setattr__(self, "default", self.check(self.default))

    # ------------------------------------------------------------ rules
    @property
    def numeric(self) -> bool:
        """A scalar int or double."""
        return self.type in ("int", "double")

    def rule(self) -> str:
        """The accepted values in words (``"> 0"``, ``"> 0 and < 1"``, ``"one of a, b"``, "")."""
        if self.choices:
            return "one of " + ", ".join(self.choices)
        parts = []
        if self.min is not None:
            parts.append(f"{'>' if self.min_open else '>='} {_fmt(self.min)}")
        if self.max is not None:
            parts.append(f"{'<' if self.max_open else '<='} {_fmt(self.max)}")
        return " and ".join(parts)

    def descriptor_range(self) -> tuple[float, float] | None:
        """Closed ``(from, to)`` for a ROS ``ParameterDescriptor`` range, or
        None. An open bound is given closed here (ROS ranges are inclusive);
        :meth:`check` refuses the bound itself."""
        if not self.numeric or (self.min is None and self.max is None):
            return None
        if self.type == "int":
            return (int(self.min) if self.min is not None else -_INT64,
                    int(self.max) if self.max is not None else _INT64)
        return (float(self.min) if self.min is not None else -math.inf,
                float(self.max) if self.max is not None else math.inf)

    def check(self, value: Any) -> Any:
        """The value converted to the row's Python type, or :class:`ParamError`.

        Integers are accepted for doubles (converted); a double must be
        finite; bounds and choices are checked; arrays are checked element
        by element for their type (and finiteness for ``double[]``).
        """
        t = self.type
        if t == "bool":
            if isinstance(value, bool):
                return value
        elif t == "int":
            if isinstance(value, int) and not isinstance(value, bool):
                return self._bounded(int(value))
        elif t == "double":
            if _is_number(value):
                v = float(value)
                if not math.isfinite(v):
                    raise ParamError(self.name, f"must be a finite number, got {value!r}")
                return self._bounded(v)
        elif t == "string":
            if isinstance(value, str):
                if self.choices and value not in self.choices:
                    raise ParamError(self.name, f"is {value!r}, an unknown {self.name}; choose one of "
                                     f"{', '.join(self.choices)}")
                return value
        else:
            return self._array(value)
        raise ParamError(self.name, f"must be of type {t}, got {type(value).__name__} {value!r}")

    def _bounded(self, v: float) -> float:
        lo, hi = self.min, self.max
        bad = ((lo is not None and (v < lo or (self.min_open and v == lo)))
               or (hi is not None and (v > hi or (self.max_open and v == hi))))
        if bad:
            raise ParamError(self.name, f"must be {self.rule()}, got {_fmt(v)}")
        return v

    def _array(self, value: Any) -> list:
        if value is None:
            return []
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
            raise ParamError(self.name, f"must be a list ({self.type}), got {type(value).__name__} {value!r}")
        items = list(value)
        elem = self.type[:-2]
        out = []
        for x in items:
            if elem == "string" and isinstance(x, str):
                out.append(x)
            elif elem == "int" and isinstance(x, int) and not isinstance(x, bool):
                out.append(int(x))
            elif elem == "double" and _is_number(x):
                if not math.isfinite(float(x)):
                    raise ParamError(self.name, f"must hold finite numbers, got {items!r}")
                out.append(float(x))
            else:
                raise ParamError(self.name, f"must be a list of {elem} values, got {items!r}")
        return out


class Schema:
    """The parameter rows of one node, with the function that turns a full
    set of values into the node's core configuration.

    Parameters
    ----------
    node : str
        The node's name (``"planner"``, ``"formation"``, ``"agv_sim"``).
    rows : iterable of Param
        Its parameters, in declaration order.
    configure : callable, optional
        ``configure(values) -> settings``: pure, builds the core objects
        from every parameter's value (``values`` as :meth:`resolve` returns)
        and raises :class:`ParamError` naming the parameter at fault for a
        rule that spans several values or belongs to a core constructor.
        The node calls it at start-up, the fleet loader before anything
        starts, so both refuse the same values.
    """

    def __init__(self, node: str, rows: Iterable[Param],
                 configure: Callable[[dict[str, Any]], Any] | None = None) -> None:
        self.node = node
        self.rows: tuple[Param, ...] = tuple(rows)
        self._by_name = {r.name: r for r in self.rows}
        if len(self._by_name) != len(self.rows):
            raise ValueError(f"{node}: duplicate parameter names")
        self._configure = configure

    def __getitem__(self, name: str) -> Param:
        return self._by_name[name]

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __iter__(self):
        return iter(self.rows)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in declaration order."""
        return tuple(r.name for r in self.rows)

    def fleet_rows(self, section: str) -> tuple[Param, ...]:
        """The rows a fleet file may set in ``section``."""
        return tuple(r for r in self.rows if r.fleet == section)

    def check(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Each given value checked against its row (unknown names refused)."""
        out = {}
        for k, v in values.items():
            if k not in self._by_name:
                raise ParamError(k, f"is not a parameter of {self.node}; its parameters are {', '.join(self.names)}")
            out[k] = self._by_name[k].check(v)
        return out

    def resolve(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Every parameter's value: ``values`` checked, defaults for the rest
        (an array without default becomes empty)."""
        out = {r.name: (r.default if r.default is not None else []) for r in self.rows}
        out.update(self.check({k: v for k, v in values.items() if v is not None}))
        return out

    def configure(self, values: Mapping[str, Any]) -> Any:
        """The node's core configuration from ``values`` (see the class
        docstring); None when the schema has no ``configure``."""
        full = self.resolve(values)
        return self._configure(full) if self._configure is not None else None
