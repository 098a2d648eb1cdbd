"""Comfort scores of a simulated tip-in / tip-out manoeuvre: the assembly of every score.

:func:`score` is the scoring step of a run: from the passive record a simulation returns
(:class:`~throttlectl.evaluation.result.SimulationResult`) it computes the seat accelerations
and every score, and returns them as :class:`Scores`. Three families of scores are computed from
the seat accelerations of :func:`throttlectl.evaluation.seat.seat_accelerations`:

* ISO 2631-1:1997 measures (weighted r.m.s., VDV, MTVV) of the whole record on the unfiltered
  signals, with the weightings of :mod:`throttlectl.evaluation.comfort`;
* residual vibration per event (:mod:`throttlectl.evaluation.residual`): Wd r.m.s. and VDV of the
  seat's, Wc r.m.s. of the seat back's deviation from the strategy-independent reference response
  (a rigid car whose engine answers the demanded torque through the plant's own air path). Continuous in every design
  parameter; ``residual_wd_rms_mps2`` is the default objective of ``tune``, ``pareto`` and
  ``schedule``;
* shape measures (peak-to-peak of the first oscillation of seat and seat back, overshoot, decay
  ratio, oscillation frequency, response time, peak jerk) on the accelerations low-passed at
  25 Hz (:mod:`throttlectl.evaluation.lowpass`, :mod:`throttlectl.evaluation.shape`).

Conventions (all documented on the functions):

* The *phase* (window) of an event runs from the event to the next event or the end of the
  record; extrema are searched in it up to 2/fc = 0.08 s before the next event (the zero-phase
  filter's look-ahead, see ``LOOKAHEAD_GUARD_S``).
* Every event is scored under its own keys: a ``tip_in`` event under the tip-in keys, a
  ``tip_out`` event under the ``..._tip_out_...`` keys, whatever the manoeuvre (a pure tip-out
  leaves the tip-in keys NaN). Overshoot, decay ratio and response time are the tip-in's.
* Pre-event level: mean over the 0.1 s before the event (the first sample if the event is
  at the start of the record).
* Steady level: mean over the last ``steady_window_s`` of the phase.
* p2p below :data:`~throttlectl.evaluation.shape.P2P_RESOLUTION_MPS2` (1 mm/s^2) is reported as
  that bound (never 0); :attr:`Scores.below_resolution` lists such keys and :func:`format_score`
  prints them ``"< 0.001"``.
* The direction of an event is the sign of (steady level - pre-event level): a tip-in
  normally raises the acceleration, a tip-out lowers it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from throttlectl.errors import SimulationError
from throttlectl.evaluation.comfort import check_uniform_sampling, mtvv, vdv, weighted_signal
from throttlectl.evaluation.demand import (MIN_DEMANDED_CHANGE_MPS2, response_time,
                                           torque_path_dead_time)
from throttlectl.evaluation.lowpass import (FIG31_CUTOFF_HZ, LOOKAHEAD_GUARD_S, lowpass_fig31,
                                            peak_jerk)
from throttlectl.evaluation.residual import RESIDUAL_KEYS, residual_scores
from throttlectl.evaluation.shape import (P2P_RESOLUTION_MPS2, PRE_EVENT_WINDOW_S,
                                          PROMINENCE_MPS2, decay_ratio, dominant_frequency_hz,
                                          event_phase, first_oscillation_p2p, overshoot,
                                          p2p_with_resolution, prominent_extrema)

__all__ = [
    "FIG31_CUTOFF_HZ",
    "Scores",
    "LOOKAHEAD_GUARD_S",
    "P2P_KEYS",
    "P2P_RESOLUTION_MPS2",
    "PRE_EVENT_WINDOW_S",
    "PROMINENCE_MPS2",
    "SCORE_KEYS",
    "decay_ratio",
    "dominant_frequency_hz",
    "first_oscillation_p2p",
    "format_score",
    "lowpass_fig31",
    "overshoot",
    "peak_jerk",
    "prominent_extrema",
    "response_time",
    "score",
    "score_manoeuvre",
]

#: Peak-to-peak keys per event: (seat attachment, seat back).
P2P_BY_EVENT = {"tip-in": ("p2p_seat_accel_mps2", "p2p_seat_back_mps2"),
                "tip-out": ("p2p_seat_accel_tip_out_mps2", "p2p_seat_back_tip_out_mps2")}
#: Keys reported as :data:`P2P_RESOLUTION_MPS2` when below it.
P2P_KEYS = tuple(k for pair in P2P_BY_EVENT.values() for k in pair)
#: The pedal events scored, by the label of their manoeuvre phase.
EVENT_LABELS = {"tip_in": "tip-in", "tip_out": "tip-out"}

SCORE_KEYS = (
    "iso_wd_rms_mps2",
    "iso_wc_rms_mps2",
    "vdv_mps175",
    "mtvv_mps2",
    *RESIDUAL_KEYS["tip-in"].values(),
    *RESIDUAL_KEYS["tip-out"].values(),
    *P2P_KEYS,
    "peak_jerk_mps3",
    "overshoot",
    "decay_ratio",
    "tip_in_frequency_hz",
    "tip_out_frequency_hz",
    "response_time_s",
)


def format_score(key: str, value, digits: int = 4) -> str:
    """A score as tables print it: ``"n/a"`` for NaN/None, ``"< 0.001"`` for a p2p at its
    resolution bound (:data:`P2P_RESOLUTION_MPS2`), else ``digits`` significant digits."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if key in P2P_KEYS and value <= P2P_RESOLUTION_MPS2:
        return f"< {P2P_RESOLUTION_MPS2:g}"
    return f"{value:.{digits}g}"


