"""The anti-jerk MPC: one instance of the general linear MPC (:mod:`.linear_mpc`).

Model: the reduced control model :class:`~throttlectl.strategies.mpc.model.ControlModel` (first
torsional mode and tire-slip pole, fast modes residualised; outputs resolved from the plant by
role), written as a discrete ``control.StateSpace`` (:func:`antijerk_system`) with the requests
as planned inputs, the load torque ``d`` (observer estimate) as a held input and the outputs
``vehicle_accel_mps2`` ``a`` [m/s^2], the shaft torque ``tau`` [N m] (the element downstream of
the engine, the clutch in Example 31.1) and, with the fast path, the fast contribution
``fast_contribution_Nm`` ``c = T - T_a`` just before the sample [N m].

Reference from the pedal: the driver's torque demand ``u_r`` (clipped to [M_f, M_max]; with a
fast path, the requests' reference ``u_ref`` is the demand clipped to each request's range,
:func:`~throttlectl.strategies.torque_model.reference_requests`) defines the steady motion
``z_r = (I - A)^-1 (B u_ref + E d)``, the uniformly accelerating driveline; its outputs
``(a_t, tau_r, c_r)`` are the targets (for the rigid driveline ``a_t = R_e tau (u_r - d) / J_tot``,
Eq. 31.36). The acceleration is tracked to the desired acceleration of a *reference model*
(:mod:`.reference`, the calibrator's feel; ``"step"``: ``a_t`` itself), the shaft torque and the
fast contribution to their steady values.

Terms and constraints (:mod:`.terms`)::

    TrackOutput(a, q_a, preview)  TrackOutput(tau, q_tau)  TrackOutput(c, q_c)
    PenaliseMove(air, rho)        PenaliseMove(total, rho_f)
    InputLimit(air, M_f, M_max)   (fast path: the air range less the reserve, the total range)
    InputMoveLimit(air, r_max)                               hard
    OutputMoveLimit(a, j_max, soft)   OutputLimit(tau, -tau_max, tau_max, soft)
    OutputLimit(c, c_min, c_max)      OutputMoveLimit(c, r_c)   hard (fast path)

with the Riccati terminal cost around the target ``(z_r, u_ref)``, so the unconstrained MPC is
the infinite-horizon LQR (:func:`lqr_move`). The instance's own parameter, in which its QP is
written (:meth:`MPCProblem.qp`), keeps the deviations from the steady motion::

    p = (z~_0, u~_{-1}, u_ref, d, s_ref)      z~ = z - z_r,  u~ = u - u_ref

(``s_ref`` the reference model's state, absent for ``"step"``) and the QP's variables are the
deviations ``u~_k`` (and ``z~_k``, sparse): the general QP substituted
(:meth:`~.qp.RawQP.substituted`), so the solvers see a small, centred problem. The controller's
``p`` is an affine map of the observer state, the previous requests, ``u_ref`` and ``s_ref``
(:meth:`MPCProblem.parameter_map`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import control
import numpy as np

from throttlectl.errors import design_error
from throttlectl.strategies.mpc.linear_mpc import FORMULATIONS, LinearMPC
from throttlectl.strategies.mpc.model import ControlModel
from throttlectl.strategies.mpc.qp import ParametricQP, check_size
from throttlectl.strategies.mpc.reference import ReferenceModel
from throttlectl.strategies.mpc.settings import MPCSettings, SettingsError
from throttlectl.strategies.mpc.terms import (InputLimit, InputMoveLimit, OutputLimit,
                                              OutputMoveLimit, PenaliseMove, Soft, TrackOutput)
from throttlectl.strategies.torque_model import reference_requests

ACCEL = "vehicle_accel_mps2"
FAST = "fast_contribution_Nm"
LOAD = "load_Nm"

__all__ = ["FORMULATIONS", "MPCProblem", "MPCSettings", "ParameterMap", "ParametricQP",
           "SettingsError", "antijerk_mpc", "antijerk_system", "augmented_dynamics", "lqr_move",
           "make_problem", "move_weights", "stage_weight"]


def move_weights(model, settings) -> np.ndarray:
    """``(p,)`` weights of the moves of each request."""
    return np.array([settings.move_weight] + [settings.fast_move_weight] * (model.n_inputs - 1))


def antijerk_system(model: ControlModel) -> control.StateSpace:
    """The control model as a discrete ``control.StateSpace``: inputs the requests and
    ``load_Nm``; outputs ``vehicle_accel_mps2``, the shaft torque and (fast path)
    ``fast_contribution_Nm`` (module docstring)."""
    ia, it = model.accel_row, model.shaft_row
    C, D, F = model.C[[ia, it]], model.D[[ia, it]], model.F[[ia, it]]
    outputs = [ACCEL, model.output_names[it]]
    if model.fast is not None:
        C = np.vstack([C, model.fast_row])
        D, F = np.vstack([D, np.zeros(model.n_inputs)]), np.append(F, 0.0)
        outputs.append(FAST)
    return control.ss(model.A, np.column_stack([model.B, model.E]), C,
                      np.column_stack([D, F]), model.sample_time_s,
                      inputs=[*model.input_names, LOAD], outputs=outputs, name="antijerk")


def antijerk_mpc(model: ControlModel, settings: MPCSettings,
                 reference: ReferenceModel = ReferenceModel()) -> LinearMPC:
    """The anti-jerk MPC as a :class:`LinearMPC` in physical coordinates (module docstring)."""
    s = settings
    system = antijerk_system(model)
    air, inputs = model.input_names[0], model.input_names
    shaft = model.output_names[model.shaft_row]
    terms = []
    if s.accel_weight > 0:
        terms.append(TrackOutput(ACCEL, s.accel_weight, preview=reference.kind != "step"))
    if s.oscillation_weight > 0:
        terms.append(TrackOutput(shaft, s.oscillation_weight))
    if model.fast is not None and s.fast_weight > 0:
        terms.append(TrackOutput(FAST, s.fast_weight))
    terms += [PenaliseMove(u, w) for u, w in zip(inputs, move_weights(model, s))]
    bounds = _input_bounds(model, s)
    cons = [InputLimit(u, *b) for u, b in zip(inputs, bounds)]
    cons.append(InputMoveLimit(air, s.rate_max_Nm_per_s))
    slack = Soft(s.slack_weight, s.slack_linear_weight)
    if math.isfinite(s.jerk_max_mps3):
        cons.append(OutputMoveLimit(ACCEL, s.jerk_max_mps3, slack))
    if math.isfinite(s.shaft_torque_max_Nm):
        cons.append(OutputLimit(shaft, -s.shaft_torque_max_Nm, s.shaft_torque_max_Nm, slack))
    if model.fast is not None:
        cons.append(OutputLimit(FAST, model.fast.lower_Nm, model.fast.upper_Nm))
        if math.isfinite(model.fast.rate_Nm_per_s):
            cons.append(OutputMoveLimit(FAST, model.fast.rate_Nm_per_s))
    return LinearMPC(system, inputs, terms, cons, s.horizon, terminal="riccati")


def _input_bounds(model, s) -> np.ndarray:
    if model.fast is None:
        return np.array([(s.torque_min_Nm, s.torque_max_Nm)], dtype=float)
    return np.array([model.fast.air_range(s.torque_min_Nm, s.torque_max_Nm),
                     model.fast.total_range(s.torque_min_Nm, s.torque_max_Nm)], dtype=float)


@dataclass(frozen=True)
class ParameterMap:
    """The controller's step before the QP, as matrices (for code generation)::

        p      = M_x x^ + M_u u_prev + M_r u_ref + M_s s_ref
        s_ref+ = A_s s_ref + B_x x^ + B_r u_ref          (after the solve)

    ``x^`` the observer's corrected state (load estimate last) [its units], ``u_prev`` the
    requests sent last [N m], ``u_ref`` the demand clipped to each request's range [N m]
    (:func:`~throttlectl.strategies.torque_model.reference_requests`: the demand itself inside
    the range), ``s_ref`` the reference model's state. The first request sent is
    ``u_ref + u~_0``, ``u~_0`` the QP's first move (``ParametricQP.first_move``)."""

    M_x: np.ndarray
    M_u: np.ndarray
    M_r: np.ndarray
    M_s: np.ndarray
    A_s: np.ndarray
    B_x: np.ndarray
    B_r: np.ndarray

    def parameter(self, x_hat, u_prev, u_ref, s_ref) -> np.ndarray:
        return self.M_x @ x_hat + self.M_u @ u_prev + self.M_r @ u_ref + self.M_s @ s_ref

    def reference_update(self, x_hat, u_ref, s_ref) -> np.ndarray:
        return self.A_s @ s_ref + self.B_x @ x_hat + self.B_r @ u_ref


