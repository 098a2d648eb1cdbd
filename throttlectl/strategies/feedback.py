"""Feedback anti-jerk baselines: active damping and LQR/LQG.

*Active damping* (the industrial classic): a PD law on the engine-wheel speed difference, the
twist rate of the driveline reduced to the engine shaft, subtracted from the driver's demand::

    u_k = u_d,k - K_p (w_e - w_w)_k - K_d ((w_e - w_w)_k - (w_e - w_w)_{k-1}) / Ts

In steady motion every speed is equal (twists constant), so the correction vanishes and the
demand passes unchanged; during a shuffle it opposes the twist rate like a damper across the
clutch and the shafts. The command is clipped to [M_f, M_max].

Through a non-ideal torque path (the plant's own, by default: air delay ``D_a``, manifold lag
``tau``), the PD on the *measured* speed difference acts ``D_a`` late and through the lag's phase
loss (at the 5.7 Hz shuffle of Example 31.1, 50 ms + 60 ms cost 103 + 65 degrees), so the
"damper" pushes the mode instead of damping it. The design is then a *Smith predictor* through
the observer: the Kalman filter through the torque path
(:class:`~throttlectl.strategies.observer.KalmanObserver`) estimates the state, including the lag
state and the requests already in the delay registers, and the PD acts on the speed difference
*predicted* ``h`` samples ahead (the requests in the pipe are known, later ones taken equal to the
last ones)::

    u_k = u_d,k - K_p dw^_{k+h|k} - K_d (dw^_{k+h|k} - dw^_{k+h-1|k-1}) / Ts

``h = "auto"`` leads the torque path at the shuffle: ``round((D_a + atan(w tau) / w) / Ts)``
with ``w`` the first mode's damped frequency (the lag's phase delay there;
:func:`air_lead_steps`). With a **fast path** (spark
retard or an e-machine, :mod:`throttlectl.strategies.torque_model`) the PD law is the *total*
request, predicted over the fast path's delay (``"auto"``: ``D_f / Ts`` rounded down or up,
whichever loop has the better margins, :func:`fast_leads`) and projected on
its authority around the air torque (:class:`~throttlectl.strategies.requests.RequestLimits`); the
air request is the same PD law predicted over the air path's lead (``air_prediction_steps``,
``"auto"`` as above), so that the air torque follows the total and the fast path keeps its
authority where a shuffle needs more than the spark reserve (first gear), or the driver's
demand (``air_prediction_steps = "demand"``). The strategy then returns a
:class:`~throttlectl.plant.torque_path.TorqueRequest`.

``kp_Nms_per_rad = "auto"`` (the bundled file) takes the largest gain up to
``kp_max_Nms_per_rad`` whose loop keeps stated gain and phase margins on the design plant with its
torque path (:mod:`throttlectl.strategies.damping_gain`).

*LQG*: the steady Kalman filter of :mod:`throttlectl.strategies.observer` and the LQR of the MPC's LQ
problem (:func:`throttlectl.strategies.mpc.problem.make_problem`): the gain that the unconstrained MPC
reproduces at any horizon. The torque move is ``-K xi`` with ``xi = (z~, u~_prev)`` the deviation
from the demand's steady motion; the requests are projected on their hard limits (torque range,
rate limit, fast-path authority). With a fast path the LQR has two inputs (air and total request,
:mod:`throttlectl.strategies.mpc.problem`).

Every model-based strategy exposes ``design_torque_path``, the
:class:`~throttlectl.plant.torque_path.TorquePath` it was designed on.

A missing or non-finite measured speed is a :class:`~throttlectl.errors.SimulationError` naming
the strategy (:func:`~throttlectl.strategies.observer.measured`): neither law can act on it, and
clipping a NaN request would hold a torque limit silently for the rest of the run.
"""

from __future__ import annotations

import math

import numpy as np

from throttlectl.errors import DESIGN_SOURCE, ControllerFileError
from throttlectl.plant.torque_path import TorquePath, TorqueRequest
from throttlectl.strategies.parameters import DesignContext, design_errors, number
from throttlectl.strategies.mpc.config import (MODEL_KEYS, NOISE_KEYS, PATH_KEYS, SETTINGS_KEYS,
                                               check_design_keys, cutoff, engine_range,
                                               mpc_settings, noise_model, require_plant, shaft,
                                               use_fast_path)
