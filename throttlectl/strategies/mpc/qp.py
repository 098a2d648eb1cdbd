"""The parametric QP every MPC backend solves, and the operations on it.

A linear MPC (:mod:`.linear_mpc`) is compiled once (:mod:`.linear_qp`) into a :class:`RawQP` in
physical units whose vectors are affine in the problem's parameter; an instance may re-express it
in its own parameter and variables (:meth:`RawQP.substituted`: the anti-jerk MPC plans deviations
from the demand's steady motion, :mod:`.problem`); :meth:`RawQP.scaled` gives the solvers'
:class:`ParametricQP`. OSQP (condensed and sparse), daqp and CasADi's ``conic`` all take that one
:class:`ParametricQP`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from throttlectl.errors import design_error
from throttlectl.strategies.ranges import MAX_QP_DOUBLES


@dataclass(frozen=True, eq=False)
class ParametricQP:
    """``min 1/2 x'Hx + q'x  s.t.  l <= A x <= u`` with ``q, l, u`` affine in a parameter ``p``.

    ``q = Q_p p + q0``, ``l = L_p p + l0``, ``u = U_p p + u0`` (``+-inf`` in ``l0``/``u0``: no bound).
    ``first_move`` is the index of ``u~_0`` in ``x``; ``n_bounds`` leading rows of ``A`` are the
    identity on the first ``n_bounds`` variables (simple bounds, for active-set solvers).

    The QP is stored *scaled* for the solvers: ``x = x_scale * x_s`` with ``x_s`` the solver's
    variable, the cost divided by a constant and every general constraint row normalised
    (:func:`_scaled`). :meth:`unscale` and :meth:`scale` convert between the two.
    """

    H: sp.csc_matrix
    A: sp.csc_matrix
    Q_p: np.ndarray
    q0: np.ndarray
    L_p: np.ndarray
    l0: np.ndarray
    U_p: np.ndarray
    u0: np.ndarray
    first_move: int
    input_slice: slice
    n_bounds: int
    formulation: str
    x_scale: np.ndarray = None

    @property
    def n_variables(self) -> int:
        return self.H.shape[0]

    def unscale(self, x_s: np.ndarray) -> np.ndarray:
        """Physical variables (N m, slack units) from the solver's."""
        return x_s * self.x_scale

    def scale(self, x: np.ndarray) -> np.ndarray:
        return x / self.x_scale

    def vectors(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, l, u)`` for parameter ``p``."""
        return self.Q_p @ p + self.q0, self.L_p @ p + self.l0, self.U_p @ p + self.u0


@dataclass(frozen=True, eq=False)
class RawQP:
    """The QP in physical units, before :func:`scaled`: ``min 1/2 x'Hx + (Q_p p + q0)'x``,
    ``L_p p + l0 <= A x <= U_p p + u0`` (dense arrays).

    ``n_dec`` variables (inputs, and the states in the sparse formulation) precede the slacks;
    the first ``n_inputs`` are the planned inputs; ``n_bounds`` leading rows of ``A`` are the
    identity on the first ``n_bounds`` variables."""

    H: np.ndarray
    Q_p: np.ndarray
    q0: np.ndarray
    A: np.ndarray
    L_p: np.ndarray
    l0: np.ndarray
    U_p: np.ndarray
    u0: np.ndarray
    n_dec: int
    n_bounds: int
    formulation: str
    n_inputs: int

    def substituted(self, T: np.ndarray, S: np.ndarray | None = None) -> "RawQP":
        """The same QP in a new parameter ``p'`` and new variables ``x'``: ``p = T p'`` and
        ``x = x' + S p'`` (``S`` None: no shift).

        The cost ``1/2 x'Hx + q'x`` becomes ``1/2 x''Hx' + (q + H S p')'x'`` (plus a constant),
        the constraints ``l - A S p' <= A x' <= u - A S p'``: ``H`` and ``A`` are unchanged,
        only the vectors' dependence on the parameter is."""
        T = np.asarray(T, dtype=float)
        Qp, Lp, Up = self.Q_p @ T, self.L_p @ T, self.U_p @ T
        if S is not None:
            S = np.asarray(S, dtype=float)
            AS = self.A @ S
            Qp, Lp, Up = Qp + self.H @ S, Lp - AS, Up - AS
        Lp[~np.isfinite(self.l0)] = 0.0   # an absent bound stays absent, independent of p
        Up[~np.isfinite(self.u0)] = 0.0
        return dataclasses.replace(self, Q_p=Qp, L_p=Lp, U_p=Up)

    def scaled(self, variable_scale: np.ndarray | None = None) -> ParametricQP:
        """The solvers' :class:`ParametricQP` (:func:`_scaled`), the variables first scaled by
        ``variable_scale`` (``x = d * x_d``; None: 1) where a formulation knows their size."""
        if variable_scale is None:
            return _scaled(0.5 * (self.H + self.H.T), self.Q_p, self.q0, self.A, self.L_p,
                           self.l0, self.U_p, self.u0, self.n_dec, self.n_bounds,
                           self.formulation, self.n_inputs)
        d = np.asarray(variable_scale, dtype=float)
        H = d[:, None] * self.H * d[None, :]
        qp = _scaled(0.5 * (H + H.T), d[:, None] * self.Q_p, d * self.q0, self.A * d[None, :],
                     self.L_p, self.l0, self.U_p, self.u0, self.n_dec, self.n_bounds,
                     self.formulation, self.n_inputs)
        return dataclasses.replace(qp, x_scale=qp.x_scale * d)


