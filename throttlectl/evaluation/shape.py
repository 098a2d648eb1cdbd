"""Shape measures of an acceleration response, from its prominent extrema.

The peak-to-peak of the first oscillation, the overshoot, the decay ratio and the oscillation
frequency of one event's phase (see :mod:`throttlectl.evaluation.scores` for the phases and the
25 Hz low-pass they are computed on). The p2p is read over the first period of the shuffle,
between crossings of the steady level (:func:`first_oscillation_p2p`); the others from extrema: local maxima/minima of prominence
>= :data:`PROMINENCE_MPS2` (absolute: the scores are in m/s^2 and a driveline response of
interest is far larger, while a relative threshold would drift with the step size), their time
and value refined by a parabola through the sample and its two neighbours.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

from throttlectl.errors import SimulationError
from throttlectl.evaluation.comfort import check_uniform_sampling

__all__ = ["P2P_RESOLUTION_MPS2", "P2P_WINDOW_PERIODS", "PROMINENCE_MPS2", "decay_ratio", "dominant_frequency_hz",
           "first_oscillation_p2p", "level_crossings", "overshoot", "p2p_with_resolution",
           "prominent_extrema"]

#: Minimum prominence of an extremum [m/s^2] (overshoot, decay ratio, frequency; not the p2p).
PROMINENCE_MPS2 = 1e-3
#: Smallest peak-to-peak the scores resolve [m/s^2]; smaller ones are reported as this bound.
P2P_RESOLUTION_MPS2 = 1e-3


def prominent_extrema(t_s, accel_mps2, kind: str,
                      prominence_mps2: float = PROMINENCE_MPS2) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and values [m/s^2] of the prominent local maxima or minima of a signal.

    Peaks by ``scipy.signal.find_peaks`` (end samples never count) with prominence
    >= ``prominence_mps2``; each refined by the vertex of the parabola through the peak
    sample and its neighbours (``delta = (y0 - y2) / (2 (y0 - 2 y1 + y2))`` samples,
    value ``y1 - (y0 - y2) delta / 4``).

    Parameters
    ----------
    kind : {"max", "min"}
    """
    if kind not in ("max", "min"):
        raise SimulationError(f"kind must be 'max' or 'min', got {kind!r}")
    dt = check_uniform_sampling(t_s, acceleration=accel_mps2)
    t = np.asarray(t_s, dtype=float)
    sign = 1.0 if kind == "max" else -1.0
    y = sign * np.asarray(accel_mps2, dtype=float)
    idx, _ = scipy.signal.find_peaks(y, prominence=prominence_mps2)
    y0, y1, y2 = y[idx - 1], y[idx], y[idx + 1]
    curvature = y0 - 2.0 * y1 + y2
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(curvature != 0.0, 0.5 * (y0 - y2) / curvature, 0.0)
    return t[idx] + delta * dt, sign * (y1 - 0.25 * (y0 - y2) * delta)


