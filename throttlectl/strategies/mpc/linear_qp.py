"""Compile a :class:`~throttlectl.strategies.mpc.linear_mpc.LinearMPC` into its QP (once).

Variables: *condensed* ``x = (u_0..u_{N-1}, eps)``, the states predicted from them;
*sparse* ``x = (u_0..u_{N-1}, x_1..x_N, eps)`` with the dynamics as equality rows. Both share
the prediction of ``xi_k = (x_k, u_{k-1})`` as ``Xv_k x + Xp_k p`` (``xi_0`` is the parameter's),
from which every term and constraint row of :mod:`.terms` is written::

    x_{k+1} = A x_k + B u_k + B_w w,     y_k = [C D_u] xi_k + D_w w

Rows, in this order: the simple bounds (hard input limits on every ``u_k``, ``+-inf`` where
none; the slacks ``>= 0``), the other input constraints, the sparse dynamics, then the output
constraints (each group in the order given).
Which hard output rows the plan can change is decided on the condensed prediction, so both
formulations have the same rows.
"""

from __future__ import annotations

import math

import numpy as np

from throttlectl.strategies.mpc.qp import RawQP, check_size
from throttlectl.strategies.mpc.terms import (InputLimit, InputMoveLimit, OutputLimit,
                                              OutputMoveLimit, PenaliseInput, PenaliseOutput,
                                              TrackOutput)

DEPENDENCE_TOL = 1e-12
"""A hard row whose coefficients on the planned inputs are all below this (relative to the
output's row) does not depend on the plan and is left out."""


def sparse_conditioning(mpc) -> tuple[np.ndarray, np.ndarray]:
    """``(S, d)`` for the sparse formulation: the states' free response ``S p`` (the variables
    become the forced response ``x_k - S_k p``, centred at 0) and their size ``d``, the largest
    response of each state to a unit planned input over the horizon (1 for a state no input
    reaches), for :meth:`~.qp.RawQP.substituted` and :meth:`~.qp.RawQP.scaled`.

    Measured on the full Example 31.1 model (``examples/genta_ex31_1_mpc.py``: absolute angles
    growing through the run, twists of 1e-4 rad): without them OSQP stops "solved inaccurate"
    or at its iteration limit from the tip-in on, at eps 1e-6 to 1e-8; with them it converges
    within 3e-4 N m of daqp."""
    N, n, m = mpc.horizon, mpc.n_states, mpc.n_inputs
    Xc, Xp = _prediction(mpc, "condensed", N * m)
    nv = N * m + N * n + len(mpc.soft_constraints)
    S = np.zeros((nv, mpc.layout.size))
    S[N * m:N * m + N * n] = Xp[1:, :n].reshape(N * n, -1)
    size = np.abs(Xc[:, :n]).max(axis=(0, 2))
    size[size < DEPENDENCE_TOL] = 1.0
    d = np.ones(nv)
    d[N * m:N * m + N * n] = np.tile(size, N)
    return S, d


def _prediction(mpc, formulation: str, nv: int):
    """``(Xv, Xp)``: ``(N + 1, n + m, nv)`` and ``(N + 1, n + m, n_par)``, ``xi_k`` of the
    variables and the parameter."""
    M, lay = mpc.matrices, mpc.layout
    N, n, m = mpc.horizon, mpc.n_states, mpc.n_inputs
    Xv = np.zeros((N + 1, n + m, nv))
    Xp = np.zeros((N + 1, n + m, lay.size))
    Xp[0, :n, lay.state] = np.eye(n)
    Xp[0, n:, lay.previous_input] = np.eye(m)
    for k in range(N):
        uk = slice(k * m, (k + 1) * m)
        Xv[k + 1, n:, uk] = np.eye(m)
        if formulation == "condensed":
            Xv[k + 1, :n] = M["A"] @ Xv[k, :n]
            Xv[k + 1, :n, uk] += M["B"]
            Xp[k + 1, :n] = M["A"] @ Xp[k, :n]
            Xp[k + 1, :n, lay.held] += M["B_w"]
        else:
            i0 = N * m + k * n
            Xv[k + 1, :n, i0:i0 + n] = np.eye(n)
    return Xv, Xp


