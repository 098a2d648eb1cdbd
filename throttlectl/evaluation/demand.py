"""What the driver asked for, as an acceleration, and how soon the car delivered it.

A response time measured to 90 % of the level the acceleration *reached* rewards a strategy that
reaches nothing: a rate limiter of 1e-9 N m/s "settles" at once on the acceleration it started
from. The response is therefore measured against the *demanded* level: the acceleration the
vehicle would settle at if the engine delivered the demanded torque.

Demanded acceleration
---------------------
For the control-oriented state equation of the linear plant (``Plant.control_oriented``, the
rigid-body angle removed), ``dz/dt = A z + B u`` with ``u = [M_e, M_r]`` (engine torque at the
engine node, road load at the vehicle node, both on the engine shaft), ``A`` has a zero
eigenvalue: the rigid-body speed. With ``V`` its right and ``W`` its left null vectors
(``A V = 0``, ``W^T A = 0``), the rigid-body coordinate ``q = (W^T V)^-1 W^T z`` obeys
``dq/dt = (W^T V)^-1 W^T B u`` exactly, while every other mode of a damped driveline decays. Under
a constant ``u`` every output therefore ends up growing at the constant rate ``C V dq/dt``, and
the vehicle acceleration, the rate of the ``vehicle_speed_mps`` output ``c_v``, settles at

    a_inf = c_v V (W^T V)^-1 W^T B u = g_e M_e + g_r M_r                     [m/s^2]

For a driveline this is Newton's law on the whole rigid body, ``a = R_e tau (M_e - M_r) / sum J*``
(every internal spring and damper cancels; ``tau`` the engine-to-vehicle-node speed ratio, ``sum J*``
the inertias reduced to the engine shaft, Eq. 31.36), which the tests check beside a long
ideal-torque-step simulation.

The demanded acceleration after an event is ``g_e M_demand + g_r M_r(t_event)``: the driver's
demand at the end of the event's phase (after a ramp) against the road load when the event
happens. (The road load grows as the car speeds up, so the car settles slightly lower; the 90 %
criterion absorbs it: over the 1.5 s tip-in of ``tip_in_tip_out`` at full torque in first gear the
road load grows by under 2 % of the driving torque.)

Response time
-------------
``response_time_s`` of an event: the time from the event to the first instant at which the
(25 Hz low-passed) seat acceleration has covered ``fraction`` (90 %) of the *demanded* change,
``a_0 + 0.9 (a_demand - a_0)`` with ``a_0`` the level over the 0.1 s before the event, searched
from the event plus the torque path's shortest delay (:func:`torque_path_dead_time`: nothing the
engine does can arrive sooner, so an earlier crossing is an oscillation already under way) until
the next event (or the end of the record). The pipeline reports no response time (NaN) for an
unhealthy run (:func:`throttlectl.studies.pipeline.run_case`). Not reached in that time: NaN,
and the run does not deliver the demand
(:func:`throttlectl.evaluation.health.check_delivers_demand`). A demanded
change below :data:`MIN_DEMANDED_CHANGE_MPS2` has no response time (NaN) and is not checked.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

#: Demanded changes of the acceleration smaller than this have no response time [m/s^2]
#: (a "tip-in" to the cruise demand asks for nothing).
MIN_DEMANDED_CHANGE_MPS2 = 0.02
#: Share of the demanded change the response time is measured to.
RESPONSE_FRACTION = 0.9
#: Averaging window of the level before an event [s] (as the scores', see
#: :data:`throttlectl.evaluation.scores.PRE_EVENT_WINDOW_S`).
PRE_EVENT_WINDOW_S = 0.1

_GAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class RigidBodyPath:
    """The settled vehicle acceleration per unit torque (the DC path of the rigid-body motion).

    Attributes
    ----------
    engine_mps2_per_Nm : float
        ``g_e``: settled vehicle acceleration per N m of engine torque [m/s^2 / N m].
    road_load_mps2_per_Nm : float
        ``g_r``: per N m of road load at the vehicle node, on the engine shaft [m/s^2 / N m]
        (``-g_e`` for a driveline: both act on the same rigid body).
    """

    engine_mps2_per_Nm: float
    road_load_mps2_per_Nm: float

    def acceleration(self, engine_torque_Nm, road_load_Nm=0.0):
        """Settled vehicle acceleration [m/s^2] under constant torques [N m]."""
        return self.engine_mps2_per_Nm * engine_torque_Nm + self.road_load_mps2_per_Nm * road_load_Nm

    def to_dict(self) -> dict:
        return {"engine_mps2_per_Nm": self.engine_mps2_per_Nm,
                "road_load_mps2_per_Nm": self.road_load_mps2_per_Nm}

    @classmethod
    def from_dict(cls, d: Mapping | None) -> RigidBodyPath | None:
        if not d:
            return None
        return cls(float(d["engine_mps2_per_Nm"]), float(d["road_load_mps2_per_Nm"]))


def rigid_body_path(plant) -> RigidBodyPath | None:
    """``a_inf = g_e M_e + g_r M_r`` of a linear plant (see the module docstring), or None for a
    plant without a vehicle or without a rigid-body motion (a driveline held to the ground).

    Parameters
    ----------
    plant : Plant
        The linear plant (:class:`throttlectl.plant.driveline.Plant`); its control-oriented
        state space with the ``vehicle_speed_mps`` output.
    """
    try:
        return _GAINS[plant]
    except (KeyError, TypeError):
        pass
    path = _rigid_body_path(plant)
    try:
        _GAINS[plant] = path
    except TypeError:
        pass
    return path


def _rigid_body_path(plant) -> RigidBodyPath | None:
    if getattr(plant, "vehicle_node", None) is None:
        return None
    sys = plant.control_oriented
    outputs = list(sys.output_labels)
    if "vehicle_speed_mps" not in outputs:
        return None
    A, B = np.asarray(sys.A, float), np.asarray(sys.B, float)
    c_v = np.asarray(sys.C, float)[outputs.index("vehicle_speed_mps")]
    scale = max(1.0, float(np.abs(A).max()))
    # Null spaces by SVD: singular values below 1e-10 of the largest entry are zero.
    _, s_r, vh = np.linalg.svd(A)
    V = vh[s_r < 1e-10 * scale].T
    _, s_l, vh_l = np.linalg.svd(A.T)
    W = vh_l[s_l < 1e-10 * scale].T
    if V.shape[1] == 0 or V.shape[1] != W.shape[1]:
        return None
    gains = c_v @ V @ np.linalg.solve(W.T @ V, W.T @ B)
    return RigidBodyPath(float(gains[0]), float(gains[1]))


@dataclass(frozen=True)
class EventResponse:
    """How one pedal event's demand was answered.

    Attributes
    ----------
    event : str
        ``"tip_in"`` or ``"tip_out"``.
    t_event_s, t_stop_s : float
        The event and the end of its phase (next event or end of record) [s].
    level_before_mps2 : float
        Seat acceleration before the event ``a_0`` [m/s^2] (mean over 0.1 s, low-passed).
    demanded_mps2 : float
        Demanded acceleration ``a_demand`` [m/s^2] (module docstring).
    response_time_s : float
        Time to ``a_0 + 0.9 (a_demand - a_0)`` [s]; NaN if not reached before ``t_stop_s`` or
        if the demanded change is below :data:`MIN_DEMANDED_CHANGE_MPS2`.
    reached_fraction : float
        The largest share of the demanded change the acceleration covered in the phase [-].
    """

    event: str
    t_event_s: float
    t_stop_s: float
    level_before_mps2: float
    demanded_mps2: float
    response_time_s: float
    reached_fraction: float

    @property
    def demanded_change_mps2(self) -> float:
        return self.demanded_mps2 - self.level_before_mps2

    @property
    def applicable(self) -> bool:
        """Whether the event asks for a change worth a response time."""
        return abs(self.demanded_change_mps2) >= MIN_DEMANDED_CHANGE_MPS2

    @property
    def delivered(self) -> bool:
        """Reached 90 % of the demanded change within the phase (or nothing was asked)."""
        return not self.applicable or math.isfinite(self.response_time_s)

    def to_dict(self) -> dict:
        from throttlectl.io.provenance import json_numbers

        return json_numbers({"event": self.event, "t_event_s": self.t_event_s,
                             "t_stop_s": self.t_stop_s,
                             "level_before_mps2": self.level_before_mps2,
                             "demanded_mps2": self.demanded_mps2,
                             "response_time_s": self.response_time_s,
                             "reached_fraction": self.reached_fraction})


def crossing_time(t_s, accel_mps2, t_event_s: float, target: float, direction: float,
                  t_stop_s: float = math.inf, dead_time_s: float = 0.0) -> float:
    """Time [s] from ``t_event_s`` to the first sample at or beyond ``target`` in ``direction``
    (+1 rising, -1 falling), searched in ``t_event_s + dead_time_s <= t < t_stop_s``, linearly
    interpolated between the two samples that bracket it (never before ``t_event_s +
    dead_time_s``). NaN if never reached."""
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    t_first = t_event_s + max(0.0, dead_time_s)
    searched = (t >= t_first) & (t < t_stop_s)
    reached = np.flatnonzero(searched & (direction * (a - target) >= 0.0))
    if reached.size == 0:
        return math.nan
    k = reached[0]
    if k == 0 or a[k] == a[k - 1]:
        return float(max(t[k], t_first) - t_event_s)
    t_cross = t[k - 1] + (target - a[k - 1]) / (a[k] - a[k - 1]) * (t[k] - t[k - 1])
    return float(max(t_cross, t_first) - t_event_s)


def torque_path_dead_time(metadata: Mapping | None) -> float:
    """The shortest delay [s] of the simulated torque path (``metadata["simulated_torque_path"]``,
    :meth:`throttlectl.plant.torque_path.TorquePath.to_dict`): the fast path's if it has one,
    else the air path's; 0 without a record. No response can come sooner."""
    record = (metadata or {}).get("simulated_torque_path")
    if not record:
        return 0.0
    fast = record.get("fast")
    delay = fast.get("delay_s") if fast else record.get("delay_s")
    return float(delay) if delay is not None and math.isfinite(delay) else 0.0


