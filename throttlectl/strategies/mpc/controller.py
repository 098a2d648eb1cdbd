"""The MPC strategy: Kalman filter -> parameter -> QP -> torque command, never crashing.

Each ECU step: (1) the observer corrects its estimate with the measured speeds; (2) the QP's
parameter ``p`` is an affine function of the estimate, the requests sent last, the demand
(clipped to the requests' ranges) and the reference model's state
(:meth:`MPCController.parameter_map`, the matrices an ECU implementation needs); (3) the backend
solves the QP; (4) the first move is projected on the hard limits (or a fallback replaces it);
then the reference model and the observer are propagated.

If the solve fails (infeasible, not converged, or the solver raised its own error,
:class:`~throttlectl.strategies.mpc.solution.SolverError`) the command is
the previous plan shifted by one sample, else (no plan left) the demand through a ZV
input shaper on the design mode (:mod:`throttlectl.strategies.shapers`), never the raw demand,
which excites the shuffle. The shaper runs on the demand at every step, solved or not, so its
state is that of a shaper that has always run and switching to it is bumpless. Any other
exception from a backend is a programming error and propagates. Whatever the source, the
command is finally projected on the hard limits (torque range and rate), so the engine never
receives an infeasible command.

Diagnostics count separately: ``constraint_violations``, the QP solutions whose first move lies
beyond a hard limit (by more than :data:`LIMIT_TOL_Nm`) *before* the projection, with the
largest excess ``max_violation_Nm``; ``limit_projections``, the commands (of any source) the
projection changed.

A missing or non-finite measured speed is a :class:`~throttlectl.errors.SimulationError` naming
the strategy, raised before the observer or a solver sees it
(:func:`~throttlectl.strategies.observer.measured`); a backend given a non-finite QP parameter
returns a failed solve without calling its solver.

With the fast path modelled (:mod:`throttlectl.strategies.torque_model`) each plan holds the air
and the total request; the strategy returns a
:class:`~throttlectl.plant.torque_path.TorqueRequest` ``(air_Nm, total_Nm)``, the total projected
on the fast path's authority around the air torque predicted for the sample it acts at.
"""

from __future__ import annotations

import time

import numpy as np

from throttlectl.errors import design_error
from throttlectl.plant.torque_path import TorquePath, TorqueRequest
from throttlectl.strategies.mpc.casadi_backend import CasadiBackend
from throttlectl.strategies.mpc.daqp_backend import DAQPBackend
from throttlectl.strategies.mpc.model import DEFAULT_CUTOFF_HZ, reduce_model
from throttlectl.strategies.mpc.osqp_backend import OSQPBackend, OSQPOptions
from throttlectl.strategies.mpc.problem import MPCSettings, ParameterMap, make_problem
from throttlectl.strategies.mpc.reference import ReferenceModel
from throttlectl.strategies.mpc.solution import Solution, SolverError
from throttlectl.strategies.shapers import InputShaper, zv
from throttlectl.strategies.observer import KalmanObserver, NoiseModel, measured
from throttlectl.strategies.requests import RequestLimits
from throttlectl.strategies.torque_model import reference_requests

BACKENDS = ("osqp", "casadi", "daqp")
LIMIT_TOL_Nm = 1e-6
"""A command beyond a hard limit by more than this [N m] is a violation."""


def make_backend(problem, backend: str, formulation: str = "condensed",
                 qp_plugin: str = "qpoases", osqp_options: OSQPOptions | None = None):
    """The solver backend ``"osqp"`` (``formulation`` condensed/sparse, ``osqp_options``),
    ``"casadi"`` (``qp_plugin`` qpoases/osqp) or ``"daqp"`` (condensed) of ``problem`` (an
    :class:`~.problem.MPCProblem` or a :class:`~.linear_mpc.LinearMPC`: anything with
    ``qp(formulation)`` and ``n_parameters``)."""
    if backend == "osqp":
        if osqp_options is not None:
            return OSQPBackend(problem, formulation, osqp_options)
        return OSQPBackend(problem, formulation)
    if backend == "casadi":
        return CasadiBackend(problem, qp_plugin)
    if backend == "daqp":
        return DAQPBackend(problem, formulation)
    raise design_error("backend", f"expected one of {', '.join(BACKENDS)}, got {backend!r}")


def project_on_limits(u: float, u_prev: float, settings: MPCSettings, ts: float) -> float:
    """Nearest torque [N m] within [M_f, M_max] and within the rate limit of ``u_prev``.

    The two intervals always intersect when ``u_prev`` is itself within the range."""
    dr = settings.rate_max_Nm_per_s * ts
    lo = max(settings.torque_min_Nm, u_prev - dr)
    hi = min(settings.torque_max_Nm, u_prev + dr)
    return min(hi, max(lo, u))