class _Rows:
    """Accumulates constraint rows ``L_p p + l0 <= A x <= U_p p + u0``."""

    def __init__(self, nv, npar):
        self.nv, self.npar = nv, npar
        self.A, self.Lp, self.l0, self.Up, self.u0 = [], [], [], [], []

    def add(self, A, P, lo, hi):
        """``lo - P p <= A x <= hi - P p`` (``P`` the rows' dependence on the parameter)."""
        A = np.atleast_2d(A)
        r = A.shape[0]
        P = np.zeros((r, self.npar)) if P is None else np.atleast_2d(P)
        lo, hi = np.broadcast_to(lo, (r,)).astype(float), np.broadcast_to(hi, (r,)).astype(float)
        self.A.append(A)
        self.Lp.append(np.where(np.isfinite(lo)[:, None], -P, 0.0))
        self.Up.append(np.where(np.isfinite(hi)[:, None], -P, 0.0))
        self.l0.append(lo)
        self.u0.append(hi)

    def soft(self, A, P, lo, hi, slack, coefficient):
        """A soft row pair: ``A x - c eps <= hi - P p`` and ``A x + c eps >= lo - P p``."""
        for bound, sign in ((hi, -1.0), (lo, 1.0)):
            if not np.any(np.isfinite(bound)):
                continue
            Ar = A.copy()
            Ar[:, slack] = sign * coefficient
            if sign < 0:
                self.add(Ar, P, -math.inf, bound)
            else:
                self.add(Ar, P, bound, math.inf)

    def stacked(self):
        return (np.vstack(self.A), np.vstack(self.Lp), np.concatenate(self.l0),
                np.vstack(self.Up), np.concatenate(self.u0))