def response_time(t_s, accel_mps2, t_event_s: float, level_before: float,
                  level_steady: float, t_stop_s: float = math.inf,
                  fraction: float = RESPONSE_FRACTION, dead_time_s: float = 0.0) -> float:
    """Time [s] from the event to the first crossing of ``a_0 + fraction (a_ss - a_0)``.

    ``level_steady`` is the level the response is measured to: in a scored run the *demanded*
    acceleration (module docstring), never merely the level reached. Searched in
    ``t_event_s + dead_time_s <= t < t_stop_s`` (``dead_time_s``: the torque path's shortest
    delay, :func:`torque_path_dead_time`); the crossing time is linearly interpolated between the
    two samples that bracket it (:func:`crossing_time`). For a first-order rise
    ``a_ss (1 - exp(-t/tau))`` and fraction 0.9 this is ``tau ln 10``.
    NaN if the level is not reached or ``a_ss == a_0``.
    """
    from throttlectl.evaluation.comfort import check_uniform_sampling

    step = level_steady - level_before
    if step == 0.0 or not math.isfinite(step):
        return math.nan
    check_uniform_sampling(t_s, acceleration=accel_mps2)
    return crossing_time(t_s, accel_mps2, t_event_s, level_before + fraction * step,
                         math.copysign(1.0, step), t_stop_s, dead_time_s)