def level_crossings(t_s, accel_mps2, level: float) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] at which a signal crosses ``level``, linearly interpolated, and the direction
    of each crossing (+1 upwards, -1 downwards).

    A crossing lies between samples ``k-1`` and ``k`` when ``a - level`` changes from < 0 to
    >= 0 (upwards) or from >= 0 to < 0 (downwards).
    """
    t = np.asarray(t_s, dtype=float)
    d = np.asarray(accel_mps2, dtype=float) - level
    above = d >= 0.0
    k = np.flatnonzero(above[1:] != above[:-1]) + 1
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(d[k] != d[k - 1], -d[k - 1] / (d[k] - d[k - 1]), 1.0)
    return t[k - 1] + frac * (t[k] - t[k - 1]), np.where(above[k], 1.0, -1.0)


#: The p2p window spans at most this many periods of the plant's first mode: the drive and coast
#: stages of a driveline with backlash differ in frequency (5.66 vs 4.30 Hz on
#: ``genta_ex31_1_nonlinear``: 1.32 periods of the linear mode), so one period would cut the coast
#: swing short, while no bound lets a slow drift after a well-damped response count.
P2P_WINDOW_PERIODS = 1.5


def first_oscillation_p2p(t_s, accel_mps2, level_steady: float, direction: float,
                          period_s: float | None = None) -> float:
    """Peak-to-peak [m/s^2] of the first oscillation of an event's phase (raw, unbounded below).

    The first period of the shuffle, as Genta & Morello read it off Fig. 31.1: from the first
    crossing of the steady level ``a_ss`` in the step's direction (upwards for a rising step) to
    the next crossing in the same direction, one full swing later; the p2p is ``max - min`` of the
    signal over that window (its end points are ``a_ss`` itself). The window ends at most
    :data:`P2P_WINDOW_PERIODS` x ``period_s`` after its start (if given), and without a second
    crossing at that bound or the end of the phase; a phase that never crosses ``a_ss`` is
    measured from its start. For a second-order step response this is the first peak minus the first trough,
    ``a_ss (M + M^2)`` with ``M`` the overshoot.

    Continuous in the signal (the window's ends move with the crossings), unlike a search for
    prominent extrema, which backlash rattles and a 1 mm/s^2 prominence floor fool. Small values
    are below what the score resolves: :func:`p2p_with_resolution`.

    Parameters
    ----------
    t_s, accel_mps2 : array_like
        The phase of the event (uniform time [s], low-passed acceleration [m/s^2]).
    level_steady : float
        ``a_ss`` [m/s^2].
    direction : float
        Sign of the step.
    period_s : float, optional
        Period of the plant's first mode [s] (``metadata["first_mode_hz"]`` of a run).
    """
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    if a.size < 2:
        return math.nan
    times, dirs = level_crossings(t, a, level_steady)
    ours = times[dirs == math.copysign(1.0, direction)]
    start = ours[0] if ours.size else t[0]
    stop = ours[1] if ours.size > 1 else t[-1]
    if period_s is not None and math.isfinite(period_s) and period_s > 0:
        stop = min(stop, start + P2P_WINDOW_PERIODS * period_s)
    inside = a[(t >= start) & (t <= stop)]
    values = np.concatenate([inside, [level_steady]]) if ours.size else inside
    return float(np.max(values) - np.min(values))


def p2p_with_resolution(p2p_mps2: float, resolution_mps2: float = P2P_RESOLUTION_MPS2) -> float:
    """The reported p2p: ``max(p2p, resolution)``.

    Below :data:`P2P_RESOLUTION_MPS2` the first oscillation is not resolved (the 25 Hz low-pass's
    pre-ringing, the driveline's numerical noise and backlash rattles are of that size); it is
    reported as the resolution itself, an upper bound that tables print as ``"< 0.001"``
    (:func:`throttlectl.evaluation.scores.format_score`) and ``Scores.below_resolution`` lists.
    Never 0, and continuous: a p2p falling to the resolution stays there.
    """
    if not math.isfinite(p2p_mps2):
        return p2p_mps2
    return float(max(p2p_mps2, resolution_mps2))


def overshoot(t_s, accel_mps2, level_before: float, level_steady: float) -> float:
    """Overshoot [-]: ``(a_extreme - a_ss) / (a_ss - a_0)``, at least 0.

    ``a_extreme`` is the largest excursion of the phase in the step's direction (maximum for
    a rising step), ``a_ss`` the steady and ``a_0`` the pre-event level. For a second-order
    step response this is ``exp(-pi zeta / sqrt(1 - zeta^2))``. NaN if ``a_ss == a_0``.
    """
    step = level_steady - level_before
    if step == 0.0:
        return math.nan
    sign = math.copysign(1.0, step)
    _, a_vertex = prominent_extrema(t_s, accel_mps2, "max" if step > 0 else "min")
    # A refined vertex lies between samples, slightly beyond the largest sampled value.
    candidates = np.concatenate([sign * np.asarray(accel_mps2, dtype=float), sign * a_vertex])
    extreme = sign * np.max(candidates)
    return float(max(0.0, (extreme - level_steady) / step))


def decay_ratio(t_s, accel_mps2, level_steady: float, direction: float) -> float:
    """Decay ratio [-]: ``(a_p2 - a_ss) / (a_p1 - a_ss)`` of two successive peaks of the same
    sign: the first two prominent extrema in the step's direction (maxima for a rising step), both
    beyond ``a_ss`` in that direction, with a prominent extremum of the other kind between them.

    For a second-order step response this is ``exp(-2 pi zeta / sqrt(1 - zeta^2))``. NaN
    otherwise (fewer than two such peaks, or one of them short of ``a_ss``): never negative.
    """
    first, other = ("max", "min") if direction > 0 else ("min", "max")
    t_pk, a_pk = prominent_extrema(t_s, accel_mps2, first)
    if a_pk.size < 2:
        return math.nan
    sign = math.copysign(1.0, direction)
    e1, e2 = sign * (a_pk[0] - level_steady), sign * (a_pk[1] - level_steady)
    if not (e1 > 0.0 and e2 > 0.0):
        return math.nan
    t_other, _ = prominent_extrema(t_s, accel_mps2, other)
    if not np.any((t_other > t_pk[0]) & (t_other < t_pk[1])):
        return math.nan
    return float(e2 / e1)


def dominant_frequency_hz(t_s, accel_mps2) -> float:
    """Oscillation frequency [Hz] from the spacing of successive prominent extrema.

    With the ``n`` maxima and minima of the phase in time order, successive ones are half a
    period apart: ``f = (n - 1) / (2 (t_last - t_first))``. For a damped second-order
    response the extrema are exactly ``pi / omega_d`` apart, so this gives ``omega_d / 2 pi``.
    NaN if fewer than two extrema.
    """
    t_max, _ = prominent_extrema(t_s, accel_mps2, "max")
    t_min, _ = prominent_extrema(t_s, accel_mps2, "min")
    times = np.sort(np.concatenate([t_max, t_min]))
    if times.size < 2:
        return math.nan
    return float((times.size - 1) / (2.0 * (times[-1] - times[0])))
