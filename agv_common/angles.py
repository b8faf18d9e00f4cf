"""Planar angles: wrapping, and the yaw <-> quaternion pair of REP-103.

Pure numpy; every function takes a scalar or an array.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["wrap_angle", "yaw_to_quaternion"]

_TWO_PI = 2.0 * np.pi


def wrap_angle(angle_rad: ArrayLike) -> float | np.ndarray:
    """Wrap angle(s) in radians to the interval (-pi, pi].

    Parameters
    ----------
    angle_rad : float or array_like
        Angle(s) in radians.

    Returns
    -------
    float or ndarray
        Same shape; a float for a scalar input. An angle already in
        (-pi, pi] is returned unchanged (bit for bit).
    """
    a = np.asarray(angle_rad, dtype=float)
    w = np.pi - np.mod(np.pi - a, _TWO_PI)
    w = np.where(w <= -np.pi, w + _TWO_PI, w)
    a = np.where((a > -np.pi) & (a <= np.pi), a, w)  # in range: returned unchanged
    return float(a) if a.ndim == 0 else a


def yaw_to_quaternion(yaw_rad: ArrayLike) -> np.ndarray:
    """Quaternion(s) ``[x, y, z, w]`` of a rotation by ``yaw_rad`` about z,
    shape ``(..., 4)``."""
    h = 0.5 * np.asarray(yaw_rad, dtype=float)
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=-1)