def _check_events(t, t_tip_in_s, t_tip_out_s, steady_window_s,
                  dt) -> list[tuple[str, float, float]]:
    t_end = float(t[-1])

    def inside(x):
        return isinstance(x, (int, float)) and math.isfinite(x) and t[0] <= x < t_end

    if t_tip_in_s is None and t_tip_out_s is None:
        raise SimulationError("give t_tip_in_s, t_tip_out_s or both")
    for name, x in (("t_tip_in_s", t_tip_in_s), ("t_tip_out_s", t_tip_out_s)):
        if x is not None and not inside(x):
            raise SimulationError(
                f"{name} = {x!r} must lie inside the record [{t[0]:g}, {t_end:g}) s")
    if t_tip_in_s is not None and t_tip_out_s is not None and not t_tip_in_s < t_tip_out_s:
        raise SimulationError(
            f"t_tip_out_s = {t_tip_out_s!r} must lie after t_tip_in_s = {t_tip_in_s:g} s and "
            f"before the end of the record ({t_end:g} s)")
    if not (isinstance(steady_window_s, (int, float)) and math.isfinite(steady_window_s)
            and steady_window_s >= dt):
        raise SimulationError(
            f"steady_window_s = {steady_window_s!r} must be at least one sample interval ({dt:g} s)"
        )
    events = [(lab, x) for lab, x in (("tip-in", t_tip_in_s), ("tip-out", t_tip_out_s))
              if x is not None]
    phases = [(lab, x, events[i + 1][1] if i + 1 < len(events) else t_end)
              for i, (lab, x) in enumerate(events)]
    for label, start, stop in phases:
        if stop - start < steady_window_s:
            raise SimulationError(
                f"the {label} phase lasts {stop - start:g} s, shorter than "
                f"steady_window_s = {steady_window_s:g} s"
            )
    return phases


