"""Controller files of ``type = "active_damping"``: the design rules of :class:`ActiveDamping`.

* the fed-back speed difference (``cutoff_hz``): the modes above it residualised on the
  observer's estimate (:func:`slow_speed_row`);
* the Smith predictor's leads: over the air path (:func:`air_lead_steps`) and, with a fast path,
  ``D_f / Ts`` rounded down or up by the loop margins (:func:`fast_leads`);
* the gain (``kp_Nms_per_rad = "auto"``): the largest one that keeps stated loop margins
  (:mod:`throttlectl.strategies.damping_gain`).

Every key of the file is documented in ``controllers/README.md``.
"""

from __future__ import annotations

import math

import numpy as np

from throttlectl.errors import ControllerFileError
from throttlectl.plant.torque_path import TorquePath
from throttlectl.strategies.damping_gain import (GAIN_MARGIN_MIN_DB, PEAK_SENSITIVITY_MAX,
                                                PHASE_MARGIN_MIN_DEG, margin_gain)
from throttlectl.strategies.feedback import ActiveDamping, prediction_reason
from throttlectl.strategies.mpc.config import (NOISE_KEYS, PATH_KEYS, check_design_keys, cutoff,
                                               engine_range, noise_model, require_plant,
                                               use_fast_path)
from throttlectl.strategies.mpc.model import quasi_static_split
from throttlectl.strategies.observer import KalmanObserver
from throttlectl.strategies.design_context import DesignContext
from throttlectl.strategies.parameters import design_errors, number
from throttlectl.strategies.ranges import check_range

AD_KEYS = ("kp_Nms_per_rad", "kd_Nms2_per_rad", "prediction_steps",
           "air_prediction_steps", "kp_max_Nms_per_rad", "gain_margin_min_db",
           "phase_margin_min_deg", "peak_sensitivity_max", "cutoff_hz") + NOISE_KEYS + PATH_KEYS
AUTO_ONLY = ("kp_max_Nms_per_rad", "gain_margin_min_db", "phase_margin_min_deg",
             "peak_sensitivity_max")

def build_active_damping(params: dict, context: DesignContext, source: str) -> ActiveDamping:
    """``type = "active_damping"``: ``kp_Nms_per_rad`` (required), ``kd_Nms2_per_rad``; through
    a non-ideal design torque path (or with ``prediction_steps`` > 0 or noise keys), the Smith
    predictor through the observer (noise keys as LQG); ``use_fast_path``,
    ``air_prediction_steps`` (fast path only)."""
    check_design_keys(params, AD_KEYS, source)
    auto_gain = params.get("kp_Nms_per_rad") == "auto"
    if auto_gain:
        kp = number(params, "kp_max_Nms_per_rad", source, 10.0, plausible="kp_Nms_per_rad")
        targets = (number(params, "gain_margin_min_db", source, GAIN_MARGIN_MIN_DB,
                          positive=False),
                   number(params, "phase_margin_min_deg", source, PHASE_MARGIN_MIN_DEG,
                          positive=False),
                   number(params, "peak_sensitivity_max", source, PEAK_SENSITIVITY_MAX))
    else:
        for key in AUTO_ONLY:
            if key in params:
                raise ControllerFileError(source, f"parameters.{key}",
                                          'only with kp_Nms_per_rad = "auto"')
        kp = number(params, "kp_Nms_per_rad", source, positive=False)
    kd = number(params, "kd_Nms2_per_rad", source, 0.0, positive=False)
    for key, value in (("kp_Nms_per_rad", kp), ("kd_Nms2_per_rad", kd)):
        if value < 0:
            raise ControllerFileError(source, f"parameters.{key}", f"must be >= 0, got {value!r}")
        check_range(value, key, f"parameters.{key}", source)
    ts = context.sample_time_s
    fast_wanted = use_fast_path(params, source)
    if context.plant is None and context.design_torque_path is None:
        path = TorquePath.ideal()
    else:
        path = context.torque_path(source)
    fast = fast_wanted and path.fast is not None
    air_auto = air_lead_steps(path, context.plant, ts)
    leads = fast_leads(path.fast.delay_s, ts) if fast else (air_auto,)
    steps = _steps(params, "prediction_steps", leads[0], source, ts)
    if params.get("prediction_steps", "auto") != "auto":
        leads = (steps,)
    for lead in leads[1:]:
        _steps({"prediction_steps": lead}, "prediction_steps", lead, source, ts)
    air_steps = _steps(params, "air_prediction_steps", air_auto, source, ts, allow_none=True)
    if not fast:
        air_steps = None                 # air-only: prediction_steps is the air path's lead
    observer = None
    noise_given = any(k in params for k in NOISE_KEYS) or "cutoff_hz" in params
    lo, hi = engine_range(context.plant)
    with design_errors(source):
        if max(leads) > 0 or not path.is_ideal or noise_given or auto_gain:
            plant = require_plant(context, source)
        if max(leads) > 0 or not path.is_ideal or noise_given:
            observer = KalmanObserver(plant, ts, noise_model(params, source), path, fast)
        row = None
        if "cutoff_hz" in params:
            row = slow_speed_row(plant, observer, cutoff(params, source))
            if not np.any(np.abs(row[0][:observer.model.path.n_plant]) > 1e-12):
                raise ControllerFileError(source, "parameters.cutoff_hz",
                                          f"{params['cutoff_hz']!r} Hz lies below every "
                                          "torsional mode: no speed difference is left to damp")

        def build(gain, lead):
            return ActiveDamping(gain, kd, -4.0 if lo is None else lo,
                                 40.0 if hi is None else hi, ts, observer, lead, path, air_steps,
                                 row)

        if not auto_gain and len(leads) == 1:
            return build(kp, leads[0])
        designs = []
        for lead in leads:
            if auto_gain:
                designs.append(margin_gain(lambda g, h=lead: build(g, h), plant, path, kp,
                                           *targets, source))
            else:
                from throttlectl.evaluation.margins import strategy_margins

                strategy = build(kp, lead)
                designs.append((strategy, strategy_margins(strategy, plant, path)))
        # The larger admissible gain, then a stable loop, then the nearest rounding of D_f / Ts.
        ratio = path.fast.delay_s / ts if fast else 0.0
        strategy, found = min(designs, key=lambda d: (-d[0].kp, not d[1].closed_loop_stable,
                                                      abs(d[0].prediction_steps - ratio)))
        strategy.design_margins = found
        if auto_gain:
            strategy.name += " (auto gain)"
        return strategy


