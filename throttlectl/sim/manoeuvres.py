"""Pedal manoeuvres as data: sequences of phases, each a pedal program and an end condition.

A phase holds (or ramps) the pedal until a time has passed or the engine reaches a speed: the
Example 31.1 tip-in lasts "until 2,000 rpm are reached", an event, not a fixed time. The pedal
position in [0, 1] maps linearly to the torque demand between the engine braking torque ``M_f``
(pedal released) and ``M_max`` (floored); ``"cruise"`` is the position whose demand equals the
road load of the initial steady motion.

A measured pedal trace (or torque request) replays as a manoeuvre too: ``"log:FILE"``
(:mod:`throttlectl.sim.log_manoeuvre`); its :attr:`Manoeuvre.replay` drives the pedal and its
phases carry only the events detected in the trace.
"""

from __future__ import annotations

import math
from dataclasses import replace

from throttlectl.errors import SimulationError
# The data types live in phases.py, so that log_manoeuvre builds them without importing this
# module (which resolves "log:" names through log_manoeuvre).
from throttlectl.sim.phases import Manoeuvre, Phase

RPM = math.pi / 30.0
CRUISE = "cruise"


PRE_ROLL_S = 0.2
"""Steady running before the first pedal move [s], so that plots and scores see the start level."""


def ex31_1(duration_s: float = 8.0, release_rpm: float = 2000.0) -> Manoeuvre:
    """Example 31.1: from steady running, full torque until ``release_rpm``, then pedal released."""
    return Manoeuvre(
        "ex31_1",
        (Phase(CRUISE, duration_s=PRE_ROLL_S),
         Phase(1.0, until_engine_rpm=release_rpm, label="tip_in"),
         Phase(0.0, label="tip_out")),
        duration_s,
        description=f"Example 31.1: tip-in to M_max held until {release_rpm:g} rpm, then released "
                    "to M_f",
        parameters={"duration_s": duration_s, "release_rpm": release_rpm})


def tip_in(duration_s: float = 3.0, pedal: float = 1.0) -> Manoeuvre:
    """Step tip-in from steady running to ``pedal``."""
    return Manoeuvre("tip_in", (Phase(CRUISE, duration_s=PRE_ROLL_S),
                                Phase(pedal, label="tip_in")), duration_s,
                     description=f"step tip-in to pedal {pedal:g}",
                     parameters={"duration_s": duration_s, "pedal": pedal})


def tip_out(duration_s: float = 3.0) -> Manoeuvre:
    """Step tip-out: from steady running the pedal is released (demand to ``M_f``)."""
    return Manoeuvre("tip_out", (Phase(CRUISE, duration_s=PRE_ROLL_S), Phase(0.0, label="tip_out")),
                     duration_s, description="step tip-out from steady running",
                     parameters={"duration_s": duration_s})


def tip_in_tip_out(duration_s: float = 4.0, hold_s: float = 1.5, pedal: float = 1.0) -> Manoeuvre:
    """Step tip-in held for ``hold_s``, then released."""
    return Manoeuvre("tip_in_tip_out",
                     (Phase(CRUISE, duration_s=PRE_ROLL_S),
                      Phase(pedal, duration_s=hold_s, label="tip_in"),
                      Phase(0.0, label="tip_out")), duration_s,
                     description=f"tip-in to pedal {pedal:g} for {hold_s:g} s, then released",
                     parameters={"duration_s": duration_s, "hold_s": hold_s, "pedal": pedal})


def ramp_in(duration_s: float = 3.0, ramp_s: float = 0.3, pedal: float = 1.0) -> Manoeuvre:
    """Pedal ramped from steady running to ``pedal`` over ``ramp_s``."""
    return Manoeuvre("ramp_in", (Phase(CRUISE, duration_s=PRE_ROLL_S),
                                 Phase(pedal, ramp_s=ramp_s, label="tip_in")), duration_s,
                     description=f"pedal ramp to {pedal:g} in {ramp_s:g} s",
                     parameters={"duration_s": duration_s, "ramp_s": ramp_s, "pedal": pedal})


def ramp_in_out(duration_s: float = 4.0, ramp_s: float = 0.3, hold_s: float = 1.5) -> Manoeuvre:
    """Pedal ramped to the floor, held, then ramped back to released."""
    return Manoeuvre("ramp_in_out",
                     (Phase(CRUISE, duration_s=PRE_ROLL_S),
                      Phase(1.0, ramp_s=ramp_s, duration_s=ramp_s + hold_s, label="tip_in"),
                      Phase(0.0, ramp_s=ramp_s, label="tip_out")), duration_s,
                     description=f"ramps of {ramp_s:g} s in and out, {hold_s:g} s held",
                     parameters={"duration_s": duration_s, "ramp_s": ramp_s, "hold_s": hold_s})