def score_manoeuvre(t_s, seat_accel_mps2, back_accel_mps2, t_tip_in_s: float | None,
                    t_tip_out_s: float | None = None,
                    steady_window_s: float = 0.4,
                    demanded_mps2: float | None = None,
                    reference: tuple | None = None,
                    dead_time_s: float = 0.0,
                    shuffle_period_s: float | None = None) -> dict[str, float]:
    """All comfort scores of a tip-in, a tip-in followed by a tip-out, or a tip-out.

    Parameters
    ----------
    t_s : array_like
        Uniform time vector [s], at least 400 Hz (ISO weightings, see
        :func:`throttlectl.evaluation.comfort.weighted_signal`).
    seat_accel_mps2 : array_like
        Longitudinal acceleration at the seat attachment [m/s^2].
    back_accel_mps2 : array_like
        Longitudinal acceleration at the seat back [m/s^2].
    t_tip_in_s : float or None
        Time of the pedal tip-in step [s], inside the record; None for a pure tip-out.
    t_tip_out_s : float or None
        Time of the tip-out [s], after the tip-in and inside the record; None if none.
    steady_window_s : float
        Length [s] of the window at the end of each phase over which the steady level is
        averaged; each phase must be at least this long.
    demanded_mps2 : float, optional
        The acceleration the driver demanded after the tip-in [m/s^2]
        (:mod:`throttlectl.evaluation.demand`): the response time is measured to 90 % of the
        demanded change, and is NaN if the seat never gets there within the phase or if the
        demanded change is below :data:`~throttlectl.evaluation.demand.MIN_DEMANDED_CHANGE_MPS2`.
        :func:`score` always gives it. Without it (signals without a plant behind them) the
        response is measured to the steady level reached, which flatters a strategy that
        reaches nothing.
    reference : (ref_seat_mps2, ref_back_mps2), optional
        The reference response at seat attachment and seat back [m/s^2]
        (:mod:`throttlectl.evaluation.residual`); without it the residual scores are NaN.
    dead_time_s : float
        The torque path's shortest delay [s]: the response time is searched from the tip-in plus
        this (:func:`throttlectl.evaluation.demand.torque_path_dead_time`).
    shuffle_period_s : float, optional
        Period of the plant's first mode [s]: bounds the p2p window
        (:func:`~throttlectl.evaluation.shape.first_oscillation_p2p`).

    Returns
    -------
    dict[str, float]
        Keys :data:`SCORE_KEYS`: ``iso_wd_rms_mps2`` (Wd r.m.s. of the seat, whole record),
        ``iso_wc_rms_mps2`` (Wc r.m.s. of the seat back), ``vdv_mps175`` (Wd VDV of the
        seat), ``mtvv_mps2`` (Wd, 1 s); per event the residual scores
        (:func:`throttlectl.evaluation.residual.residual_scores`: ``residual_wd_rms_mps2``,
        ``residual_vdv_mps175``, ``residual_wc_rms_mps2`` and their ``_tip_out`` twins);
        ``p2p_seat_accel_mps2``, ``p2p_seat_back_mps2`` and their ``_tip_out`` twins
        (:func:`first_oscillation_p2p` of seat attachment and seat back, at least
        :data:`P2P_RESOLUTION_MPS2`); ``peak_jerk_mps3`` (:func:`peak_jerk`, whole record);
        of the tip-in ``overshoot`` (:func:`overshoot`), ``decay_ratio``
        (:func:`decay_ratio`) and ``response_time_s`` (90 % of the demanded change, see
        ``demanded_mps2``); ``tip_in_frequency_hz`` and ``tip_out_frequency_hz``
        (:func:`dominant_frequency_hz`). Shape scores are on the 25 Hz low-passed
        accelerations and restricted to the event's phase. The scores of an event the record
        does not have are NaN; MTVV is NaN for a record shorter than 1 s. The ISO multiplying
        factors k (§8.2.2) are not applied.

    Raises
    ------
    SimulationError
        Non-uniform or mismatched record, events outside the record or out of order,
        phases shorter than ``steady_window_s``, or sample rate too low.
    """
    dt = check_uniform_sampling(t_s, seat_acceleration=seat_accel_mps2,
                                back_acceleration=back_accel_mps2)
    t = np.asarray(t_s, dtype=float)
    seat = np.asarray(seat_accel_mps2, dtype=float)
    back = np.asarray(back_accel_mps2, dtype=float)
    t_end = float(t[-1])
    phases = _check_events(t, t_tip_in_s, t_tip_out_s, steady_window_s, dt)

    a_w_seat = weighted_signal(t, seat, "Wd")
    scores = dict.fromkeys(SCORE_KEYS, math.nan)
    scores["iso_wd_rms_mps2"] = float(np.sqrt(np.mean(a_w_seat**2)))
    scores["iso_wc_rms_mps2"] = float(np.sqrt(np.mean(weighted_signal(t, back, "Wc") ** 2)))
    scores["vdv_mps175"] = vdv(t, a_w_seat)
    if int(round(1.0 / dt)) <= t.size:
        scores["mtvv_mps2"] = mtvv(t, a_w_seat, 1.0)
    if reference is not None:
        scores.update(residual_scores(t, seat, back, reference[0], reference[1], phases))

    lp = lowpass_fig31(t, seat)
    lp_back = lowpass_fig31(t, back)
    scores["peak_jerk_mps3"] = float(np.max(np.abs(np.gradient(lp, dt))))

    for label, start, stop in phases:
        ph = event_phase(t, lp, label, start, stop, steady_window_s)
        ph_back = event_phase(t, lp_back, label, start, stop, steady_window_s)
        key_seat, key_back = P2P_BY_EVENT[label]
        scores[key_seat] = p2p_with_resolution(
            first_oscillation_p2p(ph.t, ph.a, ph.direction, shuffle_period_s, ph.before,
                                  ph.steady))
        scores[key_back] = p2p_with_resolution(
            first_oscillation_p2p(ph_back.t, ph_back.a, ph_back.direction, shuffle_period_s,
                                  ph_back.before, ph_back.steady))
        freq = dominant_frequency_hz(ph.t, ph.a)
        if label == "tip-in":
            scores["tip_in_frequency_hz"] = freq
            scores["overshoot"] = overshoot(ph.t, ph.a, ph.before, ph.steady)
            scores["decay_ratio"] = decay_ratio(ph.t, ph.a, ph.steady, ph.direction)
            scores["response_time_s"] = _response_to(t, lp, start, ph.before, ph.steady,
                                                     demanded_mps2,
                                                     stop if stop != t_end else math.inf,
                                                     dead_time_s)
        else:
            scores["tip_out_frequency_hz"] = freq
    return scores


