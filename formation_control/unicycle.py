"""Planar velocity -> unicycle command (v, omega) for a differential-drive AGV.

The formation laws (:mod:`formation_control.consensus`) ask for a planar
velocity ``(vx, vy)`` in the map frame, as if the robot were a point. A
differential-drive AGV can only drive along its yaw, so the request is
converted in one of two documented ways:

``"lookahead"`` (default): feedback linearisation of a point ``b`` ahead of
the axle. That point moves exactly with the request when unlimited:
``v = vx cos(yaw) + vy sin(yaw)``, ``omega = (-vx sin(yaw) + vy cos(yaw)) / b``.
On a straight, settled leg the axle moves like the point; in turns it
deviates by O(b). It is smooth at low speed (small request, small command)
and turns the robot around by itself when the request points backwards.

``"heading"``: turn toward the requested direction and drive with the part
of the speed along the yaw: ``e = wrap(atan2(vy, vx) - yaw)``, ``v = |u|
cos(e)``, ``omega = k_heading e``; both zero below ``heading_min_speed_mps``
(no spinning on the spot for a vanishing request).

Then :func:`limit_command` applies the :class:`agv_common.limits.AgvLimits`
with the simulator's own :func:`agv_common.limits.apply_limits`: the velocity box ``[min_v, max_v] x [-max_omega,
max_omega]`` first, then the change from the previous velocity clipped to
``+-max_accel dt`` and ``+-max_alpha dt`` (``v`` and ``omega`` independently).
Pass the odometry twist as ``previous`` (what the robot really does; equal to
the last command while the robot obeys), or the last command sent.

All functions take one robot (``desired`` shape (2,)) or N at once
(shape (N, 2), yaw (N,)). Errors raise
:class:`agv_common.errors.ParameterError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agv_common.angles import wrap_angle
from agv_common.errors import ParameterError
from agv_common.limits import AgvLimits, apply_limits

__all__ = ["UnicycleGains", "limit_command", "planar_to_unicycle", "scale_into_box", "unicycle_command"]

_MODES = ("lookahead", "heading")


@dataclass(frozen=True)
class UnicycleGains:
    """How a planar velocity request becomes (v, omega).

    Parameters
    ----------
    mode : {"lookahead", "heading"}, optional
        Conversion (default "lookahead", see the module docstring).
    lookahead_b_m : float, optional
        Distance of the controlled point ahead of the axle, metres
        (default 0.2); "lookahead" mode.
    heading_gain_per_s : float, optional
        Yaw-error gain in 1/s (default 2.0); "heading" mode.
    heading_min_speed_mps : float, optional
        Requests slower than this give (0, 0) in "heading" mode
        (default 0.01 m/s).
    scale_saturation : bool, optional
        A request outside the velocity box is scaled down as a whole, ``v``
        and ``omega`` by one factor, before the limits clip it (default True,
        beyond the paper). Clipping ``omega`` alone while ``v`` stays turns
        the look-ahead point's motion away from the request: a follower that
        starts 0.3 m beside its slot then overshoots and weaves (measured:
        the shipped fleet's agv3 for its first 4 s). Scaled, the point moves
        toward the request, only slower.
    """

    mode: str = "lookahead"
    lookahead_b_m: float = 0.2
    heading_gain_per_s: float = 2.0
    heading_min_speed_mps: float = 0.01
    scale_saturation: bool = True

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise ParameterError(f"mode must be one of {_MODES}, got {self.mode!r}")
        for name in ("lookahead_b_m", "heading_gain_per_s"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0.0:
                raise ParameterError(f"{name} must be a finite number > 0, "
                                     f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        v = float(self.heading_min_speed_mps)
        if not np.isfinite(v) or v < 0.0:
            raise ParameterError(f"heading_min_speed_mps must be finite and >= 0, got {v!r}")
        object.__setattr__(self, "heading_min_speed_mps", v)


def _rows(name: str, value, width: int) -> tuple[np.ndarray, bool]:
    a = np.asarray(value, dtype=float)
    single = a.ndim == 1
    a2 = a.reshape(1, -1) if single else a
    if a2.ndim != 2 or a2.shape[1] != width:
        raise ParameterError(f"{name} must have shape ({width},) or (N, {width}), got {a.shape}")
    if not np.all(np.isfinite(a2)):
        raise ParameterError(f"{name} must be finite, got {a.tolist()}")
    return a2, single


def planar_to_unicycle(desired_vxy, yaw_rad, gains: UnicycleGains) -> np.ndarray:
    """Unlimited (v, omega) realising a planar velocity request.

    Parameters
    ----------
    desired_vxy : array_like, shape (2,) or (N, 2)
        Requested (vx, vy) in the map frame, m/s.
    yaw_rad : float or array_like, shape (N,)
        Current yaw(s).
    gains : UnicycleGains

    Returns
    -------
    numpy.ndarray, shape (2,) or (N, 2)
        ``[v_mps, omega_radps]``.
    """
    u, single = _rows("desired_vxy", desired_vxy, 2)
    yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=float).ravel(), (u.shape[0],))
    if not np.all(np.isfinite(yaw)):
        raise ParameterError(f"yaw_rad must be finite, got {yaw_rad!r}")
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty_like(u)
    if gains.mode == "lookahead":
        out[:, 0] = c * u[:, 0] + s * u[:, 1]
        out[:, 1] = (-s * u[:, 0] + c * u[:, 1]) / gains.lookahead_b_m
    else:
        speed = np.hypot(u[:, 0], u[:, 1])
        err = wrap_angle(np.arctan2(u[:, 1], u[:, 0]) - yaw)
        moving = speed >= max(gains.heading_min_speed_mps, 1e-12)
        out[:, 0] = np.where(moving, speed * np.cos(err), 0.0)
        out[:, 1] = np.where(moving, gains.heading_gain_per_s * err, 0.0)
    return out[0] if single else out


def limit_command(cmd, previous_cmd, dt_s: float, limits: AgvLimits) -> np.ndarray:
    """Clip (v, omega) to the velocity box, then to the acceleration limits.

    Parameters
    ----------
    cmd : array_like, shape (2,) or (N, 2)
        Requested ``[v_mps, omega_radps]``.
    previous_cmd : array_like, same shape
        Velocity at the previous step (odometry twist or last command).
    dt_s : float
        Control period in seconds (> 0).
    limits : AgvLimits

    Returns
    -------
    numpy.ndarray, same shape
        The command the robot can follow in one step.
    """
    dt = float(dt_s)
    if not np.isfinite(dt) or dt <= 0.0:
        raise ParameterError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    c, single = _rows("cmd", cmd, 2)
    p, _ = _rows("previous_cmd", previous_cmd, 2)
    if p.shape != c.shape:
        raise ParameterError(f"previous_cmd shape {p.shape} differs from cmd shape {c.shape}")
    out = apply_limits(c, p, dt, limits)
    return out[0] if single else out


def unicycle_command(desired_vxy, yaw_rad, previous_cmd, dt_s: float, limits: AgvLimits,
                     gains: UnicycleGains | None = None) -> np.ndarray:
    """Planar velocity request -> limited unicycle command (what to publish).

    Parameters
    ----------
    desired_vxy : array_like, shape (2,) or (N, 2)
        Requested (vx, vy) in the map frame, m/s (from the leader or follower law).
    yaw_rad : float or array_like, shape (N,)
        Current yaw(s) from odometry.
    previous_cmd : array_like, shape (2,) or (N, 2)
        Previous ``[v, omega]`` (odometry twist or last command).
    dt_s : float
        Control period (0.05 s at 20 Hz).
    limits : AgvLimits
        Velocity and acceleration limits.
    gains : UnicycleGains, optional
        Conversion (default ``UnicycleGains()``).

    Returns
    -------
    numpy.ndarray, shape (2,) or (N, 2)
        ``[v_mps, omega_radps]`` inside the limits.
    """
    g = UnicycleGains() if gains is None else gains
    one = _one_command(desired_vxy, yaw_rad, previous_cmd, dt_s, limits, g)
    if one is not None:
        return one
    raw = planar_to_unicycle(desired_vxy, yaw_rad, g)
    if g.scale_saturation:
        raw = scale_into_box(raw, limits)
    return limit_command(raw, previous_cmd, dt_s, limits)


def _one_command(desired_vxy, yaw_rad, previous_cmd, dt_s: float, limits: AgvLimits,
                 g: UnicycleGains) -> np.ndarray | None:
    """:func:`unicycle_command` of one robot in ``"lookahead"`` mode, in Python
    floats (the same operations in the same order as the array functions, so
    the same values; about a tenth of their numpy calls, which dominate for
    one robot); None for anything else (N robots, the other mode, a shape or a
    value the array functions must reject with their own message)."""
    if g.mode != "lookahead" or not (np.ndim(desired_vxy) == 1 and np.ndim(previous_cmd) == 1
                                     and np.ndim(yaw_rad) == 0):
        return None
    if len(desired_vxy) != 2 or len(previous_cmd) != 2:
        return None
    ux, uy = float(desired_vxy[0]), float(desired_vxy[1])
    pv, pw = float(previous_cmd[0]), float(previous_cmd[1])
    yaw, dt = float(yaw_rad), float(dt_s)
    if not all(math.isfinite(x) for x in (ux, uy, pv, pw, yaw, dt)) or dt <= 0.0:
        return None
    c, s = float(np.cos(yaw)), float(np.sin(yaw))  # numpy's, as the array path (libm's may differ in the last bit)
    v = c * ux + s * uy
    w = (-s * ux + c * uy) / g.lookahead_b_m
    lim = limits
    if g.scale_saturation:  # scale_into_box
        fv = lim.max_v_mps / v if v > lim.max_v_mps else (lim.min_v_mps / v if v < lim.min_v_mps else 1.0)
        fw = lim.max_omega_radps / abs(w) if abs(w) > lim.max_omega_radps else 1.0
        f = min(fv, fw)
        if v < lim.min_v_mps:
            v, w = lim.min_v_mps, min(max(w, -lim.max_omega_radps), lim.max_omega_radps)
        else:
            v, w = v * f, w * f
    # apply_limits: the velocity box, then one step's change
    bv = min(max(v, lim.min_v_mps), lim.max_v_mps)
    bw = min(max(w, -lim.max_omega_radps), lim.max_omega_radps)
    dv, dw = lim.max_accel_mps2 * dt, lim.max_alpha_radps2 * dt
    return np.array([pv + min(max(bv - pv, -dv), dv), pw + min(max(bw - pw, -dw), dw)])


def scale_into_box(cmd, limits: AgvLimits) -> np.ndarray:
    """Scale each ``[v, omega]`` row by the one factor (<= 1) that brings it
    inside the velocity box ``[min_v, max_v] x [-max_omega, max_omega]``
    (its direction in the (v, omega) plane is kept), except a row below the
    reverse limit: ``v = min_v`` and omega clipped to the box on its own."""
    c, single = _rows("cmd", cmd, 2)
    v, w = c[:, 0], c[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        fv = np.where(v > limits.max_v_mps, limits.max_v_mps / v,
                      np.where(v < limits.min_v_mps, limits.min_v_mps / v, 1.0))
        fw = np.where(np.abs(w) > limits.max_omega_radps, limits.max_omega_radps / np.abs(w), 1.0)
    out = c * np.minimum(fv, fw)[:, None]
    # a request behind the AGV beyond its reverse limit: reverse at the limit and
    # turn round at up to the full yaw rate (scaled as a whole, the turn would
    # shrink with the small reverse limit and the AGV would creep backwards)
    back = v < limits.min_v_mps
    out[back, 0] = limits.min_v_mps
    out[back, 1] = np.clip(w[back], -limits.max_omega_radps, limits.max_omega_radps)
    return out[0] if single else out
