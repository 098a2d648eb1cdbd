"""Residual vibration: how far the seat moves from a strategy-independent reference response.

The peak-to-peak of the first oscillation (:mod:`throttlectl.evaluation.shape`) is the book's
measure, but it sees one swing and nothing of the lag a filter adds. The *residual* scores judge
the whole answer to a pedal event against what an ideal car would do, continuously in every
design parameter, and are the default objective of ``tune``, ``pareto`` and ``schedule``.

Reference response
------------------
A **rigid** car (no driveline compliance: no shuffle) whose engine answers the driver's demanded
torque through the plant's own **air path** (its transport delay ``D_a`` and manifold lag
``tau_a`` at the operating point, from the record's ``simulated_torque_path``; both 0 for an ideal
torque path). Its vehicle acceleration is the rigid-body path of the plant
(:class:`~throttlectl.evaluation.demand.RigidBodyPath`, Newton's law on the whole driveline):

    M_ref(t) = M_demand(t - D_a) through 1 / (tau_a s + 1)                    [N m]
    a_ref,vehicle(t) = g_e M_ref(t) + g_r M_road(t)                          [m/s^2]

with ``M_demand`` the record's ``torque_demand_Nm`` (the pedal map's, the same for every strategy)
and ``M_road`` its ``drag_torque_Nm`` (road load on the engine shaft). It is passed through the
same seat model as the vehicle's own acceleration
(:func:`~throttlectl.evaluation.seat.seat_accelerations`), giving ``a_ref,seat`` and
``a_ref,back``. A strategy that shuffles deviates from it by the shuffle; one that lags behind
what the engine itself allows deviates by the part of the step not yet delivered: both count,
while the engine's own delay and lag, which no strategy on that engine escapes, do not. (Against
an instantaneous reference the SI engine's ~110 ms of delay and lag were most of every
strategy's deviation, and ``none`` scored best: the score measured the engine, not the
strategy.) A strategy using a fast path (spark retard, e-machine) may lead the reference; that
deviation counts too.

Deviation, alignment and window
-------------------------------
For an event at ``t_e`` whose window runs to the next event (or the end of the record) ``t_stop``,
with both signals taken relative to their level before the event and as 0 before it,

    x(t) = a_seat(t) - abar_seat,   x_ref(t) = a_ref,seat(t) - abar_ref,        t >= t_e

(``abar``: the mean of the unfiltered signal over the
:data:`~throttlectl.evaluation.demand.PRE_EVENT_WINDOW_S` = 0.1 s before the event, its first
sample for an event at the start of the record; a constant offset between them does not count),
the deviation is taken against the reference **delayed** by ``delta``,

    d_delta(t) = x(t) - x_ref(t - delta),                                       t_e <= t < t_stop

frequency weighted (ISO 2631-1 Wd for the seat attachment, Wc for the seat back;
:func:`~throttlectl.evaluation.comfort.weighted_signal`) with the filter at rest at ``t_e``,
and each measure minimised over ``delta``, a whole number of samples in ``0 .. MAX_ALIGNMENT_S``:

    residual r.m.s. = min_delta sqrt( (1/N) sum_{t_e <= t_k < t_stop} d_w(t_k)^2 )   [m/s^2]
    residual VDV    = min_delta ( sum_{t_e <= t_k < t_stop} d_w(t_k)^4 dt )^(1/4)    [m/s^1.75]

Why the alignment: the residual is to say how much the answer *shakes*, and the response time
already says how late it comes. Against the undelayed reference a shaper's half-period of lag
counted as deviation and outweighed the shuffle it removes (Wd weights 5.7 Hz by about 0.35 and
the lag's slow content fully): on ``genta_ex31_1_si`` ``none`` (p2p 0.69 m/s^2) scored better
than ``zv_auto`` (p2p < 0.001 m/s^2), and a tuner on that objective made its filters as narrow as
allowed. A strategy that only delays the engine's own answer scores 0; one that softens it
(a low-pass) still deviates by the change of shape.

The weighted deviation for a fixed delay is a linear, time-invariant function of the record,
and the minimum of finitely many continuous functions is continuous, so both scores are
continuous in every design parameter (no threshold, no extremum search). The ISO multiplying
factors k are not applied.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import scipy.fft
import scipy.signal

from throttlectl.evaluation.comfort import check_uniform_sampling, weighted_signal
from throttlectl.evaluation.demand import PRE_EVENT_WINDOW_S, RigidBodyPath

__all__ = ["MAX_ALIGNMENT_S", "RESIDUAL_KEYS", "air_path_torque", "event_residual", "reference_vehicle_accel", "residual_scores"]

#: Score keys per event (``tip-in``, ``tip-out``) and measure.
RESIDUAL_KEYS = {
    "tip-in": {"wd_rms": "residual_wd_rms_mps2", "wd_vdv": "residual_vdv_mps175",
               "wc_rms": "residual_wc_rms_mps2"},
    "tip-out": {"wd_rms": "residual_wd_rms_tip_out_mps2", "wd_vdv": "residual_vdv_tip_out_mps175",
                "wc_rms": "residual_wc_rms_tip_out_mps2"},
}


def air_path_torque(t_s, demand_Nm, delay_s: float = 0.0,
                    time_constant_s: float = 0.0) -> np.ndarray:
    """The demand as the air path delivers it: delayed by ``delay_s`` and lagged by
    ``1 / (time_constant_s s + 1)`` [N m], starting in steady state.

    The delay interpolates the demand linearly at ``t - delay_s`` (its first value before the
    record); the lag is the exact discretisation of the first-order system for an input held over
    each sample interval, ``y[k+1] = e^(-h/tau) y[k] + (1 - e^(-h/tau)) u[k]``.
    """
    t = np.asarray(t_s, dtype=float)
    u = np.asarray(demand_Nm, dtype=float)
    if delay_s > 0:
        u = np.interp(t - delay_s, t, u, left=u[0])
    if time_constant_s <= 0 or t.size < 2:
        return u
    a = math.exp(-(t[1] - t[0]) / time_constant_s)
    num, den = [0.0, 1.0 - a], [1.0, -a]
    y, _ = scipy.signal.lfilter(num, den, u, zi=scipy.signal.lfilter_zi(num, den) * u[0])
    return y


def reference_vehicle_accel(path: RigidBodyPath, demand_Nm, road_load_Nm, t_s=None,
                            torque_path: Mapping | None = None) -> np.ndarray:
    """``a_ref,vehicle(t) = g_e M_ref(t) + g_r M_road(t)`` [m/s^2] (module docstring).

    ``torque_path``: the record of the simulated torque path
    (:meth:`~throttlectl.plant.torque_path.TorquePath.to_dict`); its air path's ``delay_s`` and
    ``time_constant_s`` shape ``M_ref`` (:func:`air_path_torque`, on the time vector ``t_s``).
    None, or an ideal path: ``M_ref = M_demand``.
    """
    demand = np.asarray(demand_Nm, dtype=float)
    if torque_path and t_s is not None:
        demand = air_path_torque(t_s, demand, float(torque_path.get("delay_s") or 0.0),
                                 float(torque_path.get("time_constant_s") or 0.0))
    return path.acceleration(demand, np.asarray(road_load_Nm, dtype=float))


def _pre_event_level(t: np.ndarray, a: np.ndarray, t_event_s: float) -> float:
    window = (t >= t_event_s - PRE_EVENT_WINDOW_S) & (t < t_event_s)
    return float(np.mean(a[window])) if window.any() else float(a[0])


#: Longest delay [s] by which the reference may be shifted to match the response (the residual
#: is the shape's deviation; the lag is the response time's): longer than any strategy's lag
#: worth calling a response (a ZV shaper at 1 Hz adds 0.5 s).
MAX_ALIGNMENT_S = 0.5


def _at_rest_after(t: np.ndarray, a: np.ndarray, t_event_s: float,
                   window: np.ndarray) -> np.ndarray:
    """``a`` minus its pre-event level, over ``window``, as a signal that is 0 before it."""
    return a[window] - _pre_event_level(t, a, t_event_s)


def _weighted_at_rest(t_window: np.ndarray, x: np.ndarray, weighting: str) -> np.ndarray:
    # weighted_signal starts the filter in the steady state of its first sample: a leading 0
    # (the signal before the event) starts it at rest; its own output is dropped.
    dt = t_window[1] - t_window[0]
    tw = np.concatenate([[t_window[0] - dt], t_window])
    return weighted_signal(tw, np.concatenate([[0.0], x]), weighting)[1:]


def event_residual(t_s, accel_mps2, reference_mps2, t_event_s: float, t_stop_s: float,
                   weighting: str, max_alignment_s: float = MAX_ALIGNMENT_S,
                   shift_samples: int | None = None) -> tuple[float, float, int]:
    """Weighted r.m.s. [m/s^2] and VDV [m/s^1.75] of one event's deviation (module docstring),
    against the reference delayed by the whole number of samples that minimises the r.m.s.

    Parameters
    ----------
    t_s : array_like
        Uniform time vector [s], at least 400 Hz.
    accel_mps2, reference_mps2 : array_like
        The acceleration judged and its reference response at the same point [m/s^2].
    t_event_s, t_stop_s : float
        The event and the end of its window [s] (``t_stop_s`` excluded unless it is the end of
        the record).
    weighting : str
        ``"Wd"`` (seat attachment, x axis) or ``"Wc"`` (seat back).
    max_alignment_s : float
        Longest delay of the reference searched [s] (0: no alignment).
    shift_samples : int, optional
        Use this delay [samples] for both measures instead of searching them.

    Returns
    -------
    (rms, vdv, shift) : tuple
        NaN, NaN, 0 if the window holds fewer than two samples; ``shift`` is the reference's
        delay [samples] of the r.m.s. (each measure is minimised over the delay on its own: the
        VDV at the r.m.s.'s delay would jump where that delay jumps from one local minimum to
        another).
    """
    check_uniform_sampling(t_s, acceleration=accel_mps2, reference=reference_mps2)
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    ref = np.asarray(reference_mps2, dtype=float)
    last = t_stop_s >= t[-1]
    window = (t >= t_event_s) & ((t <= t_stop_s) if last else (t < t_stop_s))
    n = int(np.count_nonzero(window))
    if n < 2:
        return math.nan, math.nan, 0
    dt = float(t[1] - t[0])
    t_w = t[window]
    # Weighting is linear and time-invariant and both signals are at rest before the event, so
    # the weighted deviation from the delayed reference is the difference of the weighted
    # signals with the weighted reference delayed.
    a_w = _weighted_at_rest(t_w, _at_rest_after(t, a, t_event_s, window), weighting)
    r_w = _weighted_at_rest(t_w, _at_rest_after(t, ref, t_event_s, window), weighting)
    if shift_samples is None:
        most = min(int(round(max_alignment_s / dt)), n - 1)
        shift = _best_delay(a_w, r_w, most, 2)
        shift_4 = _best_delay(a_w, r_w, most, 4)
    else:
        shift = shift_4 = int(shift_samples)
    rms = float(np.sqrt(np.mean(_deviation(a_w, r_w, shift) ** 2)))
    vdv = float((np.sum(_deviation(a_w, r_w, shift_4) ** 4) * dt) ** 0.25)
    return rms, vdv, shift


def _deviation(a_w: np.ndarray, r_w: np.ndarray, shift: int) -> np.ndarray:
    return a_w - np.concatenate([np.zeros(shift), r_w[:r_w.size - shift]])


def _best_delay(a_w: np.ndarray, r_w: np.ndarray, most: int, power: int) -> int:
    """The delay ``j`` in ``0 .. most`` [samples] minimising ``sum_k (a_w[k] - r_w[k-j])^power``
    (power 2 or 4), from correlations: the binomial expansion turns every delay's sum into
    correlations of powers of the two signals (one FFT-sized product each, not one pass per
    delay). The chosen delay's own sum is then computed directly by the caller.

    The costs of every delay come from one FFT product (all the correlations of the expansion
    in one spectrum). Where :func:`scipy.signal.correlate` correlates directly (its choice for
    these lengths), the delays whose FFT cost lies within the FFT's rounding bound of the
    smallest are re-evaluated exactly as the direct correlation sums them (one dot product of
    the overlapping segments each, bit for bit), and the first smallest is returned: the delay
    of the direct correlation, at a fraction of its cost (it computes all ``2 n - 1`` lags).
    """
    n = a_w.size
    if power == 2:
        terms = ((-2.0, a_w, r_w),)
        y_tail = r_w**2
    else:
        terms = ((-4.0, a_w**3, r_w), (6.0, a_w**2, r_w**2), (-4.0, a_w, r_w**3))
        y_tail = r_w**4
    tails = np.cumsum(y_tail)[::-1][:most + 1]   # sum_{k < n-j} y[k], j = 0..most
    if scipy.signal.choose_conv_method(a_w, r_w[::-1], mode="full") != "direct":
        return _best_delay_correlate(terms, tails, n, most)
    size = scipy.fft.next_fast_len(2 * n - 1, real=True)
    spectrum = 0.0
    bound = float(np.max(np.abs(tails)))
    for coef, x, y in terms:
        spectrum = spectrum + coef * scipy.fft.rfft(x, size) * np.conj(scipy.fft.rfft(y, size))
        bound += abs(coef) * math.sqrt(float(np.dot(x, x)) * float(np.dot(y, y)))
    cost = scipy.fft.irfft(spectrum, size)[:most + 1] + tails
    # FFT rounding is ~eps log2(size) of the terms' magnitude; 1e-10 of it is far above that.
    near = np.flatnonzero(cost <= cost.min() + 1e-10 * bound)
    exact = [_exact_cost(terms, tails, n, int(j)) for j in near]
    return int(near[int(np.argmin(exact))])


def _exact_cost(terms, tails, n: int, j: int) -> float:
    """The cost of delay ``j`` as :func:`_best_delay_correlate` computes it: each correlation
    the dot product of the overlapping segments (how the direct correlation sums lag ``j``),
    combined in the same order."""
    total = None
    for coef, x, y in terms:
        term = coef * np.dot(x[j:], y[:n - j])
        total = term if total is None else total + term
    return float(total + tails[j])


def _best_delay_correlate(terms, tails, n: int, most: int) -> int:
    """The delay from :func:`scipy.signal.correlate` of every term (its FFT for long windows)."""
    total = None
    for coef, x, y in terms:
        term = coef * scipy.signal.correlate(x, y, mode="full")[n - 1:n + most]
        total = term if total is None else total + term
    return int(np.argmin(total + tails))


def residual_scores(t_s, seat_mps2, back_mps2, ref_seat_mps2, ref_back_mps2,
                    windows: Sequence[tuple[str, float, float]]) -> dict[str, float]:
    """Residual scores of every event window.

    Parameters
    ----------
    t_s, seat_mps2, back_mps2 : array_like
        Time [s] and the seat attachment and seat back accelerations [m/s^2].
    ref_seat_mps2, ref_back_mps2 : array_like
        The reference response at the same points [m/s^2] (module docstring).
    windows : sequence of (label, t_event_s, t_stop_s)
        ``label`` ``"tip-in"`` or ``"tip-out"``.

    Returns
    -------
    dict
        For each window the keys of :data:`RESIDUAL_KEYS` [label]: Wd r.m.s. and VDV of the seat
        attachment, Wc r.m.s. of the seat back.
    """
    out = {}
    for label, start, stop in windows:
        keys = RESIDUAL_KEYS[label]
        out[keys["wd_rms"]], out[keys["wd_vdv"]], _ = event_residual(
            t_s, seat_mps2, ref_seat_mps2, start, stop, "Wd")
        out[keys["wc_rms"]], _, _ = event_residual(t_s, back_mps2, ref_back_mps2, start, stop,
                                                   "Wc")
    return out