def level_before(t_s, accel_mps2, t_event_s: float) -> float:
    """Mean acceleration over the :data:`PRE_EVENT_WINDOW_S` before the event [m/s^2] (the
    first sample for an event at the start)."""
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    window = (t >= t_event_s - PRE_EVENT_WINDOW_S) & (t < t_event_s)
    return float(np.mean(a[window])) if window.any() else float(a[0])


def event_responses(t_s, accel_mps2, events: Mapping[str, float], demand_Nm, road_load_Nm,
                    path: RigidBodyPath, fraction: float = RESPONSE_FRACTION,
                    dead_time_s: float = 0.0) -> dict[str, EventResponse]:
    """The answer to each pedal event's demand (see the module docstring).

    Parameters
    ----------
    t_s : array
        Uniform output grid [s].
    accel_mps2 : array
        The acceleration judged (the scores use the 25 Hz low-passed seat acceleration) [m/s^2].
    events : mapping
        Event name -> time [s] (``tip_in``, ``tip_out``); each event's phase runs to the next
        event or the end of the record.
    demand_Nm, road_load_Nm : array
        Driver's torque demand and road load on the engine shaft, on the output grid [N m].
    path : RigidBodyPath
    fraction : float
        Share of the demanded change (0.9).
    dead_time_s : float
        The torque path's shortest delay [s] (:func:`torque_path_dead_time`): the crossing is
        searched from ``t_event + dead_time_s`` on.
    """
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    demand = np.asarray(demand_Nm, dtype=float)
    load = np.asarray(road_load_Nm, dtype=float)
    order = sorted((v, k) for k, v in events.items() if v is not None and math.isfinite(v))
    out = {}
    for i, (t_event, name) in enumerate(order):
        t_stop = order[i + 1][0] if i + 1 < len(order) else math.inf
        k_event = int(np.searchsorted(t, t_event))
        in_phase = (t >= t_event) & (t < t_stop)
        k_last = int(np.flatnonzero(in_phase)[-1]) if in_phase.any() else k_event
        # The demand at the end of the phase: a ramped demand has arrived by then.
        demanded = path.acceleration(demand[k_last], load[min(k_event, len(load) - 1)])
        before = level_before(t, a, t_event)
        change = demanded - before
        response, reached = math.nan, math.nan
        if abs(change) >= MIN_DEMANDED_CHANGE_MPS2:
            direction = math.copysign(1.0, change)
            response = crossing_time(t, a, t_event, before + fraction * change, direction, t_stop,
                                     dead_time_s)
            if in_phase.any():
                reached = float(np.max(direction * (a[in_phase] - before)) / abs(change))
        out[name] = EventResponse(name, float(t_event), float(t_stop if math.isfinite(t_stop)
                                                               else t[-1]),
                                  before, float(demanded), response, reached)
    return out
