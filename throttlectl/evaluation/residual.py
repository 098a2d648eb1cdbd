"""Residual vibration: how far the seat moves from a strategy-independent reference response.

The peak-to-peak of the first oscillation (:mod:`throttlectl.evaluation.shape`) is the book's
measure, but it sees one swing and nothing of the lag a filter adds. The *residual* scores judge
the whole answer to a pedal event against what an ideal car would do, continuously in every
design parameter, and are the default objective of ``tune``, ``pareto`` and ``schedule``.

Reference response
------------------
A **rigid** car (no driveline compliance: no shuffle) with an **ideal engine** that delivers the
driver's demanded torque at once. Its vehicle acceleration is the rigid-body path of the plant
(:class:`~throttlectl.evaluation.demand.RigidBodyPath`, Newton's law on the whole driveline):

    a_ref,vehicle(t) = g_e M_demand(t) + g_r M_road(t)                          [m/s^2]

with ``M_demand`` the record's ``torque_demand_Nm`` (the pedal map's, the same for every strategy)
and ``M_road`` its ``drag_torque_Nm`` (road load on the engine shaft). It is passed through the
same seat model as the vehicle's own acceleration
(:func:`~throttlectl.evaluation.seat.seat_accelerations`), giving ``a_ref,seat`` and
``a_ref,back``. A strategy that shuffles deviates from it by the shuffle; one that lags deviates
by the part of the step not yet delivered: both count.

Deviation and window
--------------------
For an event at ``t_e`` whose window runs to the next event (or the end of the record) ``t_stop``:

    d(t) = [a_seat(t) - abar_seat] - [a_ref,seat(t) - abar_ref],      t_e <= t < t_stop

where ``abar`` is the mean of the (unfiltered) signal over the
:data:`~throttlectl.evaluation.demand.PRE_EVENT_WINDOW_S` = 0.1 s before the event (its first
sample for an event at the start of the record), subtracted from seat and reference alike so that
a constant offset between them does not count. ``d`` is frequency weighted (ISO 2631-1 Wd for the
seat attachment, Wc for the seat back; :func:`~throttlectl.evaluation.comfort.weighted_signal`)
with the filter at rest at ``t_e`` (``d`` taken as 0 before the event), and

    residual r.m.s. = sqrt( (1/N) sum_{t_e <= t_k < t_stop} d_w(t_k)^2 )        [m/s^2]
    residual VDV    = ( sum_{t_e <= t_k < t_stop} d_w(t_k)^4 dt )^(1/4)         [m/s^1.75]

The weighted deviation is a linear, time-invariant function of the record, so both are
continuous in every design parameter (no threshold, no extremum search). The ISO multiplying
factors k are not applied.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from throttlectl.evaluation.comfort import check_uniform_sampling, weighted_signal
from throttlectl.evaluation.demand import PRE_EVENT_WINDOW_S, RigidBodyPath

__all__ = ["RESIDUAL_KEYS", "event_residual", "reference_vehicle_accel", "residual_scores"]

#: Score keys per event (``tip-in``, ``tip-out``) and measure.
RESIDUAL_KEYS = {
    "tip-in": {"wd_rms": "residual_wd_rms_mps2", "wd_vdv": "residual_vdv_mps175",
               "wc_rms": "residual_wc_rms_mps2"},
    "tip-out": {"wd_rms": "residual_wd_rms_tip_out_mps2", "wd_vdv": "residual_vdv_tip_out_mps175",
                "wc_rms": "residual_wc_rms_tip_out_mps2"},
}


def reference_vehicle_accel(path: RigidBodyPath, demand_Nm, road_load_Nm) -> np.ndarray:
    """``a_ref,vehicle(t) = g_e M_demand(t) + g_r M_road(t)`` [m/s^2] (module docstring)."""
    return path.acceleration(np.asarray(demand_Nm, dtype=float),
                             np.asarray(road_load_Nm, dtype=float))


def _pre_event_level(t: np.ndarray, a: np.ndarray, t_event_s: float) -> float:
    window = (t >= t_event_s - PRE_EVENT_WINDOW_S) & (t < t_event_s)
    return float(np.mean(a[window])) if window.any() else float(a[0])


def event_residual(t_s, accel_mps2, reference_mps2, t_event_s: float, t_stop_s: float,
                   weighting: str) -> tuple[float, float]:
    """Weighted r.m.s. [m/s^2] and VDV [m/s^1.75] of one event's deviation (module docstring).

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

    Returns
    -------
    (rms, vdv) : tuple of float
        NaN, NaN if the window holds fewer than two samples.
    """
    check_uniform_sampling(t_s, acceleration=accel_mps2, reference=reference_mps2)
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    ref = np.asarray(reference_mps2, dtype=float)
    last = t_stop_s >= t[-1]
    window = (t >= t_event_s) & ((t <= t_stop_s) if last else (t < t_stop_s))
    if np.count_nonzero(window) < 2:
        return math.nan, math.nan
    d = ((a[window] - _pre_event_level(t, a, t_event_s))
         - (ref[window] - _pre_event_level(t, ref, t_event_s)))
    # weighted_signal starts the filter in the steady state of its first sample: a leading 0
    # (the deviation before the event) starts it at rest; its own output is dropped.
    tw = np.concatenate([[t[window][0] - (t[1] - t[0])], t[window]])
    d_w = weighted_signal(tw, np.concatenate([[0.0], d]), weighting)[1:]
    dt = float(t[1] - t[0])
    return float(np.sqrt(np.mean(d_w**2))), float((np.sum(d_w**4) * dt) ** 0.25)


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
        out[keys["wd_rms"]], out[keys["wd_vdv"]] = event_residual(
            t_s, seat_mps2, ref_seat_mps2, start, stop, "Wd")
        out[keys["wc_rms"]], _ = event_residual(t_s, back_mps2, ref_back_mps2, start, stop, "Wc")
    return out
