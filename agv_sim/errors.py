"""The simulator's error type (a ``ValueError``)."""

from __future__ import annotations

import numpy as np

from agv_common.errors import ParameterError

__all__ = ["SimParameterError", "finite"]


class SimParameterError(ParameterError):
    """A simulator parameter or input array is invalid (a ``ValueError``)."""


def finite(name: str, value: float) -> float:
    """``float(value)``, or :class:`SimParameterError` naming ``name`` if it is not finite."""
    v = float(value)
    if not np.isfinite(v):
        raise SimParameterError(f"{name} must be finite, got {value!r}")
    return v
