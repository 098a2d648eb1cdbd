"""A direction-dependent input shaper: one design for rising demand (tip-in), one for falling
demand (tip-out).

On a driveline with a multi-stage clutch damper the tip-in rings on the drive stage and the
tip-out on the coast stage, at different frequencies (Sect. 31.1; genta_ex31_1_nonlinear:
5.66 Hz against 4.30 Hz, :mod:`throttlectl.plant.nonlinear.stages`). A single shaper is tuned to
one of them. Here the demand is split into its rising and falling parts, each shaped by its own
:class:`~throttlectl.strategies.shapers.InputShaper`:

    d_k = u_k - u_(k-1),   d+_k = max(d_k, 0),   d-_k = min(d_k, 0)
    y_k = y_(k-1) + sum_m g+_m d+_(k - n+_m) + sum_m g-_m d-_(k - n-_m)

(taps ``n_m`` [samples], gains ``g_m``, each set summing to 1). Each part is a linear shaper
acting on a monotonic signal, so a tip-in alone is shaped exactly as by the tip-in shaper and a
tip-out alone as by the tip-out shaper; the output settles on the demand (unit DC gain). Which
design acts is decided per ECU sample by the sign of the demand change, not by a mode switch.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from throttlectl.strategies.shapers import InputShaper


@dataclass(eq=False)
class DirectionalShaper:
    """Tip-in and tip-out input shapers on the rising and falling parts of the demand.

    Parameters
    ----------
    name : str
    tip_in, tip_out : InputShaper
        Realised shapers at the same ECU sample time [s].
    """

    name: str
    tip_in: InputShaper
    tip_out: InputShaper
    _y: float = field(init=False, repr=False, default=0.0)
    _last: float = field(init=False, repr=False, default=0.0)
    _rise: list = field(init=False, repr=False, default_factory=list)
    _fall: list = field(init=False, repr=False, default_factory=list)
    _k: int = field(init=False, repr=False, default=0)
    design_torque_path = None
    """A feedforward filter acts on the air path and assumes no torque-path model (None)."""

    def __post_init__(self) -> None:
        if self.tip_in.sample_time_s != self.tip_out.sample_time_s:
            raise ValueError("tip-in and tip-out shapers must share the sample time, got "
                             f"{self.tip_in.sample_time_s!r} and {self.tip_out.sample_time_s!r} s")
        self._n = max(max(self.tip_in.fir_delays), max(self.tip_out.fir_delays)) + 1

    @property
    def sample_time_s(self) -> float:
        return self.tip_in.sample_time_s

    def reset(self, demand_Nm: float, measurement: Mapping[str, float] | None = None) -> None:
        """Start in steady state at ``demand_Nm`` [N m]: no change pending."""
        self._y = self._last = float(demand_Nm)
        self._rise = [0.0] * self._n
        self._fall = [0.0] * self._n
        self._k = 0

    def step(self, demand_Nm: float, measurement: Mapping[str, float] | None = None) -> float:
        """The shaped torque command [N m] for this ECU sample."""
        d = float(demand_Nm) - self._last
        self._last = float(demand_Nm)
        n, k = self._n, self._k
        self._rise[k % n] = d if d > 0.0 else 0.0
        self._fall[k % n] = d if d < 0.0 else 0.0
        y = self._y
        for delay, gain in zip(self.tip_in.fir_delays, self.tip_in.fir_gains):
            y += gain * self._rise[(k - delay) % n]
        for delay, gain in zip(self.tip_out.fir_delays, self.tip_out.fir_gains):
            y += gain * self._fall[(k - delay) % n]
        self._y = y
        self._k = k + 1
        return y

    def diagnostics(self) -> dict:
        """The two design modes: natural frequency [Hz] and damping ratio [-]."""
        a, b = self.tip_in.shaper, self.tip_out.shaper
        return {"tip_in_frequency_hz": a.natural_frequency_hz,
                "tip_in_damping_ratio": a.damping_ratio,
                "tip_out_frequency_hz": b.natural_frequency_hz,
                "tip_out_damping_ratio": b.damping_ratio}


__all__ = ["DirectionalShaper"]
