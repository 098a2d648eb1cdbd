"""Plausible ranges of the numbers in a controller file (and of the design functions' arguments).

A finite number can still be absurd, and some absurd numbers exhaust the machine: an MPC horizon
of 10000 samples asks for 11.9 GiB of prediction matrices, a ZV shaper at 1e-9 Hz for a delay line
of 5e10 samples, a design torque path delayed by 1000 s for a 100004-state model (74.5 GiB), a
Smith predictor 10^6 samples ahead for 51 s of set-up; a weight or a noise of 1e308 overflows when
it is squared. Each value is therefore held to a range wide enough for any by-wire torque
strategy of a road vehicle and narrow enough that the design stays small and inside double
precision. The table is printed in ``controllers/README.md`` ("Plausible ranges"); a value outside
it is a :class:`~throttlectl.errors.ControllerFileError` naming the field, the range and the value.

Bounds are inclusive. Where a derived size matters more than one number (a shaper's length, the
lead of a Smith predictor in seconds, the QP's matrices), the check is on that size
(:data:`MAX_SHAPER_DURATION_S`, :data:`MAX_PREDICTION_S`, :data:`MAX_DELAY_SAMPLES`,
:data:`MAX_QP_DOUBLES`).
"""

from __future__ import annotations

import math

from throttlectl.errors import DESIGN_SOURCE, ControllerFileError
from throttlectl.io.tablereader import check_in_range
from throttlectl.io.tablereader import range_reason as _reason

# key: (lowest, highest, what it is [unit]).
RANGES: dict[str, tuple[float, float, str]] = {
    # every file
    "sample_time_s": (1e-3, 0.1, "an ECU sample time [s]"),
    # feedforward filters and shapers
    "frequency_hz": (0.05, 1e4, "a filter cutoff or mode frequency [Hz]"),
    "pole_damping": (1e-3, 10.0, "a notch pole damping ratio [-]"),
    # active damping
    "kp_Nms_per_rad": (0.0, 1e3, "an active-damping gain [N m s/rad]"),
    "kd_Nms2_per_rad": (0.0, 1e2, "an active-damping derivative gain [N m s^2/rad]"),
    # observer noise (standard deviations)
    "torque_noise_Nm": (1e-3, 1e3, "an engine torque noise [N m]"),
    "load_rate_Nm": (1e-4, 1e3, "a load-torque increment per ECU period [N m]"),
    "speed_noise_radps": (1e-4, 10.0, "a speed measurement noise [rad/s]"),
    # LQG and MPC model and tuning
    "cutoff_hz": (0.1, 1e3, "a model-reduction cutoff [Hz]"),
    "horizon": (1, 100, "an MPC horizon [ECU samples]"),
    "accel_weight": (0.0, 1e6, "an acceleration weight [1/(m/s^2)^2]"),
    "oscillation_weight": (0.0, 1e6, "a shaft-torque weight [1/(N m)^2]"),
    "move_weight": (1e-9, 1e6, "a move weight [1/(N m)^2]"),
    "fast_move_weight": (1e-9, 1e6, "a move weight [1/(N m)^2]"),
    "fast_weight": (0.0, 1e6, "a fast-contribution weight [1/(N m)^2]"),
    "slack_weight": (1e-6, 1e9, "a quadratic slack weight"),
    "slack_linear_weight": (0.0, 1e9, "a linear slack weight"),
    "torque_Nm": (-1e4, 1e4, "an engine torque limit [N m]"),
    "rate_max_Nm_per_s": (10.0, 1e6, "a torque rate limit [N m/s]"),
    "jerk_max_mps3": (0.1, 1e4, "a jerk limit [m/s^3] (\"inf\": none)"),
    "shaft_torque_max_Nm": (1.0, 1e5, "a shaft-torque limit [N m] (\"inf\": none)"),
    "reference_time_constant_s": (1e-3, 10.0, "a reference-model time constant [s]"),
    "reference_frequency_hz": (0.05, 50.0, "a reference-model natural frequency [Hz]"),
    "reference_damping_ratio": (0.1, 10.0, "a reference-model damping ratio [-]"),
    # [design_torque_path]
    "path_delay_s": (0.0, 0.5, "a torque-path delay [s]"),
    "path_time_constant_s": (0.0, 2.0, "a manifold-lag time constant [s]"),
    "fast_torque_Nm": (-1e4, 1e4, "a fast-path torque [N m]"),
    "fast_rate_Nm_per_s": (1.0, 1e7, "a fast-path rate limit [N m/s] (\"inf\": none)"),
}

MAX_SHAPER_DURATION_S = 20.0
"""Longest input shaper [s] (its last impulse): a ZVD shaper on a 0.05 Hz mode. The delay line
holds ``duration / Ts`` samples."""

MAX_PREDICTION_S = 1.0
"""Longest Smith-predictor lead ``prediction_steps * Ts`` [s]: every torque path's delay plus
lag (at most 0.5 s + the lag's phase delay) lies well below."""

MAX_DELAY_SAMPLES = 500
"""Longest torque-path delay a design models, in ECU samples (one state per sample): the longest
plausible delay, 0.5 s, at the shortest plausible period, 1 ms."""

MAX_QP_DOUBLES = 5_000_000
"""Largest dense matrix the MPC's QP may build (40 MB; the set-up peaks at about 15 times that):
the stacked stage weights, ``(horizon x states)^2``, or the prediction, ``horizon x states`` rows
by the decision variables. The horizon and the torque path's delay registers both count."""


def in_range(value: float, key: str) -> bool:
    low, high, _ = RANGES[key]
    return low <= value <= high


def range_reason(value: float, key: str) -> str:
    """The message for a value outside ``RANGES[key]``."""
    return _reason(value, *RANGES[key])


def check_range(value: float, key: str, field: str, source: str = DESIGN_SOURCE) -> float:
    """``value`` if it lies in ``RANGES[key]``, else a :class:`ControllerFileError` for
    ``field`` (``source`` defaults to the design functions')."""
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ControllerFileError(source, field, f"expected a finite number, got {value!r}")
    return check_in_range(value, RANGES, key, field, source, ControllerFileError)


__all__ = ["MAX_DELAY_SAMPLES", "MAX_PREDICTION_S", "MAX_QP_DOUBLES", "MAX_SHAPER_DURATION_S",
           "RANGES", "check_range", "in_range", "range_reason"]