def cycle(repeats: int = 2, rise_rpm: float = 500.0, start_rpm: float = 1500.0,
          duration_s: float = 16.0) -> Manoeuvre:
    """Fig. 31.1: floor the pedal until the engine gains ``rise_rpm``, release until it is back at
    ``start_rpm``; repeated. Scores refer to the first cycle."""
    phases = [Phase(CRUISE, duration_s=PRE_ROLL_S)]
    for k in range(repeats):
        phases.append(Phase(1.0, until_engine_rpm=start_rpm + rise_rpm,
                            label="tip_in" if k == 0 else ""))
        phases.append(Phase(0.0, until_engine_rpm=start_rpm, label="tip_out" if k == 0 else ""))
    phases.append(Phase(CRUISE))
    return Manoeuvre("cycle", tuple(phases), duration_s,
                     description=f"{repeats} tip-in/tip-out cycles of +{rise_rpm:g} rpm (Fig. 31.1)",
                     parameters={"repeats": repeats, "rise_rpm": rise_rpm, "start_rpm": start_rpm,
                                 "duration_s": duration_s})


MANOEUVRES = {
    "ex31_1": ex31_1,
    "tip_in": tip_in,
    "tip_out": tip_out,
    "tip_in_tip_out": tip_in_tip_out,
    "ramp_in": ramp_in,
    "ramp_in_out": ramp_in_out,
    "cycle": cycle,
}


def get_manoeuvre(name: str | Manoeuvre, **parameters) -> Manoeuvre:
    """A manoeuvre by name (see :data:`MANOEUVRES`), with optional parameters, or a log
    replayed: ``"log:FILE"`` (:func:`throttlectl.sim.log_manoeuvre.manoeuvre_from_reference`)."""
    if isinstance(name, Manoeuvre):
        return name
    from throttlectl.sim.log_manoeuvre import is_log_reference, manoeuvre_from_reference

    if is_log_reference(name):
        if parameters:
            raise SimulationError(f"manoeuvre {name!r} takes no parameters, found "
                                  f"{', '.join(parameters)}")
        return manoeuvre_from_reference(name)
    if name not in MANOEUVRES:
        import difflib

        close = difflib.get_close_matches(name, MANOEUVRES, n=2)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise SimulationError(f"unknown manoeuvre {name!r}{hint} (known: {', '.join(MANOEUVRES)}, "
                              "or log:FILE)")
    try:
        return MANOEUVRES[name](**parameters)
    except TypeError as exc:
        raise SimulationError(f"manoeuvre {name!r}: {exc}") from None


def with_start_rpm(manoeuvre: Manoeuvre, start_rpm: float) -> Manoeuvre:
    """The Fig. 31.1 cycle returns to its start speed; rebuild it for another start speed."""
    if manoeuvre.name == "cycle":
        p = dict(manoeuvre.parameters, start_rpm=start_rpm)
        return replace(cycle(**p))
    return manoeuvre


class PedalProgram:
    """Runs a manoeuvre's phases against the engine speed, one ECU sample at a time.

    Parameters
    ----------
    manoeuvre : Manoeuvre
    cruise_pedal : float
        The pedal position of the initial steady demand.
    limits : TorqueLimits, optional
        The engine's torque range: a replayed torque request becomes the pedal position that
        demands it (clipped to [0, 1]); needed only for such a manoeuvre.
    """

    def __init__(self, manoeuvre: Manoeuvre, cruise_pedal: float, limits=None):
        self.replay = manoeuvre.replay
        self.limits = limits
        self.phases = manoeuvre.phases
        self.cruise = cruise_pedal
        self.index = 0
        self.phase_start = 0.0
        self.start_pedal = 0.0 if self.replay is not None else self._level(self.phases[0].pedal)
        self.start_rpm: float | None = None
        self.events: dict[str, float] = {}
        self._announce(0.0)

    def _level(self, pedal):
        return self.cruise if pedal == CRUISE else float(pedal)

    def _announce(self, t):
        label = self.phases[self.index].label
        if label and label not in self.events:
            self.events[label] = t

    def pedal(self, t: float, engine_speed_radps: float) -> float:
        """Pedal position at time ``t`` [s], advancing phases whose end condition is met."""
        if self.replay is not None:
            return self._replayed(t)
        rpm = engine_speed_radps / RPM
        while True:
            ph = self.phases[self.index]
            if self.start_rpm is None:
                self.start_rpm = rpm
            ended = ph.duration_s is not None and t >= self.phase_start + ph.duration_s - 1e-9
            if ph.until_engine_rpm is not None:
                rising = ph.until_engine_rpm >= self.start_rpm
                ended |= rpm >= ph.until_engine_rpm if rising else rpm <= ph.until_engine_rpm
            if not ended or self.index == len(self.phases) - 1:
                break
            self.start_pedal = self._current(ph, t)
            self.index += 1
            self.phase_start = t
            self.start_rpm = rpm
            self._announce(t)
        return self._current(self.phases[self.index], t)

    def _current(self, ph: Phase, t: float) -> float:
        target = self._level(ph.pedal)
        if ph.ramp_s <= 0:
            return target
        frac = min(1.0, max(0.0, (t - self.phase_start) / ph.ramp_s))
        return self.start_pedal + frac * (target - self.start_pedal)

    def _replayed(self, t: float) -> float:
        """A logged trace's pedal at ``t``; its events announced at the first sample on or after
        their time."""
        trace = self.replay
        for label, at in trace.events.items():
            if label not in self.events and t >= at - 1e-9:
                self.events[label] = t
        value = trace.at(t)
        if trace.kind == "pedal":
            return value
        if self.limits is None:
            raise SimulationError("replaying a torque request needs the engine's torque limits")
        b, m = self.limits.braking, self.limits.maximum
        return min(1.0, max(0.0, (value - b) / (m - b)))