def _response_to(t, lp, start, before, steady, demanded, stop, dead_time_s) -> float:
    if demanded is None:
        return response_time(t, lp, start, before, steady, t_stop_s=stop,
                             dead_time_s=dead_time_s)
    if not abs(demanded - before) >= MIN_DEMANDED_CHANGE_MPS2:
        return math.nan
    return response_time(t, lp, start, before, demanded, t_stop_s=stop, dead_time_s=dead_time_s)


# ---------------------------------------------------------------------------------------------
# Scoring a run
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Scores(Mapping):
    """The comfort scores of one run, and the seat accelerations they were computed from.

    A read-only mapping ``score key -> value`` (keys :data:`SCORE_KEYS`; empty for a run without
    a vehicle or without a pedal event).

    Attributes
    ----------
    values : dict of str -> float
        See :func:`score_manoeuvre` for each key and its unit.
    seat_signals : dict of str -> ndarray
        ``seat_accel_mps2`` (seat attachment) and ``seat_back_accel_mps2`` [m/s^2] on the run's
        output grid; empty without a vehicle.
    responses : dict of str -> EventResponse
        Per pedal event, the demanded acceleration and how soon the (low-passed) seat
        acceleration covered 90 % of the demanded change
        (:class:`throttlectl.evaluation.demand.EventResponse`); the run-health check
        ``delivers_demand`` reads them. Empty without a vehicle or a rigid-body path.
    """

    values: Mapping[str, float] = field(default_factory=dict)
    seat_signals: Mapping[str, np.ndarray] = field(default_factory=dict, repr=False)
    responses: Mapping[str, object] = field(default_factory=dict, repr=False)

    def __getitem__(self, key: str) -> float:
        return self.values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.values)

    def __len__(self) -> int:
        return len(self.values)

    def __repr__(self) -> str:
        return f"Scores({dict(self.values)!r})"

    @property
    def below_resolution(self) -> list[str]:
        """The p2p keys reported at their resolution bound :data:`P2P_RESOLUTION_MPS2` (an
        upper bound: the first oscillation is smaller than the score resolves)."""
        return [k for k in P2P_KEYS if k in self.values and self.values[k] <= P2P_RESOLUTION_MPS2]

    def with_values(self, **values: float) -> Scores:
        """A copy with some values replaced (same keys, signals and responses)."""
        unknown = set(values) - set(self.values)
        if unknown:
            raise SimulationError(f"unknown score keys {sorted(unknown)}")
        return Scores({**self.values, **values}, self.seat_signals, self.responses)


