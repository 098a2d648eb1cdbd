"""Frequency responses of engine torque and pedal demand to vehicle and seat acceleration.

For the linear plant at its operating point (:attr:`~throttlectl.plant.driveline.Plant.state_space`,
input ``engine_torque_Nm``, output ``vehicle_accel_mps2``) and the seat model
(:class:`~throttlectl.evaluation.seat.SeatModel`; the seat back by default)::

    engine torque -> vehicle acceleration       G(jw)
    engine torque -> seat acceleration          G_seat(jw) G(jw)
    demand -> filter -> ECU -> torque path ->   F(e^{jw Ts}) H_0(jw) P(jw) G(jw)   [and x G_seat]

``F`` the discrete filter (a :class:`~throttlectl.strategies.filters.LinearFilter`, shapers
included), ``H_0(jw) = (1 - e^{-jw Ts}) / (jw Ts)`` the zero-order hold of the ECU's output and
``P(jw) = e^{-jw D} / (1 + jw tau)`` the plant's air path (the fast path is not used by a filter).
"Without the filter" is the same chain with ``F = 1`` (the ``none`` strategy). The sampled
response holds below the Nyquist frequency ``pi / Ts``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from throttlectl.errors import SimulationError

ACCEL = "vehicle_accel_mps2"


@dataclass(frozen=True)
class FrequencyResponse:
    """A frequency response.

    Attributes
    ----------
    label : str
    frequency_hz : ndarray
        [Hz].
    magnitude : ndarray
        ``|H|`` [(m/s^2) / (N m)].
    phase_deg : ndarray
        Unwrapped phase [deg].
    """

    label: str
    frequency_hz: np.ndarray = field(repr=False)
    magnitude: np.ndarray = field(repr=False)
    phase_deg: np.ndarray = field(repr=False)

    @classmethod
    def of(cls, label: str, f_hz: np.ndarray, h: np.ndarray) -> FrequencyResponse:
        return cls(label, f_hz, np.abs(h), np.degrees(np.unwrap(np.angle(h))))


def torque_to_accel(plant, f_hz: np.ndarray) -> np.ndarray:
    """``G(jw)``: engine torque [N m] -> vehicle acceleration [m/s^2], complex."""
    sys = plant.state_space()
    i, j = list(sys.output_labels).index(ACCEL), list(sys.input_labels).index("engine_torque_Nm")
    return np.asarray(sys(2j * np.pi * np.asarray(f_hz)))[i, j]


def torque_path_response(path, f_hz: np.ndarray) -> np.ndarray:
    """``P(jw) = e^{-jw D} / (1 + jw tau)`` of the air path."""
    s = 2j * np.pi * np.asarray(f_hz)
    return np.exp(-s * path.delay_s) / (1.0 + s * path.time_constant_s)


def zoh_response(sample_time_s: float, f_hz: np.ndarray) -> np.ndarray:
    """``H_0(jw) = (1 - e^{-jw Ts}) / (jw Ts)``."""
    s = 2j * np.pi * np.asarray(f_hz)
    return (1.0 - np.exp(-s * sample_time_s)) / (s * sample_time_s)


def acceleration_responses(plant, strategies, f_hz: np.ndarray, seat=None,
                           seat_point: str = "back") -> dict[str, list[FrequencyResponse]]:
    """Bode data of the plant and of each filter in series with it (module docstring).

    Parameters
    ----------
    plant : Plant
    strategies : sequence of (name, strategy)
        Strategies designed on ``plant``; one without a linear discrete response (a feedback
        strategy, the rate limiter) raises a :class:`~throttlectl.errors.SimulationError`.
    f_hz : ndarray
        Frequencies [Hz], below the Nyquist frequency of every filter.
    seat : SeatModel or None
        Default :meth:`SeatModel.default`.
    seat_point : {"attachment", "back"}

    Returns
    -------
    dict
        ``{"vehicle": [...], "seat": [...]}``: first the engine torque's own response
        (``"engine torque"``), then ``"demand, no filter"`` (ZOH and torque path), then one per
        strategy (``"demand, <name>"``).
    """
    from throttlectl.evaluation.seat import SeatModel

    f = np.asarray(f_hz, dtype=float)
    seat = SeatModel.default() if seat is None else seat
    G = torque_to_accel(plant, f)
    Gs = np.asarray(getattr(seat, seat_point)(2j * np.pi * f)).ravel()
    P = torque_path_response(plant.torque_path, f)
    chains = [("engine torque", np.ones_like(G))]
    first = True
    for name, strategy in strategies:
        if not callable(getattr(strategy, "frequency_response", None)):
            raise SimulationError(f"strategy {name!r} is not a linear filter: it has no "
                                  "frequency response in series with the plant")
        ts = strategy.sample_time_s
        if f.max() >= 0.5 / ts * (1 + 1e-12):
            raise SimulationError(f"{name}: frequencies up to {f.max():g} Hz exceed the Nyquist "
                                  f"frequency {0.5 / ts:g} Hz")
        ecu = zoh_response(ts, f) * P
        if first:
            chains.append(("demand, no filter", ecu))
            first = False
        chains.append((f"demand, {name}", np.asarray(strategy.frequency_response(f)) * ecu))
    return {"vehicle": [FrequencyResponse.of(label, f, h * G) for label, h in chains],
            "seat": [FrequencyResponse.of(label, f, h * G * Gs) for label, h in chains]}


def frequencies_hz(sample_time_s: float, f_min_hz: float = 0.1, n: int = 600) -> np.ndarray:
    """Logarithmic grid [Hz] from ``f_min_hz`` to just below the Nyquist frequency."""
    return np.logspace(math.log10(f_min_hz), math.log10(0.499 / sample_time_s), n)


__all__ = ["FrequencyResponse", "acceleration_responses", "frequencies_hz",
           "torque_path_response", "torque_to_accel", "zoh_response"]