from throttlectl.strategies.mpc.model import DEFAULT_CUTOFF_HZ, quasi_static_split, reduce_model
from throttlectl.strategies.mpc.problem import MPCSettings, make_problem
from throttlectl.strategies.observer import MEASUREMENTS as MEASURED
from throttlectl.strategies.observer import KalmanObserver, NoiseModel, measured
from throttlectl.strategies.damping_gain import (GAIN_MARGIN_MIN_DB, PEAK_SENSITIVITY_MAX,
                                                PHASE_MARGIN_MIN_DEG, margin_gain)
from throttlectl.strategies.ranges import MAX_PREDICTION_S, check_range
from throttlectl.strategies.requests import RequestLimits



class ActiveDamping:
    """PD active damping on the engine-wheel speed difference (see the module docstring).

    Parameters
    ----------
    kp_Nms_per_rad : float
        Proportional gain [N m s/rad], >= 0.
    kd_Nms2_per_rad : float
        Derivative gain [N m s^2/rad], >= 0.
    torque_min_Nm, torque_max_Nm : float
        Engine torque range [N m].
    sample_time_s : float
    observer : KalmanObserver or None
        Observer through the torque path for the Smith predictor; None: the PD acts on the
        measured speed difference (the classic law).
    prediction_steps : int
        ``h`` >= 0, ECU samples ahead the speed difference is predicted (needs ``observer``);
        with the fast path modelled, for the total request.
    design_torque_path : TorquePath or None
        The torque path designed on (the observer's; ideal for the classic law).
    air_prediction_steps : int or None
        With the fast path modelled: the air request is the same PD law on the speed difference
        predicted this many samples ahead (its lead over the air path), so that the air torque
        follows the total and the fast path keeps its authority; None: the driver's demand.
    speed_row : (ndarray, ndarray) or None
        ``(row, held)``: the speed difference the PD acts on is ``row @ x + held @ u_prev``
        (observer state, requests held; needs ``observer``); None: engine minus wheel speed.
        :func:`slow_speed_row` residualises the modes above a cut-off.

    Attributes
    ----------
    uses_fast_path : bool
        The PD drives the fast path (the observer models it).
    """

    def __init__(self, kp_Nms_per_rad: float, kd_Nms2_per_rad: float = 0.0,
                 torque_min_Nm: float = -4.0, torque_max_Nm: float = 40.0,
                 sample_time_s: float = 0.01, observer: KalmanObserver | None = None,
                 prediction_steps: int = 0, design_torque_path: TorquePath | None = None,
                 air_prediction_steps: int | None = None, speed_row: np.ndarray | None = None):
        if kp_Nms_per_rad < 0 or kd_Nms2_per_rad < 0:
            raise ControllerFileError(DESIGN_SOURCE, "kp_Nms_per_rad",
                                      "active damping gains must be >= 0")
        check_range(kp_Nms_per_rad, "kp_Nms_per_rad", "kp_Nms_per_rad")
        check_range(kd_Nms2_per_rad, "kd_Nms2_per_rad", "kd_Nms2_per_rad")
        if torque_min_Nm >= torque_max_Nm:
            raise ControllerFileError(DESIGN_SOURCE, "torque_min_Nm",
                                      "torque_min_Nm must be below torque_max_Nm")
        self.kp, self.kd = float(kp_Nms_per_rad), float(kd_Nms2_per_rad)
        self.limits = (float(torque_min_Nm), float(torque_max_Nm))
        self.sample_time_s = float(sample_time_s)
        self.name = f"active damping Kp={self.kp:g} Kd={self.kd:g}"
        self._previous = np.zeros(2)
        for key, steps in (("prediction_steps", prediction_steps),
                           ("air_prediction_steps", air_prediction_steps or 0)):
            if steps < 0 or (steps and observer is None):
                raise ControllerFileError(DESIGN_SOURCE, key, f"{key} must be >= 0 and needs "
                                                              "an observer")
            reason = prediction_reason(steps, sample_time_s)
            if reason:
                raise ControllerFileError(DESIGN_SOURCE, key, f"{steps}: {reason}")
        self.observer = observer
        self.prediction_steps = int(prediction_steps)
        self.air_prediction_steps = air_prediction_steps
        self.uses_fast_path = False
        if observer is not None:
            self.design_torque_path = observer.model.torque_path
        else:
            self.design_torque_path = design_torque_path or TorquePath.ideal()
        if observer is None:
            return
        m = observer.model
        self.uses_fast_path = m.path.fast is not None
        self.name += f" Smith h={self.prediction_steps}"
        if self.uses_fast_path:
            self.name += " (fast path"
            if air_prediction_steps is not None:
                self.name += f", air h={air_prediction_steps}"
            self.name += ")"
        self._requests = RequestLimits(m, *self.limits)
        if speed_row is None:
            c, held = m.C[0] - m.C[1], np.zeros(m.n_inputs)
        else:
            c, held = (np.asarray(r, dtype=float) for r in speed_row)
        horizons = [self.prediction_steps]
        if self.uses_fast_path and air_prediction_steps is not None:
            horizons.append(int(air_prediction_steps))
        # dw^_{k+h|k} = c (A^h x_k|k + sum_{j<h} A^j B u_{k-1}): the later requests held.
        rows = [_held_prediction(m.A, m.B, c, h) for h in horizons]
        self._predict_state = np.array([r[0] for r in rows])
        self._predict_held = np.array([r[1] + held for r in rows])

    def linear_controller(self):
        """The law as a discrete ``control.StateSpace`` (inputs the measured speeds and the
        demand, outputs the requests), valid while no limit acts
        (:func:`throttlectl.strategies.linear_form.active_damping_controller`)."""
        from throttlectl.strategies.linear_form import active_damping_controller

        return active_damping_controller(self)

    def speed_difference(self, measurement) -> float:
        """Engine minus wheel speed, both on the engine shaft [rad/s]; a
        :class:`~throttlectl.errors.SimulationError` naming the strategy if either is missing or
        not finite (:func:`~throttlectl.strategies.observer.measured`)."""
        engine, wheel = measured(measurement, self.name, MEASURED)
        return float(engine - wheel)

    def reset(self, demand_Nm, measurement):
        measured(measurement, self.name, MEASURED)
        if self.observer is not None:
            self._u_prev = self._requests.steady(float(demand_Nm))
            self.observer.reset(float(demand_Nm), measurement,
                                self._u_prev if self.uses_fast_path else None)
            self._previous = self._predicted(self.observer.x)
        else:
            self._previous = np.array([self.speed_difference(measurement)])

    def _predicted(self, x) -> np.ndarray:
        return self._predict_state @ x + self._predict_held @ self._u_prev

    def step(self, demand_Nm, measurement):
        if self.observer is not None:
            measured(measurement, self.name, MEASURED)
            x = self.observer.correct(measurement)
            dw = self._predicted(x)
        else:
            dw = np.array([self.speed_difference(measurement)])
        rate = (dw - self._previous) / self.sample_time_s
        self._previous = dw
        u = float(demand_Nm) - self.kp * dw - self.kd * rate
        if self.observer is None:
            return min(self.limits[1], max(self.limits[0], float(u[0])))
        if self.uses_fast_path:
            air = float(u[1]) if len(u) > 1 else float(demand_Nm)
            wanted = np.array([air, float(u[0])])
        else:
            wanted = u[:1]
        safe = self._requests.project(wanted, self._u_prev, x)
        self._u_prev = safe
        self.observer.predict(safe)
        if self.uses_fast_path:
            return TorqueRequest(float(safe[0]), float(safe[1]))
        return float(safe[0])