@functools.lru_cache(maxsize=1)
def _default_seat():
    from throttlectl.evaluation.seat import SeatModel

    return SeatModel.default()  # frozen; building its transfer functions costs ~1 ms


def score(result, seat=None) -> Scores:
    """Score a run: seat accelerations from the vehicle's, then :func:`score_manoeuvre`.

    Parameters
    ----------
    result : SimulationResult
        The record of the run: ``t_s`` [s], ``signals["vehicle_accel_mps2"]`` [m/s^2], the
        pedal ``events`` (``tip_in``, ``tip_out`` [s]), and for the demanded acceleration and
        the reference response ``signals["torque_demand_Nm"]``, ``signals["drag_torque_Nm"]``
        and ``metadata["rigid_body_path"]`` (:mod:`throttlectl.evaluation.demand`,
        :mod:`throttlectl.evaluation.residual`), for the reference's air path and the response
        time's dead time ``metadata["simulated_torque_path"]``, for the p2p window ``metadata["first_mode_hz"]``.
    seat : SeatModel, optional
        Body/seat transfer functions (:mod:`throttlectl.evaluation.seat`); default
        :meth:`~throttlectl.evaluation.seat.SeatModel.default`.

    Returns
    -------
    Scores
        Scored after each pedal event under its own keys (a pure tip-out manoeuvre under the
        tip-out keys). The response time is measured to 90 % of the demanded acceleration change
        from the tip-in plus the torque path's shortest delay (NaN if the seat never gets there
        within the phase), and :attr:`Scores.responses` holds every event's demand and response.
        The residual scores are NaN without a rigid-body path or a demand signal. Empty scores
        (and no seat signals) for a plant without a vehicle; empty scores for a run without a
        pedal event.
    """
    from throttlectl.evaluation.demand import RigidBodyPath, event_responses
    from throttlectl.evaluation.residual import reference_vehicle_accel
    from throttlectl.evaluation.seat import seat_accelerations

    vehicle = result.signals.get("vehicle_accel_mps2")
    if vehicle is None:
        return Scores()
    model = seat or _default_seat()
    seat_acc, back = seat_accelerations(result.t_s, vehicle, model)
    seat_signals = {"seat_accel_mps2": seat_acc, "seat_back_accel_mps2": back}
    t_in, t_out = result.events.get("tip_in"), result.events.get("tip_out")
    if t_in is None and t_out is None:
        return Scores({}, seat_signals)
    path = RigidBodyPath.from_dict(result.metadata.get("rigid_body_path"))
    demand = result.signals.get("torque_demand_Nm")
    dead_time = torque_path_dead_time(result.metadata)
    responses, reference = {}, None
    if path is not None and demand is not None:
        load = result.signals.get("drag_torque_Nm", np.zeros_like(demand))
        events = {k: result.events[k] for k in EVENT_LABELS if k in result.events}
        responses = event_responses(result.t_s, lowpass_fig31(result.t_s, seat_acc), events,
                                    demand, load, path, dead_time_s=dead_time)
        reference = seat_accelerations(
            result.t_s, reference_vehicle_accel(path, demand, load, result.t_s,
                                                result.metadata.get("simulated_torque_path")),
            model)
    demanded = responses["tip_in"].demanded_mps2 if "tip_in" in responses else None
    first_hz = result.metadata.get("first_mode_hz")
    values = score_manoeuvre(result.t_s, seat_acc, back, t_in, t_out, demanded_mps2=demanded,
                             reference=reference, dead_time_s=dead_time,
                             shuffle_period_s=1.0 / first_hz if first_hz else None)
    return Scores(values, seat_signals, responses)
