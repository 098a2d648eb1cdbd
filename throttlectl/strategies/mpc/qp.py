"""The MPC problem's QP in the condensed and sparse formulations (see :mod:`.problem`).

:func:`build_qp` writes the cost, the hard limits (request ranges and rates, the fast path's
authority) and the soft limits (jerk, shaft torque) of an
:class:`~throttlectl.strategies.mpc.problem.MPCProblem` as a :class:`ParametricQP` whose vectors
are affine in the parameter ``p = (z~_0, u~_{-1}, u_ref, d)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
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


def move_weights(model, settings) -> np.ndarray:
    """``(p,)`` weights of the moves of each request."""
    return np.array([settings.move_weight] + [settings.fast_move_weight] * (model.n_inputs - 1))


def fast_dependence(model, horizon: int) -> list[int]:
    """Samples ``k`` in ``1..N`` whose fast contribution ``c_k`` a plan can change.

    ``c_k = g (A^k z_0 + sum_j A^(k-1-j) B u_j)``: it depends on the plan from the first
    ``k = i0 + 1`` with ``g A^i0 B != 0`` (the fast path's delay in whole samples, + 1)."""
    if model.fast is None:
        return []
    row = model.fast_row
    for i0 in range(horizon):
        if np.abs(row @ model.B).max() > 1e-12:
            return list(range(i0 + 1, horizon + 1))
        row = row @ model.A
    return []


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


def build_qp(problem, formulation: str) -> ParametricQP:
    """The QP of ``problem`` (an :class:`~throttlectl.strategies.mpc.problem.MPCProblem`)."""
    m, s = problem.model, problem.settings
    N, n, pu = s.horizon, m.n_states, m.n_inputs
    nxi, npar = n + pu, problem.n_parameters
    iur, idl = n + pu, n + 2 * pu                   # u_ref (pu values) and d in p
    soft_j, soft_t = s.soft
    n_slack = int(soft_j) + int(soft_t)
    ts = m.sample_time_s
    ia, it = m.accel_row, m.shaft_row
    c_a = np.concatenate([m.C[ia], m.D[ia]])
    c_t = np.concatenate([m.C[it], m.D[it]])
    NU = N * pu

    # Decision vector: condensed [u~_0..u~_{N-1}, slacks]; sparse [u~, z~_1..z~_N, slacks];
    # u~_k = (u~_k,1 .. u~_k,p).
    n_dec = NU if formulation == "condensed" else NU + N * n
    nv = n_dec + n_slack
    check_size(N, nxi, nv)
    # Xi (stacked xi_1..xi_N, N*nxi) = Mx x + Mp p.
    Mx = np.zeros((N * nxi, nv))
    Mp = np.zeros((N * nxi, npar))
    if formulation == "condensed":
        Phi0 = np.zeros((nxi, nxi))
        Phi0[:n, :n] = m.A
        Gam0 = np.vstack([m.B, np.eye(pu)])
        power = np.eye(nxi)
        powers = [power]
        for _ in range(N):
            powers.append(Phi0 @ powers[-1])
        for k in range(1, N + 1):
            rows = slice((k - 1) * nxi, k * nxi)
            Mp[rows, :nxi] = powers[k]
            for j in range(k):
                Mx[rows, j * pu:(j + 1) * pu] = powers[k - 1 - j] @ Gam0
    else:
        for k in range(1, N + 1):
            r0 = (k - 1) * nxi
            Mx[r0:r0 + n, NU + (k - 1) * n:NU + k * n] = np.eye(n)
            Mx[r0 + n:r0 + nxi, (k - 1) * pu:k * pu] = np.eye(pu)

    Qbar = scipy.linalg.block_diag(*([problem.Q] * (N - 1) + [problem.P]))
    Dm = np.kron(np.eye(N) - np.eye(N, k=-1), np.eye(pu))   # u~_k - u~_{k-1}
    e1p = np.zeros((NU, npar))
    e1p[:pu, n:n + pu] = np.eye(pu)                  # u~_{-1} from p
    Su = np.zeros((NU, nv))
    Su[:, :NU] = np.eye(NU)
    rho = np.tile(move_weights(m, s), N)
    DS = Dm @ Su
    if pu == 1:
        RDS = rho[0] * DS
        H = 2.0 * (Mx.T @ Qbar @ Mx + rho[0] * DS.T @ DS)
    else:
        RDS = rho[:, None] * DS
        H = 2.0 * (Mx.T @ Qbar @ Mx + DS.T @ RDS)
    Qp = 2.0 * (Mx.T @ Qbar @ Mp - RDS.T @ e1p)
    islack = n_dec
    for active in (soft_j, soft_t):
        if active:
            H[islack, islack] += 2.0 * s.slack_weight
            islack += 1
    q_lin = np.zeros(nv)
    q_lin[n_dec:] = s.slack_linear_weight

    rows_A, rows_Lp, rows_l0, rows_Up, rows_u0 = [], [], [], [], []

    def add(Arow, Lp, l0, Up, u0):
        rows_A.append(Arow)
        rows_Lp.append(Lp)
        rows_l0.append(l0)
        rows_Up.append(Up)
        rows_u0.append(u0)

    zeros = lambda r: np.zeros((r, npar))  # noqa: E731
    ur = np.zeros((NU, npar))
    ur[:, iur:iur + pu] = np.tile(np.eye(pu), (N, 1))  # u_ref of each request
    bounds = problem.input_bounds
    # Simple bounds first: u~ in [lo - u_ref, hi - u_ref], (sparse: states free), slacks >= 0.
    add(Su, -ur, np.tile(bounds[:, 0], N), -ur, np.tile(bounds[:, 1], N))
    if n_slack:
        Ssl = np.zeros((n_slack, nv))
        Ssl[:, n_dec:] = np.eye(n_slack)
        add(Ssl, zeros(n_slack), np.zeros(n_slack), zeros(n_slack), np.full(n_slack, np.inf))
    # Rate: |Dm u~ - e1 u~_{-1}| <= r Ts, for the requests with a finite rate limit.
    rated = np.tile(np.isfinite(problem.input_rates), N)
    dr = np.tile(problem.input_rates * ts, N)[rated]
    add(DS[rated], e1p[rated], -dr, e1p[rated], dr)
    # Sparse: dynamics z~_1 - B u~_0 = A z~_0; z~_{k+1} - A z~_k - B u~_k = 0.
    if formulation == "sparse":
        Aeq = np.zeros((N * n, nv))
        Peq = np.zeros((N * n, npar))
        for k in range(N):
            r = slice(k * n, (k + 1) * n)
            Aeq[r, NU + k * n:NU + (k + 1) * n] = np.eye(n)
            Aeq[r, k * pu:(k + 1) * pu] = -m.B
            if k == 0:
                Peq[r, :n] = m.A
            else:
                Aeq[r, NU + (k - 1) * n:NU + k * n] = -m.A
        add(Aeq, Peq, np.zeros(N * n), Peq, np.zeros(N * n))
    sl = n_dec
    Sa = np.kron(np.eye(N), c_a[None, :])            # a~_1..a~_N from Xi
    St = np.kron(np.eye(N), c_t[None, :])
    Dn = np.eye(N) - np.eye(N, k=-1)
    if soft_j:
        # a~_k - a~_{k-1}, k = 1..N, with a~_0 = c_a xi_0 from p.
        Jx = Dn @ Sa @ Mx
        Jp = Dn @ Sa @ Mp
        Jp[0, :nxi] -= c_a
        jm = s.jerk_max_mps3 * ts
        up = Jx.copy()
        up[:, sl] = -1.0 * ts
        lo = Jx.copy()
        lo[:, sl] = 1.0 * ts
        add(up, zeros(N), np.full(N, -np.inf), -Jp, np.full(N, jm))
        add(lo, -Jp, np.full(N, -jm), zeros(N), np.full(N, np.inf))
        sl += 1
    if soft_t:
        # tau_k = tau~_k + tau_r, tau_r = c_t-row of the steady outputs (affine in u_r, d).
        Tx = St @ Mx
        Tp = St @ Mp
        zr_u = np.linalg.solve(np.eye(n) - m.A, m.B)
        zr_d = np.linalg.solve(np.eye(n) - m.A, m.E)
        tr = np.zeros(npar)
        tr[iur:iur + pu] = m.C[it] @ zr_u + m.D[it]
        tr[idl] = m.C[it] @ zr_d + m.F[it]
        Tp_abs = Tp + tr[None, :]
        tm = s.shaft_torque_max_Nm
        up = Tx.copy()
        up[:, sl] = -1.0
        lo = Tx.copy()
        lo[:, sl] = 1.0
        add(up, zeros(N), np.full(N, -np.inf), -Tp_abs, np.full(N, tm))
        add(lo, -Tp_abs, np.full(N, -tm), zeros(N), np.full(N, np.inf))
    if m.fast is not None:
        # Fast contribution c_k = g xi_k + c_r (c_r = g z_r, affine in u_ref), at the samples
        # the plan can change: lower <= c_k <= upper, and |c_k - c_{k-1}| <= r_c Ts.
        g = np.concatenate([m.fast_row, np.zeros(pu)])
        ks = fast_dependence(m, N)
        cr = np.zeros(npar)
        cr[iur:iur + pu] = m.fast_row @ np.linalg.solve(np.eye(n) - m.A, m.B)
        cr[idl] = m.fast_row @ np.linalg.solve(np.eye(n) - m.A, m.E)
        Cx = np.array([g @ Mx[(k - 1) * nxi:k * nxi] for k in ks]).reshape(len(ks), nv)
        Cp = np.array([g @ Mp[(k - 1) * nxi:k * nxi] for k in ks]).reshape(len(ks), npar)
        Cp_abs = Cp + cr[None, :]
        add(Cx, -Cp_abs, np.full(len(ks), m.fast.lower_Nm), -Cp_abs,
            np.full(len(ks), m.fast.upper_Nm))
        if math.isfinite(m.fast.rate_Nm_per_s) and ks:
            prev_x = np.array([g @ Mx[(k - 2) * nxi:(k - 1) * nxi] if k > 1 else np.zeros(nv)
                               for k in ks])
            prev_p = np.array([g @ Mp[(k - 2) * nxi:(k - 1) * nxi] if k > 1 else
                               np.concatenate([g, np.zeros(npar - nxi)]) for k in ks])
            Rx, Rp = Cx - prev_x, Cp - prev_p
            rc = np.full(len(ks), m.fast.rate_Nm_per_s * ts)
            add(Rx, -Rp, -rc, -Rp, rc)
    A = np.vstack(rows_A)
    Lp, l0 = np.vstack(rows_Lp), np.concatenate(rows_l0)
    Up, u0 = np.vstack(rows_Up), np.concatenate(rows_u0)
    # Condensed: the leading rows are the identity on [u~, slacks] (simple bounds); sparse: the
    # states sit between the inputs and the slacks, so no leading identity.
    n_bounds = NU + n_slack if formulation == "condensed" else 0
    return _scaled(0.5 * (H + H.T), Qp, q_lin, A, Lp, l0, Up, u0, n_dec, n_bounds, formulation,
                   NU)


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