def _held_prediction(A: np.ndarray, B: np.ndarray, row: np.ndarray, h: int):
    """``(row A^h, row sum_{j<h} A^j B)``: ``row`` of the state ``h`` samples ahead with the
    requests held."""
    state = row.copy()
    held = np.zeros(B.shape[1])
    for _ in range(h):
        held = held + state @ B
        state = state @ A
    return state, held


class LQGController:
    """Steady Kalman filter + LQR on the reduced model (see the module docstring).

    Parameters
    ----------
    plant : Plant
    settings : MPCSettings
        Weights and hard limits (the horizon and soft limits are not used).
    sample_time_s : float
    noise : NoiseModel
    cutoff_hz : float
    torque_path : TorquePath or None
        Torque path included in the observer and the LQR model; None: the plant's own.
    use_fast : bool
        Use the torque path's fast path, if it has one.
    shaft : str or None
        Element whose torque the design watches (None: the one downstream of the engine).
    """

    def __init__(self, plant, settings: MPCSettings, sample_time_s: float = 0.01,
                 noise: NoiseModel = NoiseModel(), cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                 torque_path: TorquePath | None = None, use_fast: bool = True,
                 shaft: str | None = None):
        self.sample_time_s = float(sample_time_s)
        self.settings = settings
        self.design_torque_path = plant.torque_path if torque_path is None else torque_path
        self.model = reduce_model(plant, sample_time_s, cutoff_hz, self.design_torque_path,
                                  use_fast, shaft)
        self.uses_fast_path = self.model.fast is not None
        self.problem = make_problem(self.model, settings)
        self.observer = KalmanObserver(plant, sample_time_s, noise, self.design_torque_path,
                                       use_fast)
        self.limits = RequestLimits(self.observer.model, settings.torque_min_Nm,
                                    settings.torque_max_Nm, settings.rate_max_Nm_per_s)
        self.name = "lqg (fast path)" if self.uses_fast_path else "lqg"
        self.saturated_steps = 0

    def reset(self, demand_Nm, measurement):
        measured(measurement, self.name, MEASURED)
        self.u_prev = self.limits.steady(float(demand_Nm))
        self.observer.reset(float(demand_Nm), measurement,
                            self.u_prev if self.uses_fast_path else None)
        self.saturated_steps = 0

    def step(self, demand_Nm, measurement):
        measured(measurement, self.name, MEASURED)
        x = self.observer.correct(measurement)
        z = self.model.projection @ x[:-1]
        p = self.problem.parameter(z, self.u_prev, demand_Nm, float(x[-1]))
        n, pu = self.model.n_states, self.model.n_inputs
        xi = p[:n + pu]
        u = p[n + pu:n + 2 * pu] + xi[n:] - self.problem.K @ xi
        safe = self.limits.project(u, self.u_prev, x)
        if np.max(np.abs(safe - u)) > 1e-6:
            self.saturated_steps += 1
        self.u_prev = safe
        self.observer.predict(safe)
        if pu == 1:
            return float(safe[0])
        return TorqueRequest(float(safe[0]), float(safe[1]))

    def diagnostics(self) -> dict:
        return {"saturated_steps": self.saturated_steps}

    def linear_controller(self):
        """Kalman filter + LQR as a discrete ``control.StateSpace`` (inputs the measured speeds
        and the demand, outputs the requests), valid while no limit acts
        (:func:`throttlectl.strategies.linear_form.lq_controller`)."""
        from throttlectl.strategies.linear_form import lq_controller

        return lq_controller(self.observer, self.model, self.problem, self.sample_time_s,
                             f"{self.name} (linear)")


