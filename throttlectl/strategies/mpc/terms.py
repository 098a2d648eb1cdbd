"""Cost terms and constraints of a linear MPC (:class:`~.linear_mpc.LinearMPC`).

Signals are named as in the ``control.StateSpace`` the problem is built from (its
``input_labels`` and ``output_labels``). Time convention, with ``u_0..u_{N-1}`` the planned
inputs and ``u_{-1}`` the input applied last: the output at sample ``k`` is the one just before
the move at ``k``, with the input held from ``k - 1`` (ZOH)::

    y_k = C x_k + D_u u_{k-1} + D_w w        (k = 0..N)

so a feedthrough ``D`` (an acceleration output of a torque input) is the value the plant shows
during the sample before ``k``. ``w`` are the system's inputs that are not planned (measured
disturbances), held over the horizon.

Cost terms (each summed over the horizon, ``k = 1..N`` for outputs, ``k = 0..N-1`` for inputs)::

    TrackOutput     weight * (y_k - r_k)^2      r a parameter: one value held, or N (preview)
    PenaliseOutput  weight * y_k^2
    PenaliseInput   weight * u_k^2
    PenaliseMove    weight * (u_k - u_{k-1})^2

Constraints, hard or soft (a soft constraint gets one slack ``eps >= 0`` for the whole horizon,
costing ``quadratic * eps^2 + linear * eps``; the linear, *exact* penalty keeps ``eps = 0`` while
the hard constraint is feasible and ``linear`` exceeds its multipliers)::

    InputLimit       lower <= u_k <= upper                                 k = 0..N-1
    OutputLimit      lower - eps <= y_k <= upper + eps                     k = 1..N
    InputMoveLimit   |u_k - u_{k-1}| <= dt (max_rate + eps)                k = 0..N-1
    OutputMoveLimit  |y_k - y_{k-1}| <= dt (max_rate + eps)                k = 1..N

(``eps = 0`` for a hard one). A hard output row whose value no planned input can change (an
output behind a delay, at the first samples) is left out: the plan could not satisfy it if the
present state violates it, and needs nothing from it otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from throttlectl.errors import design_error

__all__ = ["InputLimit", "InputMoveLimit", "OutputLimit", "OutputMoveLimit", "PenaliseInput",
           "PenaliseMove", "PenaliseOutput", "Soft", "TrackOutput"]


def _weight(value, field: str, strict: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (strict and value == 0):
        raise design_error(field, f"must be a finite number {'> 0' if strict else '>= 0'}, "
                                  f"got {value!r}")


@dataclass(frozen=True)
class TrackOutput:
    """``weight * sum_{k=1..N} (y_k - r_k)^2`` [weight: 1/unit^2].

    ``preview = False``: one reference value, held over the horizon; ``True``: ``N`` values
    ``r_1..r_N`` (a reference model's prediction, or a known future reference)."""

    output: str
    weight: float
    preview: bool = False

    def __post_init__(self):
        _weight(self.weight, f"TrackOutput({self.output}).weight")


@dataclass(frozen=True)
class PenaliseOutput:
    """``weight * sum_{k=1..N} y_k^2``."""

    output: str
    weight: float

    def __post_init__(self):
        _weight(self.weight, f"PenaliseOutput({self.output}).weight")


@dataclass(frozen=True)
class PenaliseInput:
    """``weight * sum_{k=0..N-1} u_k^2``."""

    input: str
    weight: float

    def __post_init__(self):
        _weight(self.weight, f"PenaliseInput({self.input}).weight")


@dataclass(frozen=True)
class PenaliseMove:
    """``weight * sum_{k=0..N-1} (u_k - u_{k-1})^2``, ``weight > 0``.

    Every planned input needs one: it keeps the QP strictly convex and the Riccati equation of the
    terminal cost regular."""

    input: str
    weight: float

    def __post_init__(self):
        _weight(self.weight, f"PenaliseMove({self.input}).weight", strict=True)


@dataclass(frozen=True)
class Soft:
    """Slack penalty ``quadratic * eps^2 + linear * eps`` of a soft constraint.

    ``quadratic > 0`` [1/unit^2], ``linear >= 0`` [1/unit] (the exact penalty)."""

    quadratic: float
    linear: float = 0.0

    def __post_init__(self):
        _weight(self.quadratic, "Soft.quadratic", strict=True)
        _weight(self.linear, "Soft.linear")


def _limits(lower, upper, what: str) -> None:
    for v in (lower, upper):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or math.isnan(v):
            raise design_error(what, f"limits must be numbers (+-inf: none), got {v!r}")
    if not lower < upper:
        raise design_error(what, f"lower limit {lower:g} must be below the upper {upper:g}")


def _rate(value, what: str) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0):
        raise design_error(what, f"max_rate must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class InputLimit:
    """``lower <= u_k <= upper`` [the input's unit]; hard limits are the QP's simple bounds."""

    input: str
    lower: float = -math.inf
    upper: float = math.inf
    soft: Soft | None = None

    def __post_init__(self):
        _limits(self.lower, self.upper, f"InputLimit({self.input})")


@dataclass(frozen=True)
class OutputLimit:
    """``lower <= y_k <= upper`` [the output's unit], ``k = 1..N``."""

    output: str
    lower: float = -math.inf
    upper: float = math.inf
    soft: Soft | None = None

    def __post_init__(self):
        _limits(self.lower, self.upper, f"OutputLimit({self.output})")


@dataclass(frozen=True)
class InputMoveLimit:
    """``|u_k - u_{k-1}| <= dt * max_rate`` [max_rate: unit/s], ``k = 0..N-1``."""

    input: str
    max_rate: float
    soft: Soft | None = None

    def __post_init__(self):
        _rate(self.max_rate, f"InputMoveLimit({self.input})")


@dataclass(frozen=True)
class OutputMoveLimit:
    """``|y_k - y_{k-1}| <= dt * max_rate`` [max_rate: unit/s], ``k = 1..N`` (``y_0`` from the
    present state and input)."""

    output: str
    max_rate: float
    soft: Soft | None = None

    def __post_init__(self):
        _rate(self.max_rate, f"OutputMoveLimit({self.output})")


COST_TERMS = (TrackOutput, PenaliseOutput, PenaliseInput, PenaliseMove)
CONSTRAINTS = (InputLimit, OutputLimit, InputMoveLimit, OutputMoveLimit)
