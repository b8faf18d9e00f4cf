"""Figures of a formation run, one definition for the demo, the offline
runner and every benchmark.

* **Formation error** of a follower at a step: its distance from its slot
  position for the leader's actual pose
  (:func:`formation_control.arrival.desired_positions`).
* **Oscillation** (:func:`oscillation_m`): the part of the error vector
  faster than ``cutoff_hz`` (0.3 Hz): each component, mirrored at its end
  (so the window wraps without a jump), high-pass filtered by zeroing its
  Fourier coefficients below the cutoff; per
  follower ``2 sqrt(2)`` times the RMS of that residual's magnitude (the
  peak-to-peak amplitude of a sine with that RMS), and the largest over the
  followers. A follower that weaves by
  +-0.25 m at 0.7 Hz scores about 0.5 m; a smooth lag at a corner (slower
  than 0.3 Hz) scores little.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["OSCILLATION_CUTOFF_HZ", "error_figures", "oscillation_m"]

OSCILLATION_CUTOFF_HZ = 0.3


def oscillation_m(t: ArrayLike, error_xy: ArrayLike, cutoff_hz: float = OSCILLATION_CUTOFF_HZ) -> float:
    """The oscillation figure (see the module docstring).

    Parameters
    ----------
    t : array_like, shape (T,)
        Sim times, evenly spaced.
    error_xy : array_like, shape (T, F, 2)
        Every follower's error vector (position minus slot position).
    cutoff_hz : float, optional

    Returns
    -------
    float
        Metres; 0 for fewer samples than one averaging window.
    """
    tt = np.asarray(t, dtype=float)
    e = np.asarray(error_xy, dtype=float)
    if tt.size < 3 or e.ndim != 3 or e.shape[1] == 0:
        return 0.0
    dt = float(np.median(np.diff(tt)))
    n = e.shape[0]
    if n * dt * cutoff_hz < 1.0:  # shorter than one period of the cutoff
        return 0.0
    freq = np.fft.rfftfreq(2 * n, dt)
    worst = 0.0
    for f in range(e.shape[1]):
        res = []
        for c in range(2):
            x = e[:, f, c]
            spec = np.fft.rfft(np.concatenate([x, x[::-1]]))  # mirrored: no jump where the window wraps
            spec[freq < cutoff_hz] = 0.0
            res.append(np.fft.irfft(spec, 2 * n)[:n])
        r = np.hypot(res[0], res[1])
        worst = max(worst, 2.0 * math.sqrt(2.0) * float(np.sqrt(np.mean(r ** 2))))
    return worst


def error_figures(t: ArrayLike, positions: ArrayLike, desired: ArrayLike,
                  leader_index: int | Sequence[int]) -> dict[str, float]:
    """RMS, max and oscillation of the followers' formation error.

    Parameters
    ----------
    t : array_like, shape (T,)
    positions : array_like, shape (T, N, 2) or (T, N, 3)
    desired : array_like, shape (T, N, 2)
    leader_index : int or sequence of int
        The leader (or, with several formations, every leader): not a follower.

    Returns
    -------
    dict
        ``rms_m``, ``max_m``, ``oscillation_m`` (nan without followers or samples).
    """
    p = np.asarray(positions, dtype=float)[..., :2]
    d = np.asarray(desired, dtype=float)
    leaders = {leader_index} if isinstance(leader_index, (int, np.integer)) else set(leader_index)
    keep = [i for i in range(p.shape[1]) if i not in leaders]
    if p.shape[0] == 0 or not keep:
        return {"rms_m": math.nan, "max_m": math.nan, "oscillation_m": math.nan}
    e = p[:, keep] - d[:, keep]
    n = np.hypot(e[..., 0], e[..., 1])
    return {"rms_m": float(np.sqrt(np.mean(n ** 2))), "max_m": float(n.max()),
            "oscillation_m": oscillation_m(t, e)}