def check_size(horizon: int, n_xi: int, n_variables: int) -> None:
    """Refuse a QP whose dense matrices (the stacked stage weights, ``(N n_xi)^2``, and the
    prediction, ``N n_xi x n_variables``) exceed
    :data:`~throttlectl.strategies.ranges.MAX_QP_DOUBLES`: a long horizon on a model with many
    delay registers (a long delay at a short ECU period)."""
    rows = horizon * n_xi
    size = max(rows * rows, rows * n_variables)
    if size > MAX_QP_DOUBLES:
        raise design_error("horizon", f"{horizon} samples on a model of {n_xi} states (delay "
                                      f"registers included) need matrices of {size:.3g} numbers "
                                      f"({8 * size / 1e9:.2g} GB); at most {MAX_QP_DOUBLES:.3g}: "
                                      "shorten the horizon or lengthen sample_time_s")

SLACK_SCALE = 1.0
"""Extra factor on the slacks' solver scale (the minimiser does not depend on it; only a
first-order solver's path does). Kept at 1 after measuring it (bundled ``mpc`` file, OSQP
condensed, 800-step ``ex31_1`` closed loop, ADMM iterations median / p99): the exact (linear)
slack penalty is what makes the tip-in and tip-out steps slow (``slack_linear_weight = 0``: p99
150 instead of 1150-1500). A factor 0.01 cut the p99 on ``genta_ex31_1_si`` from 1975 to 450
(and removed its one max-iteration failure) but, with the controller's shifted warm start, raised
``genta_ex31_1``'s median from 25 to 850 (p99 1150 -> 1475); without that warm start 0.01 gives
75 / 550 and 25 / 600. No factor reached the ~150 iterations a 1 ms p99 needs."""


def _scaled(H, Qp, q0, A, Lp, l0, Up, u0, n_dec, n_bounds, formulation, NU) -> ParametricQP:
    """Scale the QP for first-order solvers (the raw condensed Hessian has a condition number
    of ~4e6, mostly from the slack weights; OSQP then stalls or stops 'inaccurate').

    Slack variables are scaled so their Hessian diagonal equals the inputs' mean (times
    :data:`SLACK_SCALE` squared), the cost is
    divided by that mean, and general rows (not the leading simple bounds) to unit norm. The
    minimiser is unchanged; only the solver's coordinates are."""
    diag = np.diag(H)
    ref = float(np.mean(diag[:NU]))
    x_scale = np.ones(H.shape[0])
    if diag.size > n_dec:
        x_scale[n_dec:] = SLACK_SCALE * np.sqrt(ref / diag[n_dec:])
    S = np.diag(x_scale)
    H = S @ H @ S / ref
    Qp, q0 = (S @ Qp) / ref, (x_scale * q0) / ref
    A = A @ S
    norms = np.linalg.norm(A, axis=1)
    # Simple-bound rows become the identity on the scaled variables (bounds scaled with them).
    norms[:n_bounds] = x_scale[:n_bounds]
    norms[norms == 0] = 1.0
    A = A / norms[:, None]
    Lp, l0, Up, u0 = Lp / norms[:, None], l0 / norms, Up / norms[:, None], u0 / norms
    return ParametricQP(H=sp.csc_matrix(H), A=sp.csc_matrix(A), Q_p=Qp, q0=q0, L_p=Lp, l0=l0,
                        U_p=Up, u0=u0, first_move=0, input_slice=slice(0, NU),
                        n_bounds=n_bounds, formulation=formulation, x_scale=x_scale)
