"""The AGV's velocity and acceleration limits, and the one place they are
applied.

:func:`apply_limits` is used by the simulator (what the wheels can do) and
by the formation nodes' unicycle conversion (what they command), so the two
agree to the bit: the velocity box ``[min_v, max_v] x [-max_omega,
max_omega]`` first, then the change from the previous velocity clipped to
``+-max_accel dt`` and ``+-max_alpha dt`` (``v`` and ``omega``
independently). Braking toward zero therefore runs at full deceleration and
never reverses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from agv_common.errors import ParameterError, check_finite

__all__ = ["AgvLimits", "LimitError", "apply_limits"]


class LimitError(ParameterError):
    """An AGV limit is not finite or has the wrong sign."""


def _finite(name: str, value: float) -> float:
    return check_finite(name, value, LimitError)


@dataclass(frozen=True)
class AgvLimits:
    """Velocity and acceleration limits shared by every AGV.

    Parameters
    ----------
    max_v_mps : float, optional
        Highest forward speed in m/s (default 1.0); must be > 0.
    min_v_mps : float, optional
        Lowest (most negative) speed in m/s (default -0.3: reverse is allowed
        but slower); must be <= 0. Use 0 to forbid reversing.
    max_omega_radps : float, optional
        Highest yaw rate magnitude in rad/s (default 1.5); must be > 0.
    max_accel_mps2 : float, optional
        Highest linear acceleration magnitude in m/s^2 (default 1.0), used for
        speeding up and braking alike; must be > 0.
    max_alpha_radps2 : float, optional
        Highest angular acceleration magnitude in rad/s^2 (default 3.0);
        must be > 0.

    Raises
    ------
    LimitError
        If a value is not finite or has the wrong sign.
    """

    max_v_mps: float = 1.0
    min_v_mps: float = -0.3
    max_omega_radps: float = 1.5
    max_accel_mps2: float = 1.0
    max_alpha_radps2: float = 3.0

    def __post_init__(self) -> None:
        for name in ("max_v_mps", "max_omega_radps", "max_accel_mps2", "max_alpha_radps2"):
            v = _finite(name, getattr(self, name))
            if v <= 0.0:
                raise LimitError(f"{name} must be > 0, got {v!r}")
            object.__setattr__(self, name, v)
        vmin = _finite("min_v_mps", self.min_v_mps)
        if vmin > 0.0:
            raise LimitError(f"min_v_mps must be <= 0 (it is the reverse limit), got {vmin!r}")
        object.__setattr__(self, "min_v_mps", vmin)

    @property
    def max_speed_mps(self) -> float:
        """Largest speed magnitude, ``max(max_v, -min_v)`` in m/s."""
        return max(self.max_v_mps, -self.min_v_mps)


def apply_limits(cmd: ArrayLike, previous: ArrayLike, dt_s: float, limits: AgvLimits) -> np.ndarray:
    """Clip ``[v, omega]`` rows to the velocity box, then to the acceleration
    limits relative to ``previous``.

    Parameters
    ----------
    cmd : array_like, shape (N, 2)
        Requested ``[v_mps, omega_radps]`` per AGV (finite).
    previous : array_like, shape (N, 2)
        Velocity at the previous step.
    dt_s : float
        Step length in seconds (> 0; not checked here: callers validate it once).
    limits : AgvLimits

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        ``previous + clip(clip(cmd, box) - previous, +-accel dt)``: a new array.
    """
    c = np.asarray(cmd, dtype=float)
    p = np.asarray(previous, dtype=float)
    lo = np.array([limits.min_v_mps, -limits.max_omega_radps])
    hi = np.array([limits.max_v_mps, limits.max_omega_radps])
    dmax = np.array([limits.max_accel_mps2, limits.max_alpha_radps2]) * float(dt_s)
    boxed = np.minimum(np.maximum(c, lo), hi)
    return p + np.minimum(np.maximum(boxed - p, -dmax), dmax)
