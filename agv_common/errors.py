"""Planning errors with Nav2's ComputePathToPose result codes.

The codes are those of ``nav2_msgs/action/ComputePathToPose`` (Jazzy), so an
operator who knows Nav2 reads them without a table. Every error is a
:class:`ValueError` subclass carrying ``code`` and ``name``.
"""

from __future__ import annotations

import math
from enum import IntEnum

__all__ = [
    "ErrorCode",
    "MapError",
    "PlanningError",
    "ParameterError",
    "check_finite",
    "check_nonnegative",
]


class ErrorCode(IntEnum):
    """Nav2 ComputePathToPose error codes used by every planner."""

    NONE = 0
    UNKNOWN = 200
    INVALID_PLANNER = 201
    TF_ERROR = 202
    START_OUTSIDE_MAP = 203
    GOAL_OUTSIDE_MAP = 204
    START_OCCUPIED = 205
    GOAL_OCCUPIED = 206
    TIMEOUT = 207
    NO_VALID_PATH = 208


class MapError(ValueError):
    """A map file or map array is malformed; the message names the key or line."""


class ParameterError(ValueError):
    """A planner, controller or simulator parameter is out of its valid range."""


class PlanningError(ValueError):
    """Planning failed; ``code`` is a Nav2 :class:`ErrorCode`.

    Parameters
    ----------
    code : ErrorCode
        Nav2 error code.
    message : str
        Human-readable reason.
    """

    def __init__(self, code: ErrorCode, message: str) -> None:
        super().__init__(f"{ErrorCode(code).name} ({int(code)}): {message}")
        self.code = ErrorCode(code)
        self.reason = message

    @property
    def name(self) -> str:
        """Nav2 name of the error code, e.g. ``"GOAL_OCCUPIED"``."""
        return self.code.name


def check_finite(name: str, value: float, error: type[ValueError] = ParameterError) -> float:
    """``float(value)``, or ``error`` naming ``name`` when it is not finite."""
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{name} must be finite, got {value!r}")
    return v


def check_nonnegative(name: str, value: float, *, positive: bool = False,
                      error: type[ValueError] = ParameterError) -> float:
    """``float(value)``, or ``error`` naming ``name`` unless it is finite and
    ``>= 0`` (``> 0`` with ``positive``)."""
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (positive and v == 0.0):
        raise error(f"{name} must be a finite number {'>' if positive else '>='} 0, got {value!r}")
    return v