def slow_speed_row(plant, observer: KalmanObserver, cutoff_hz: float):
    """The engine-wheel speed difference with the driveline's modes above ``cutoff_hz`` [Hz]
    residualised (:func:`~throttlectl.strategies.mpc.model.quasi_static_split`), as a row on
    the observer's state and a row on the requests held: ``dw = row @ x + held @ u_prev``.

    The ECU samples the speeds at ``1 / Ts``; the driveline's modes above the Nyquist frequency
    (Example 31.1: 55-140 Hz at 100 Hz) alias into the measured difference (the 57 Hz mode at
    43 Hz), and a PD on it destabilises them: with ``Kp = 10`` the loop on ``genta_ex31_1`` and
    ``genta_ex31_1_si`` has a spectral radius of 1.036 at 43 Hz. On the observer's estimate
    those modes are replaced by their quasi-static response to the torque and the load, as the
    MPC's reduced model replaces them; in steady motion the difference is still 0.
    """
    m = observer.model
    n = m.path.n_plant
    sys = plant.control_oriented
    keep, static = quasi_static_split(sys.A, sys.B, cutoff_hz)
    c = (m.C[0] - m.C[1])[:n]
    row = np.zeros(m.n_states)
    row[:n] = c @ keep
    q_torque, q_load = c @ static                    # per N m of engine torque, of load torque
    held = np.zeros(m.n_inputs)
    if m.path.torque_row is None:                    # ideal path: the torque is the request held
        held[0] = q_torque
    else:
        row[:-1] += q_torque * m.path.torque_row      # the torque the plant receives
    row[-1] += q_load                                # the load estimate
    return row, held


def fast_leads(delay_s: float, sample_time_s: float) -> tuple[int, ...]:
    """The candidate leads of the fast path's request [ECU samples]: ``D_f / Ts`` rounded down
    and up (one value when it is a whole number).

    A request sent at sample ``k`` acts over ``[k Ts + D_f, (k + 1) Ts + D_f)``, its centre
    ``D_f + Ts / 2`` ahead, so neither rounding is right for every delay: with
    ``prediction_steps = "auto"`` the design takes the one whose loop admits the larger gain
    (``kp_Nms_per_rad = "auto"``) or, for a given gain, gives a stable loop
    (:mod:`throttlectl.evaluation.margins`); where both do equally, the nearest rounding. ``genta_ex31_1_hev``: 3 ms at 10 ms,
    rounded to no lead before, limit-cycled at 20 Hz; one sample of lead admits Kp = 7.3.
    """
    ratio = delay_s / sample_time_s
    down = math.floor(ratio + 1e-9)
    return (down,) if ratio - down <= 1e-9 else (down, down + 1)


def air_lead_steps(path: TorquePath, plant, sample_time_s: float) -> int:
    """ECU samples by which the air path lags at the shuffle: ``round((D_a + phi / w) / Ts)``
    with ``phi = atan(w tau)`` the manifold lag's phase at the shuffle mode's damped frequency
    ``w`` (``tau`` itself if the plant has no oscillatory mode)."""
    tau = path.time_constant_s
    lead = tau
    mode = plant.modes().shuffle_mode if plant is not None and tau > 0 else None
    if mode is not None and mode.damped_frequency_hz > 0:
        w = 2.0 * math.pi * mode.damped_frequency_hz
        lead = math.atan(w * tau) / w
    return int(round((path.delay_s + lead) / sample_time_s))


def _steps(params: dict, key: str, auto: int, source: str, sample_time_s: float,
           allow_none: bool = False):
    """An integer >= 0, ``"auto"`` (the default: ``auto``), or (``allow_none``) ``"demand"``;
    a lead of at most :data:`~throttlectl.strategies.ranges.MAX_PREDICTION_S`."""
    value = params.get(key, "auto")
    if allow_none and value == "demand":
        return None
    if value != "auto" and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        extra = ', "demand"' if allow_none else ""
        raise ControllerFileError(source, f"parameters.{key}",
                                  f"expected an integer >= 0, \"auto\"{extra}, got {value!r}")
    steps = auto if value == "auto" else value
    reason = prediction_reason(steps, sample_time_s)
    if reason:
        given = f"\"auto\" gives {steps}" if value == "auto" else f"{steps}"
        raise ControllerFileError(source, f"parameters.{key}", f"{given}: {reason}")
    return steps
