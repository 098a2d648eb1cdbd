"""A manoeuvre as data: :class:`Manoeuvre`, a sequence of :class:`Phase` (a pedal program and an
end condition each). The bundled manoeuvres and the name lookup are
:mod:`throttlectl.sim.manoeuvres`; a replayed log is :mod:`throttlectl.sim.log_manoeuvre`.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Phase:
    """One phase of a manoeuvre.

    Attributes
    ----------
    pedal : float or "cruise" or "log"
        Pedal position at the end of the phase [0..1] (``"cruise"``: the initial steady demand;
        ``"log"``: a phase of a replayed log, whose trace gives the pedal).
    ramp_s : float
        Time to move from the previous position to ``pedal`` [s]; 0 is a step.
    duration_s : float or None
        The phase ends after this time [s] ...
    until_engine_rpm : float or None
        ... or when the engine speed crosses this value [rpm] (upward if above the speed at the
        phase start, downward otherwise), whichever comes first. Neither: lasts to the end.
    label : str
        ``"tip_in"`` or ``"tip_out"`` marks the event the scores are computed after.
    """

    pedal: float | str
    ramp_s: float = 0.0
    duration_s: float | None = None
    until_engine_rpm: float | None = None
    label: str = ""


@dataclass(frozen=True)
class Manoeuvre:
    """A named pedal manoeuvre: a pedal program only (how the engine answers it is the plant's
    torque path, :mod:`throttlectl.plant.torque_path`).

    Attributes
    ----------
    name : str
    phases : tuple of Phase
    duration_s : float
        Length of the simulated record [s].
    description : str
    parameters : dict
        The parameters it was made with (recorded in the results' metadata).
    replay : PedalTrace or None
        A logged pedal or torque request replayed instead of the phases' pedal program
        (:class:`throttlectl.sim.log_manoeuvre.PedalTrace`); the phases then only mark the events.
    """

    name: str
    phases: tuple[Phase, ...]
    duration_s: float
    description: str = ""
    parameters: dict = field(default_factory=dict)
    replay: object | None = field(default=None, compare=False, repr=False)


__all__ = ["Manoeuvre", "Phase"]
