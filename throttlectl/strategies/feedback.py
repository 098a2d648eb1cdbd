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
:func:`~throttlectl.strategies.active_damping_file.air_lead_steps`). With a **fast path** (spark
retard or an e-machine, :mod:`throttlectl.strategies.torque_model`) the PD law is the *total*
request, predicted over the fast path's delay (``"auto"``: ``D_f / Ts`` rounded down or up,
whichever loop has the better margins, :func:`~throttlectl.strategies.active_damping_file.fast_leads`) and projected on
its authority around the air torque (:class:`~throttlectl.strategies.requests.RequestLimits`); the
air request is the same PD law predicted over the air path's lead (``air_prediction_steps``,
``"auto"`` as above), so that the air torque follows the total and the fast path keeps its
authority where a shuffle needs more than the spark reserve (first gear), or the driver's
demand (``air_prediction_steps = "demand"``). The strategy then returns a
:class:`~throttlectl.plant.torque_path.TorqueRequest`.

``kp_Nms_per_rad = "auto"`` (the bundled file) takes the largest gain up to
``kp_max_Nms_per_rad`` whose loop keeps stated gain and phase margins on the design plant with its
torque path (:mod:`throttlectl.strategies.damping_gain`; the file's rules:
:mod:`throttlectl.strategies.active_damping_file`).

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
from throttlectl.strategies.design_context import DesignContext
from throttlectl.strategies.parameters import design_errors
from throttlectl.strategies.mpc.config import (MODEL_KEYS, SETTINGS_KEYS, check_design_keys,
                                               cutoff, mpc_settings, noise_model, require_plant,
                                               shaft, use_fast_path)
from throttlectl.strategies.mpc.model import DEFAULT_CUTOFF_HZ, reduce_model
from throttlectl.strategies.mpc.problem import MPCSettings, make_problem
from throttlectl.strategies.observer import MEASUREMENTS as MEASURED
from throttlectl.strategies.observer import KalmanObserver, NoiseModel, measured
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
LQG_SKIP = ("horizon", "jerk_max_mps3", "shaft_torque_max_Nm", "slack_weight",
            "slack_linear_weight")
LQG_KEYS = tuple(k for k in SETTINGS_KEYS if k not in LQG_SKIP) + MODEL_KEYS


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