@dataclass(frozen=True, eq=False)
class MPCProblem:
    """The anti-jerk MPC on a control model.

    Attributes
    ----------
    model : ControlModel
    settings : MPCSettings
    Q : ndarray
        Stage weight on ``xi = (z~, u~_prev)``.
    P : ndarray
        Terminal weight (Riccati solution).
    K : ndarray (p, n + p)
        LQR gain: ``u~_k - u~_{k-1} = -K xi_k``.
    linear : LinearMPC
        The general problem it is an instance of.
    reference_model : ReferenceModel
    """

    model: ControlModel
    settings: MPCSettings
    Q: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    linear: LinearMPC = field(repr=False, default=None)
    reference_model: ReferenceModel = ReferenceModel()

    @property
    def n_inputs(self) -> int:
        return self.model.n_inputs

    @property
    def n_states(self) -> int:
        """States of the control model (the sparse formulation's state block per sample)."""
        return self.model.n_states

    @property
    def horizon(self) -> int:
        return self.settings.horizon

    @property
    def n_reference_states(self) -> int:
        return self.reference_model.n_states

    @property
    def n_parameters(self) -> int:
        return self.model.n_states + 2 * self.n_inputs + 1 + self.n_reference_states

    @property
    def input_bounds(self) -> np.ndarray:
        """``(p, 2)`` hard range of each request [N m]: the engine's for the air request, the
        fast path's total range for the total request."""
        return self.linear.hard_bounds()

    @property
    def input_rates(self) -> np.ndarray:
        """``(p,)`` hard rate limit of each request [N m/s] (``inf`` for the total request: the
        fast path's own rate limit acts on its contribution)."""
        return self.linear.hard_rates()

    # ---- parameter -------------------------------------------------------------------------
    def reference(self, demand_Nm: float, load_Nm: float) -> tuple[np.ndarray, np.ndarray]:
        """Steady state ``z_r`` and requests ``u_ref`` [N m] the demand asks for (clipped to the
        limits)."""
        s = self.settings
        u_ref = reference_requests(self.model.fast, demand_Nm, s.torque_min_Nm, s.torque_max_Nm)
        return self.model.steady_state(u_ref, load_Nm), u_ref

    def target_acceleration(self, u_ref, load_Nm: float) -> float:
        """``a_t`` [m/s^2]: the steady acceleration of requests ``u_ref`` and load ``d``."""
        g = self._steady_output_rows[0]
        return float(g[:self.n_inputs] @ np.atleast_1d(u_ref) + g[-1] * load_Nm)

    def parameter(self, z: np.ndarray, u_prev_Nm, demand_Nm: float, load_Nm: float,
                  reference_state=None) -> np.ndarray:
        """Parameter ``p = (z~_0, u~_prev, u_ref, d, s_ref)`` for reduced state ``z``, previous
        requests ``u_prev_Nm`` [N m] (a number or one per input), driver demand [N m], load
        torque [N m] and the reference model's state (None: at rest at the target)."""
        z_r, u_ref = self.reference(demand_Nm, load_Nm)
        u_prev = np.broadcast_to(np.asarray(u_prev_Nm, dtype=float), (self.n_inputs,))
        if reference_state is None:
            reference_state = self.reference_model.steady_state(
                self.target_acceleration(u_ref, load_Nm), self.model.sample_time_s)
        return np.concatenate([z - z_r, u_prev - u_ref, u_ref, [load_Nm],
                               np.asarray(reference_state, dtype=float)])

    @cached_property
    def _steady_output_rows(self) -> np.ndarray:
        """``(n_outputs, p + 1)``: steady outputs ``(a, tau, c)`` on ``(u_ref, d)``."""
        M = self.linear.matrices
        n = self.model.n_states
        inv = np.linalg.inv(np.eye(n) - M["A"])
        Zu, Zd = inv @ M["B"], inv @ M["B_w"]
        return np.hstack([M["C"] @ Zu + M["D_u"], M["C"] @ Zd + M["D_w"]])

    def parameter_map(self) -> ParameterMap:
        """The affine map of the controller's step to ``p`` (:class:`ParameterMap`)."""
        m = self.model
        n, pu, nr = m.n_states, self.n_inputs, self.n_reference_states
        inv = np.linalg.inv(np.eye(n) - m.A)
        Zu, Zd = inv @ m.B, inv @ m.E
        nx = m.projection.shape[1] + 1          # the observer's state, load estimate last
        iu, ir, idl = n + pu, n + 2 * pu, n + 2 * pu
        Mx, Mu = np.zeros((self.n_parameters, nx)), np.zeros((self.n_parameters, pu))
        Mr, Ms = np.zeros((self.n_parameters, pu)), np.zeros((self.n_parameters, nr))
        Mx[:n, :-1], Mx[:n, -1], Mx[idl, -1] = m.projection, -Zd, 1.0
        Mr[:n], Mr[n:iu], Mr[iu:ir] = -Zu, -np.eye(pu), np.eye(pu)
        Mu[n:iu] = np.eye(pu)
        Ms[idl + 1:] = np.eye(nr)
        A_r, B_r, _ = self.reference_model.discrete(m.sample_time_s)
        g = self._steady_output_rows[0]
        B_x = np.zeros((nr, nx))
        B_x[:, -1] = B_r * g[-1]
        return ParameterMap(M_x=Mx, M_u=Mu, M_r=Mr, M_s=Ms, A_s=A_r, B_x=B_x,
                            B_r=np.outer(B_r, g[:pu]))

    # ---- QP ----------------------------------------------------------------------------------
    def substitution(self, formulation: str) -> tuple[np.ndarray, np.ndarray]:
        """``(T, S)``: the general parameter ``T p`` and variables ``x~ + S p`` of this
        instance's ``p`` (module docstring; :meth:`~.qp.RawQP.substituted`)."""
        lin, m = self.linear, self.model
        lay, n, pu, N = lin.layout, m.n_states, self.n_inputs, lin.horizon
        iu, idl, ir = n + pu, n + 2 * pu, n + 2 * pu + 1
        inv = np.linalg.inv(np.eye(n) - m.A)
        Zu, Zd = inv @ m.B, inv @ m.E
        T = np.zeros((lay.size, self.n_parameters))
        T[lay.state, :n] = np.eye(n)
        T[lay.state, iu:idl], T[lay.state, idl] = Zu, Zd
        T[lay.previous_input, n:iu] = np.eye(pu)
        T[lay.previous_input, iu:idl] = np.eye(pu)
        T[lay.held, idl] = 1.0
        T[lay.target, iu:idl] = np.eye(pu)
        rows = self._steady_output_rows
        tracked = [t for t in lin.terms if isinstance(t, TrackOutput)]
        Ps, Pa = self.reference_model.preview(m.sample_time_s, N)
        for t, where in zip(tracked, lay.references):
            g = rows[lin.output_row(t.output)]
            if t.preview:                      # the reference model's prediction of a_des
                T[where, iu:idl] = np.outer(Pa, g[:pu])
                T[where, idl] = Pa * g[-1]
                T[where, ir:] = Ps
            else:                              # the steady value of the output
                T[where, iu:idl], T[where, idl] = g[:pu], g[-1]
        nv = N * pu + (N * n if formulation == "sparse" else 0) + len(lin.soft_constraints)
        S = np.zeros((nv, self.n_parameters))
        S[:N * pu, iu:idl] = np.tile(np.eye(pu), (N, 1))
        if formulation == "sparse":
            S[N * pu:N * pu + N * n, iu:idl] = np.tile(Zu, (N, 1))
            S[N * pu:N * pu + N * n, idl] = np.tile(Zd, N)
        return T, S

    def qp(self, formulation: str = "condensed") -> ParametricQP:
        """The QP in the ``"condensed"`` or ``"sparse"`` formulation, in this instance's ``p``
        and deviation variables, compiled once."""
        if formulation not in FORMULATIONS:
            raise design_error("formulation", f"expected one of {', '.join(FORMULATIONS)}, got "
                                              f"{formulation!r}")
        cache = self.__dict__.setdefault("_qps", {})
        if formulation not in cache:
            cache[formulation] = self.linear.raw_qp(formulation).substituted(
                *self.substitution(formulation)).scaled()
        return cache[formulation]


