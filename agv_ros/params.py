"""A node's ROS parameters from its :class:`agv_common.schema.Schema`:
declaration with ``ParameterDescriptor`` ranges, reading, and the one
``on_set_parameters`` callback every node uses.

Start-up: :func:`declare` declares every row (read-only unless the row is
settable; an integer or double range where the row has bounds) and
:func:`values` reads them back. A value rclpy itself refuses at declaration
(out of a descriptor range, wrong type) becomes a
:class:`agv_common.schema.ParamError`, like every refusal of the schema, so
a node reports one kind of error.

Run time: :func:`on_set` builds the callback: rclpy has already refused a
read-only parameter, a wrong type or an out-of-range number by then; the
callback checks the row's remaining rules (open bounds, finiteness,
choices), lets the node validate the combination, and only then hands the
typed values to the node.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException, ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from agv_common.errors import ParameterError
from agv_common.schema import Param, ParamError, Schema

__all__ = ["declare", "descriptor", "on_set", "value", "values", "overrides"]

_ARRAY_TYPES = {"int[]": Parameter.Type.INTEGER_ARRAY, "double[]": Parameter.Type.DOUBLE_ARRAY,
                "string[]": Parameter.Type.STRING_ARRAY}


def descriptor(row: Param) -> ParameterDescriptor:
    """The ROS descriptor of one row: description (with units), read-only
    unless settable, and the row's bounds as an inclusive range."""
    text = row.doc + (f" [{row.units}]" if row.units else "")
    rule = row.rule()
    if rule:
        text += f"; {rule}"
    d = ParameterDescriptor(description=text, read_only=not row.settable)
    rng = row.descriptor_range()
    if rng is not None:
        if row.type == "int":
            d.integer_range = [IntegerRange(from_value=rng[0], to_value=rng[1], step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=rng[0], to_value=rng[1], step=0.0)]
    return d


def declare(node: Node, schema: Schema) -> None:
    """Declare every row of ``schema`` on ``node``.

    Raises
    ------
    ParamError
        When a given value (``--params-file``, ``-p``, overrides) has the
        wrong type or lies outside a descriptor range.
    """
    for row in schema:
        default = _ARRAY_TYPES[row.type] if row.default is None else row.default
        try:
            node.declare_parameter(row.name, default, descriptor(row))
        except ParameterException as exc:
            raise ParamError(row.name, f"refused: {exc}") from None


def value(node: Node, name: str) -> Any:
    """A declared parameter's value, or None when it has no value yet (an
    array parameter without default that was not given)."""
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:
        return None


def values(node: Node, schema: Schema) -> dict[str, Any]:
    """Every row's current value (None for an array not given)."""
    return {row.name: value(node, row.name) for row in schema}


def overrides(params: Mapping[str, object]) -> list[Parameter]:
    """``{name: value}`` as rclpy ``parameter_overrides``."""
    return [Parameter(k, value=v) for k, v in params.items()]


SetCallback = Callable[[list[Parameter]], SetParametersResult]


def on_set(schema: Schema, apply: Callable[[dict[str, Any]], None],
           validate: Callable[[dict[str, Any]], None] | None = None) -> SetCallback:
    """The ``add_on_set_parameters_callback`` callback of a node.

    Parameters
    ----------
    schema : Schema
        The node's rows; parameters not in it (``use_sim_time``) pass.
    apply : callable
        ``apply(changes)`` with the checked, typed values of the schema's
        parameters in the request, called only when all are accepted.
    validate : callable, optional
        ``validate(changes)`` raises ``ParameterError`` (or ``ValueError``)
        when the changes are refused in combination with the node's other
        values; its message becomes the result's reason.
    """

    def callback(params: list[Parameter]) -> SetParametersResult:
        try:
            changes = schema.check({p.name: p.value for p in params if p.name in schema})
            if validate is not None:
                validate(changes)
        except (ParameterError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if changes:
            apply(changes)
        return SetParametersResult(successful=True)

    return callback
