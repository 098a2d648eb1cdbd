"""Shape measures of an acceleration response: the first swing, and measures from its extrema.

The peak-to-peak of the first oscillation, the overshoot, the decay ratio and the oscillation
frequency of one event's phase (see :mod:`throttlectl.evaluation.scores` for the phases and the
25 Hz low-pass they are computed on), and the phase itself (:func:`event_phase`). The p2p is the
largest swing against the step within the first shuffle period (:func:`first_oscillation_p2p`);
the others are read from extrema: local maxima/minima of prominence >= :data:`PROMINENCE_MPS2`
(absolute: the scores are in m/s^2 and a driveline response of interest is far larger, while a
relative threshold would drift with the step size), their time and value refined by a parabola
through the sample and its two neighbours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from throttlectl.errors import SimulationError
from throttlectl.evaluation.comfort import check_uniform_sampling
from throttlectl.evaluation.lowpass import LOOKAHEAD_GUARD_S

__all__ = ["EventPhase", "PRE_EVENT_WINDOW_S", "P2P_RESOLUTION_MPS2", "P2P_SETTLE_FRACTION",
           "P2P_WINDOW_PERIODS", "PROMINENCE_MPS2", "decay_ratio", "dominant_frequency_hz",
           "event_phase", "first_oscillation_p2p", "overshoot", "p2p_with_resolution",
           "prominent_extrema"]

#: Averaging window of the level before an event [s].
PRE_EVENT_WINDOW_S = 0.1
#: Minimum prominence of an extremum [m/s^2] (overshoot, decay ratio, frequency; not the p2p).
PROMINENCE_MPS2 = 1e-3
#: Smallest peak-to-peak the scores resolve [m/s^2]; smaller ones are reported as this bound.
P2P_RESOLUTION_MPS2 = 1e-3


def _direction(level_before: float, level_after: float, default: float) -> float:
    step = level_after - level_before
    return math.copysign(1.0, step) if step != 0.0 else default


def _mean_over(t: np.ndarray, a: np.ndarray, start_s: float, stop_s: float,
               include_stop: bool) -> float:
    upper = t <= stop_s if include_stop else t < stop_s
    window = (t >= start_s) & upper
    return float(np.mean(a[window])) if np.any(window) else math.nan


@dataclass(frozen=True)
class EventPhase:
    """One event's phase of a low-passed signal, from where the signal has covered half its step.

    Attributes
    ----------
    t, a : ndarray
        Time [s] and signal [m/s^2] of the phase: from the first sample at which the signal has
        covered half of the step (``steady - before``) to the end of the phase, less
        :data:`~throttlectl.evaluation.lowpass.LOOKAHEAD_GUARD_S` before a next event.
    before : float
        Pre-event level: mean over :data:`PRE_EVENT_WINDOW_S` before the event (the first sample
        for an event at the start of the record) [m/s^2].
    steady : float
        Steady level: mean over the last ``steady_window_s`` of the phase [m/s^2].
    direction : float
        Sign of ``steady - before`` (+1 for a tip-in, -1 for a tip-out if they are equal).
    """

    t: np.ndarray
    a: np.ndarray
    before: float
    steady: float
    direction: float


def event_phase(t, lp, label: str, start: float, stop: float,
                steady_window_s: float) -> EventPhase:
    """The phase ``[start, stop)`` of event ``label`` (``"tip-in"``/``"tip-out"``) of the
    low-passed signal ``lp`` on the uniform grid ``t`` (:class:`EventPhase`)."""
    t_end = t[-1]
    last = stop == t_end
    search_stop = stop if last else stop - LOOKAHEAD_GUARD_S
    in_phase = (t >= start) & ((t <= stop) if last else (t < search_stop))
    t_ph, a_ph = t[in_phase], lp[in_phase]
    if start <= t[0]:
        before = float(lp[0])
    else:
        before = _mean_over(t, lp, start - PRE_EVENT_WINDOW_S, start, include_stop=False)
    steady = _mean_over(t, lp, stop - steady_window_s, stop, include_stop=last)
    direction = _direction(before, steady, 1.0 if label == "tip-in" else -1.0)
    # Shape scores start where the signal has covered half of the step: the zero-phase
    # 25 Hz filter rings slightly *before* a late rise (actuator delay, a shaper's first
    # impulse), and those wiggles at the old level are not the first oscillation.
    crossed = np.nonzero((a_ph - before) * direction >= 0.5 * abs(steady - before))[0]
    if crossed.size and abs(steady - before) > PROMINENCE_MPS2:
        t_ph, a_ph = t_ph[crossed[0]:], a_ph[crossed[0]:]
    return EventPhase(t_ph, a_ph, before, steady, direction)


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


#: The p2p window ends this many periods of the plant's first mode after the response has covered
#: 90 % of its step. A lightly damped second-order step response covers 90 % about T/5 after the
#: step and bottoms out in its first trough T/2 later; a slower rise (a torque path's lag, a
#: filter) only delays both. The coast stage of a driveline with backlash is slower than the
#: linear plant's first mode (4.30 vs 5.66 Hz on ``genta_ex31_1_nonlinear``: its first trough
#: comes 0.7 linear periods later). 1.5 periods hold the first swing in either case, and stop a
#: slow drift long after it from counting.
P2P_WINDOW_PERIODS = 1.5
#: The share of the step after which the p2p window's length is counted.
P2P_SETTLE_FRACTION = 0.9


def first_oscillation_p2p(t_s, accel_mps2, direction: float, period_s: float | None = None,
                          level_before: float | None = None,
                          level_steady: float | None = None) -> float:
    """Peak-to-peak [m/s^2] of the first oscillation of an event's phase (raw, unbounded below).

    The first swing of the shuffle as Genta & Morello read it off Fig. 31.1 (first peak minus
    the trough after it), measured as the largest *fall* of the signal within the window for a
    rising step (the largest rise for a falling one)::

        p2p = max over t1 <= t2 in W of  direction * (a(t1) - a(t2))

    so that the rise itself does not count. The window ``W`` starts where the phase starts (the
    scores start a phase where the signal has covered half its step) and ends
    :data:`P2P_WINDOW_PERIODS` x ``period_s`` after the signal first covers
    :data:`P2P_SETTLE_FRACTION` of its step ``level_steady - level_before`` (after the phase's
    start if it never does or the levels are not given); without ``period_s`` it is the whole
    phase. For a second-order step response this is ``a_ss (M + M^2)`` with ``M`` the overshoot;
    for a monotone response it is 0.

    Continuous in the signal (a supremum over a window whose ends move continuously), unlike a
    search for prominent extrema, which backlash rattles and a 1 mm/s^2 prominence floor fool,
    or a window between crossings of the steady level, which jumps when a peak grazes it. Small
    values are below what the score resolves: :func:`p2p_with_resolution`.

    Parameters
    ----------
    t_s, accel_mps2 : array_like
        The phase of the event (uniform time [s], low-passed acceleration [m/s^2]).
    direction : float
        Sign of the step.
    period_s : float, optional
        Period of the plant's first mode [s] (``metadata["first_mode_hz"]`` of a run).
    level_before, level_steady : float, optional
        Pre-event and steady levels [m/s^2] (:class:`EventPhase`).
    """
    t = np.asarray(t_s, dtype=float)
    sign = math.copysign(1.0, direction)
    a = sign * np.asarray(accel_mps2, dtype=float)
    if a.size < 2:
        return math.nan
    if period_s is not None and math.isfinite(period_s) and period_s > 0:
        t_from = t[0]
        if level_before is not None and level_steady is not None:
            target = sign * (level_before + P2P_SETTLE_FRACTION * (level_steady - level_before))
            reached = np.flatnonzero(a >= target)
            if reached.size:
                t_from = t[reached[0]]
        a = a[t <= t_from + P2P_WINDOW_PERIODS * period_s]
    return float(np.max(np.maximum.accumulate(a) - a))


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