def stage_weight(model: ControlModel, settings: MPCSettings) -> np.ndarray:
    """``Q = [C D]' W [C D]`` on ``xi = (z~, u~_prev)``: the tracked outputs' rows and weights."""
    return antijerk_mpc(model, settings).stage_weight


def augmented_dynamics(model: ControlModel) -> tuple[np.ndarray, np.ndarray]:
    """``xi+ = Phi xi + Gamma v`` with input the request moves ``v = u~_k - u~_{k-1}``."""
    n, p = model.n_states, model.n_inputs
    Phi = np.zeros((n + p, n + p))
    Phi[:n, :n], Phi[:n, n:], Phi[n:, n:] = model.A, model.B, np.eye(p)
    return Phi, np.vstack([model.B, np.eye(p)])


def make_problem(model: ControlModel, settings: MPCSettings,
                 reference_model: ReferenceModel = ReferenceModel()) -> MPCProblem:
    """The anti-jerk instance of ``settings`` on ``model`` (Riccati terminal cost).

    Raises
    ------
    ControllerFileError
        The horizon's QP would be too large (:func:`~throttlectl.strategies.mpc.qp.check_size`),
        or the weights leave the Riccati equation without a finite stabilising solution.
    """
    pu = model.n_inputs
    check_size(settings.horizon, model.n_states + pu, settings.horizon * pu + sum(settings.soft))
    linear = antijerk_mpc(model, settings, reference_model)
    P, K = linear.riccati
    return MPCProblem(model=model, settings=settings, Q=linear.stage_weight, P=P, K=K,
                      linear=linear, reference_model=reference_model)


def lqr_move(problem: MPCProblem, p: np.ndarray):
    """First request deviation ``u~_0`` of the unconstrained infinite-horizon LQR at ``p`` (a
    number for one input, else one per input)."""
    n, m = problem.model.n_states, problem.n_inputs
    xi0 = p[: n + m]
    u = xi0[n:] - problem.K @ xi0
    return float(u[0]) if m == 1 else u