class MPCController:
    """Anti-jerk MPC strategy (the simulation's strategy protocol).

    Parameters
    ----------
    plant : Plant
        Design model (the control-oriented model is estimated, its reduction predicted).
    settings : MPCSettings
    sample_time_s : float
        ECU period [s].
    backend : {"osqp", "casadi", "daqp"}
    formulation : {"condensed", "sparse"}
        For OSQP.
    qp_plugin : {"qpoases", "osqp"}
        For CasADi.
    noise : NoiseModel
        Kalman filter design.
    cutoff_hz : float
        Model reduction cut-off [Hz].
    name : str
    torque_path : TorquePath or None
        The torque path the observer and the prediction model include; None: the plant's own.
        The observer carries the requests in the delay registers, so each QP starts from the
        requests already sent.
    use_fast : bool
        Use the torque path's fast path, if it has one.
    shaft : str or None
        Element whose torque the design watches (None: the one downstream of the engine).
    fallback_mode : Mode or None
        Mode (``natural_frequency_hz`` [Hz], ``damping_ratio`` [-]) of the fallback ZV shaper;
        None: the design plant's shuffle mode. A plant without an oscillatory mode falls back
        to the demand's steady requests.
    reference_model : ReferenceModel
        How the desired acceleration follows the demand's steady acceleration
        (:mod:`~throttlectl.strategies.mpc.reference`); default ``"step"``.

    Attributes
    ----------
    design_torque_path : TorquePath
        The torque path designed on.
    uses_fast_path : bool
    """

    def __init__(self, plant, settings: MPCSettings, sample_time_s: float = 0.01,
                 backend: str = "osqp", formulation: str = "condensed",
                 qp_plugin: str = "qpoases", noise: NoiseModel = NoiseModel(),
                 cutoff_hz: float = DEFAULT_CUTOFF_HZ, name: str | None = None,
                 torque_path: TorquePath | None = None, use_fast: bool = True,
                 shaft: str | None = None, fallback_mode=None,
                 reference_model: ReferenceModel = ReferenceModel()):
        self.sample_time_s = float(sample_time_s)
        self.design_torque_path = plant.torque_path if torque_path is None else torque_path
        self.model = reduce_model(plant, sample_time_s, cutoff_hz, self.design_torque_path,
                                  use_fast, shaft)
        self.uses_fast_path = self.model.fast is not None
        self.problem = make_problem(self.model, settings, reference_model)
        self.reference_model = reference_model
        self._map = self.problem.parameter_map()
        self.settings = settings
        self.backend = make_backend(self.problem, backend, formulation, qp_plugin)
        self.observer = KalmanObserver(plant, sample_time_s, noise, self.design_torque_path,
                                       use_fast)
        self.limits = RequestLimits(self.observer.model, settings.torque_min_Nm,
                                    settings.torque_max_Nm, settings.rate_max_Nm_per_s)
        self.name = name or f"mpc ({backend}, N={settings.horizon})"
        mode = plant.modes().shuffle_mode if fallback_mode is None else fallback_mode
        self.fallback_shaper = None if mode is None else InputShaper.from_shaper(
            zv(mode.natural_frequency_hz, mode.damping_ratio), self.sample_time_s,
            name=f"zv {mode.natural_frequency_hz:.3g} Hz (MPC fallback)")
        self._reset_counters()

    def _reset_counters(self):
        self.solver_failures = 0
        self.fallback_shifted = 0
        self.fallback_shaped = 0
        self.constraint_violations = 0
        self.max_violation_Nm = 0.0
        self.projections = 0
        self.last_status = ""
        self.solve_times_s: list[float] = []
        self.plan: np.ndarray | None = None
        self.plan_index = 0
        self._warm: tuple | None = None

    def reset(self, demand_Nm, measurement):
        measured(measurement, self.name)
        self._reset_counters()
        # The solver's own state (OSQP: iterates, adapted rho) must not outlive a run: a reset
        # controller runs as a fresh one (test wrappers of a backend may have no reset).
        solver_reset = getattr(self.backend, "reset", None)
        if solver_reset is not None:
            solver_reset()
        self.u_prev = self.limits.steady(float(demand_Nm))
        if self.fallback_shaper is not None:
            self.fallback_shaper.reset(float(demand_Nm))
        self.observer.reset(float(demand_Nm), measurement,
                            self.u_prev if self.uses_fast_path else None)
        # The reference model starts at rest at the steady acceleration of the initial demand.
        u_ref = self._u_ref(demand_Nm)
        self.reference_state = self.reference_model.steady_state(
            self.problem.target_acceleration(u_ref, self.observer.load_torque_Nm),
            self.sample_time_s)

    def _u_ref(self, demand_Nm) -> np.ndarray:
        """The demand clipped to each request's range [N m] (the map's ``u_ref``)."""
        s = self.settings
        return reference_requests(self.model.fast, float(demand_Nm), s.torque_min_Nm,
                                  s.torque_max_Nm)

    def parameter_map(self) -> ParameterMap:
        """The affine map of the step before the QP (:class:`~.problem.ParameterMap`):
        ``p = M_x x^ + M_u u_prev + M_r u_ref + M_s s_ref`` and the reference model's update."""
        return self._map

    def step(self, demand_Nm, measurement):
        measured(measurement, self.name)  # never hand a NaN to a solver (module docstring)
        x = self.observer.correct(measurement)
        u_ref = self._u_ref(demand_Nm)
        p = self._map.parameter(x, np.atleast_1d(self.u_prev), u_ref, self.reference_state)
        self.reference_state = self._map.reference_update(x, u_ref, self.reference_state)
        pu = self.model.n_inputs
        # The fallback shaper always runs, so that its state is current when it is needed.
        shaped = (float(demand_Nm) if self.fallback_shaper is None
                  else self.fallback_shaper.step(float(demand_Nm)))
        t0 = time.perf_counter()
        try:
            sol = self.backend.solve(p, *(self._warm or (None, None)))
        except SolverError as exc:  # only the solver's own errors: a bug must surface
            sol = Solution(False, str(exc))
        self.solve_times_s.append(time.perf_counter() - t0)
        self.last_status = sol.status
        if sol.ok:
            self.plan = u_ref + np.asarray(sol.moves).reshape(-1, pu)
            self.plan_index = 0
            u = self.plan[0].copy()
            self._warm = self._shifted_warm_start(sol)
        else:
            self.solver_failures += 1
            self._warm = None
            if self.plan is not None and self.plan_index + 1 < len(self.plan):
                self.plan_index += 1
                u = self.plan[self.plan_index].copy()
                self.fallback_shifted += 1
            else:
                u = np.atleast_1d(self.limits.steady(shaped)).astype(float)
                self.fallback_shaped += 1
        safe = self.limits.project(u, self.u_prev, x)
        excess = float(np.max(np.abs(safe - u)))
        if excess > LIMIT_TOL_Nm:
            self.projections += 1
            if sol.ok:  # the QP's own answer broke a hard limit (counted before projection)
                self.constraint_violations += 1
                self.max_violation_Nm = max(self.max_violation_Nm, excess)
        self.u_prev = safe
        self.observer.predict(safe)
        if pu == 1:
            return float(safe[0])
        return TorqueRequest(float(safe[0]), float(safe[1]))

    def _shifted_warm_start(self, sol):
        """Previous solution shifted one sample (inputs and, for the sparse form, states)."""
        if sol.x is None or getattr(self.backend, "formulation", "") == "" or \
                not isinstance(self.backend, OSQPBackend):
            return None
        x = sol.x.copy()
        N, pu = self.settings.horizon, self.model.n_inputs
        x[:(N - 1) * pu] = sol.x[pu:N * pu]
        if self.backend.formulation == "sparse":
            n = self.model.n_states
            states = sol.x[N * pu:N * pu + N * n].reshape(N, n)
            x[N * pu:N * pu + (N - 1) * n] = states[1:].ravel()
        return x, None

    def linear_controller(self):
        """The unconstrained equivalent: Kalman filter + the infinite-horizon LQR of the
        problem's weights and terminal cost (:func:`~throttlectl.strategies.mpc.problem.lqr_move`)
        as a discrete ``control.StateSpace`` (inputs the measured speeds and the demand, outputs
        the requests; :func:`throttlectl.strategies.linear_form.lq_controller`)."""
        from throttlectl.strategies.linear_form import lq_controller

        return lq_controller(self.observer, self.model, self.problem, self.sample_time_s,
                             f"{self.name} unconstrained (linear)")

    def diagnostics(self) -> dict:
        """Counts merged into the run's scores."""
        times = np.array(self.solve_times_s) * 1e3
        return {
            "solver_failures": self.solver_failures,
            "constraint_violations": self.constraint_violations,
            "fallback_shifted_plan": self.fallback_shifted,
            "fallback_shaper": self.fallback_shaped,
            "limit_projections": self.projections,
            "max_violation_Nm": self.max_violation_Nm,
            "solve_median_ms": float(np.median(times)) if times.size else float("nan"),
            "solve_max_ms": float(times.max()) if times.size else float("nan"),
        }