# ---- controller files ---------------------------------------------------------------------------
AD_KEYS = ("kp_Nms_per_rad", "kd_Nms2_per_rad", "prediction_steps",
           "air_prediction_steps", "kp_max_Nms_per_rad", "gain_margin_min_db",
           "phase_margin_min_deg", "peak_sensitivity_max", "cutoff_hz") + NOISE_KEYS + PATH_KEYS
AUTO_ONLY = ("kp_max_Nms_per_rad", "gain_margin_min_db", "phase_margin_min_deg",
             "peak_sensitivity_max")
LQG_SKIP = ("horizon", "jerk_max_mps3", "shaft_torque_max_Nm", "slack_weight",
            "slack_linear_weight")
LQG_KEYS = tuple(k for k in SETTINGS_KEYS if k not in LQG_SKIP) + MODEL_KEYS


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
    with ``phi = atan(w tau)`` the manifold lag's phase at the first mode's damped frequency
    ``w`` (``tau`` itself if the plant has no oscillatory mode)."""
    tau = path.time_constant_s
    lead = tau
    mode = plant.modes().first_mode if plant is not None and tau > 0 else None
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


def prediction_reason(steps: int, sample_time_s: float) -> str | None:
    """Why a Smith-predictor lead of ``steps`` ECU samples is implausible, or None."""
    if steps * sample_time_s <= MAX_PREDICTION_S * (1.0 + 1e-12):
        return None
    limit = int(math.floor(MAX_PREDICTION_S / sample_time_s + 1e-9))
    return (f"a lead of {steps * sample_time_s:g} s at Ts = {sample_time_s:g} s; at most "
            f"{MAX_PREDICTION_S:g} s ({limit} samples)")


def build_lqg(params: dict, context: DesignContext, source: str) -> LQGController:
    """``type = "lqg"``: weights, hard limits, observer noise, ``cutoff_hz``,
    ``use_fast_path``, ``shaft_torque_element``."""
    check_design_keys(params, LQG_KEYS, source)
    plant = require_plant(context, source)
    settings = mpc_settings(params, plant, source)
    path = context.torque_path(source)
    noise, cut = noise_model(params, source), cutoff(params, source)
    fast, element = use_fast_path(params, source), shaft(params, plant, source)
    with design_errors(source):
        return LQGController(plant, settings, context.sample_time_s, noise, cut, path, fast,
                             element)

