"""The simulator's error type (a ``ValueError``)."""

from __future__ import annotations

from agv_common.errors import ParameterError, check_finite

__all__ = ["SimParameterError", "finite"]


class SimParameterError(ParameterError):
    """A simulator parameter or input array is invalid (a ``ValueError``)."""


def finite(name: str, value: float) -> float:
    """``float(value)``, or :class:`SimParameterError` naming ``name`` if it is not finite."""
    return check_finite(name, value, SimParameterError)