def build_raw(mpc, formulation: str) -> RawQP:
    """The :class:`~.qp.RawQP` of ``mpc`` in ``formulation`` (module docstring)."""
    M, lay = mpc.matrices, mpc.layout
    N, n, m, dt = mpc.horizon, mpc.n_states, mpc.n_inputs, mpc.sample_time_s
    npar, NU = lay.size, N * m
    soft = mpc.soft_constraints
    n_dec = NU if formulation == "condensed" else NU + N * n
    nv = n_dec + len(soft)
    check_size(N, n + m, nv)
    Xv, Xp = _prediction(mpc, formulation, nv)
    Xc = Xv if formulation == "condensed" else _prediction(mpc, "condensed", NU)[0]
    Cxi = np.hstack([M["C"], M["D_u"]])
    held = np.zeros((M["D_w"].shape[0], npar))
    held[:, lay.held] = M["D_w"]

    def output(i, k, condensed=False):
        """``(row on x, row on p)`` of output ``i`` at sample ``k``."""
        if condensed:
            return Cxi[i] @ Xc[k], None
        return Cxi[i] @ Xv[k], Cxi[i] @ Xp[k] + held[i]

    # ---- cost: residuals e = Ev x + Ep p, weighted ------------------------------------------
    Ev, Ep, W = [], [], []
    last = N - 1 if mpc.terminal == "riccati" else N
    refs = iter(lay.references)
    for t in mpc.terms:
        ref = next(refs) if isinstance(t, TrackOutput) else None
        if not isinstance(t, (TrackOutput, PenaliseOutput, PenaliseInput)):
            continue
        for k in range(1, last + 1):
            if isinstance(t, PenaliseInput):
                j = n + mpc.input_index(t.input)
                ev, ep = Xv[k, j], Xp[k, j].copy()
            else:
                ev, ep = output(mpc.output_row(t.output), k)
                if ref is not None:
                    ep = ep.copy()
                    ep[ref.start + (k - 1 if t.preview else 0)] -= 1.0
            Ev.append(ev)
            Ep.append(ep)
            W.append(t.weight)
    H = np.zeros((nv, nv))
    Qp = np.zeros((nv, npar))
    if Ev:
        Ev, Ep, W = np.array(Ev), np.array(Ep), np.array(W)
        H += 2.0 * Ev.T @ (W[:, None] * Ev)
        Qp += 2.0 * Ev.T @ (W[:, None] * Ep)
    if mpc.terminal == "riccati":
        P = mpc.riccati[0]
        eT, pT = Xv[N], Xp[N] - mpc.target_map()
        H += 2.0 * eT.T @ P @ eT
        Qp += 2.0 * eT.T @ P @ pT
    # Moves v = Vv x + Vp p: u_k - u_{k-1}, u_{-1} from p.
    Vv = np.zeros((NU, nv))
    Vv[:, :NU] = np.kron(np.eye(N) - np.eye(N, k=-1), np.eye(m))
    Vp = np.zeros((NU, npar))
    Vp[:m, lay.previous_input] = -np.eye(m)
    rho = np.tile(mpc.move_weight, N)
    H += 2.0 * Vv.T @ (rho[:, None] * Vv)
    Qp += 2.0 * Vv.T @ (rho[:, None] * Vp)
    q0 = np.zeros(nv)
    for j, c in enumerate(soft):
        H[n_dec + j, n_dec + j] += 2.0 * c.soft.quadratic
        q0[n_dec + j] = c.soft.linear

    # ---- constraints ------------------------------------------------------------------------
    rows = _Rows(nv, npar)
    bounds = mpc.hard_bounds()
    Su = np.eye(nv)[:NU]
    rows.add(Su, None, np.tile(bounds[:, 0], N), np.tile(bounds[:, 1], N))
    if soft:
        rows.add(np.eye(nv)[n_dec:], None, 0.0, math.inf)
    slack = {id(c): n_dec + j for j, c in enumerate(soft)}
    on_inputs = [c for c in mpc.constraints if isinstance(c, (InputLimit, InputMoveLimit))]
    on_outputs = [c for c in mpc.constraints if not isinstance(c, (InputLimit, InputMoveLimit))]
    for c in on_inputs + [None] + on_outputs:      # None: the place of the sparse dynamics
        if c is None:
            if formulation == "sparse":
                _dynamics(rows, M, lay, N, n, m, NU, nv, npar)
            continue
        if isinstance(c, InputLimit):
            if c.soft is not None:
                i = mpc.input_index(c.input)
                rows.soft(Su[i::m], None, c.lower, c.upper, slack[id(c)], 1.0)
            continue
        if isinstance(c, InputMoveLimit):
            i = mpc.input_index(c.input)
            Av, Ap, scale = Vv[i::m], Vp[i::m], dt
            lo, hi = -c.max_rate * dt, c.max_rate * dt
            keep = np.ones(N, dtype=bool)
        else:
            i = mpc.output_row(c.output)
            Y = [output(i, k) for k in range(N + 1)]
            Yc = [output(i, k, condensed=True)[0] for k in range(N + 1)]
            if isinstance(c, OutputLimit):
                Av = np.array([Y[k][0] for k in range(1, N + 1)])
                Ap = np.array([Y[k][1] for k in range(1, N + 1)])
                dep = np.array([Yc[k] for k in range(1, N + 1)])
                lo, hi, scale = c.lower, c.upper, 1.0
            else:
                assert isinstance(c, OutputMoveLimit)
                Av = np.array([Y[k][0] - Y[k - 1][0] for k in range(1, N + 1)])
                Ap = np.array([Y[k][1] - Y[k - 1][1] for k in range(1, N + 1)])
                dep = np.array([Yc[k] - Yc[k - 1] for k in range(1, N + 1)])
                lo, hi, scale = -c.max_rate * dt, c.max_rate * dt, dt
            size = max(1.0, np.abs(Cxi[i]).max())
            keep = np.abs(dep).max(axis=1) > DEPENDENCE_TOL * size
        if c.soft is not None:
            rows.soft(Av, Ap, lo, hi, slack[id(c)], scale)
        elif keep.any():
            rows.add(Av[keep], Ap[keep], lo, hi)
    A, Lp, l0, Up, u0 = rows.stacked()
    n_bounds = NU + len(soft) if formulation == "condensed" else 0
    return RawQP(H=0.5 * (H + H.T), Q_p=Qp, q0=q0, A=A, L_p=Lp, l0=l0, U_p=Up, u0=u0,
                 n_dec=n_dec, n_bounds=n_bounds, formulation=formulation, n_inputs=NU)


def _dynamics(rows, M, lay, N, n, m, NU, nv, npar):
    """Sparse dynamics: ``x_{k+1} - A x_k - B u_k = B_w w`` (and ``A x_0`` for ``k = 0``)."""
    for k in range(N):
        Ar = np.zeros((n, nv))
        Ar[:, NU + k * n:NU + (k + 1) * n] = np.eye(n)
        Ar[:, k * m:(k + 1) * m] = -M["B"]
        Pr = np.zeros((n, npar))
        Pr[:, lay.held] = -M["B_w"]
        if k == 0:
            Pr[:, lay.state] = -M["A"]
        else:
            Ar[:, NU + (k - 1) * n:NU + k * n] = -M["A"]
        rows.add(Ar, Pr, 0.0, 0.0)
