"""QP -> QP transforms that make the MPC's parametric QP fast for a first-order (ADMM) solver.

Both transforms keep the minimiser (in the physical variables) and only change the solver's
coordinates or its starting point; the backend (:mod:`.osqp_backend`) applies them to the
compiled :class:`~throttlectl.strategies.mpc.qp.ParametricQP`.

Why (measured on the bundled ``mpc`` file at N = 30, OSQP condensed, 800-step ``ex31_1``
closed loop, ``benchmarks/mpc_speed.py``): the soft limits' exact (linear) slack penalty
``w1 eps`` leaves, at every step, a multiplier of ~175 on the slack's bound next to input-bound
multipliers of 1e-6..1e-3. OSQP's relative termination test scales its tolerance with
``max(|Px|, |A'y|, |q|)``, i.e. with that 175: at ``eps_rel = 1e-6`` the inputs' stationarity is
only checked to ~2e-4, polishing fails on ~85 % of the steps (first moves up to 3.5e-4 N m off
daqp), and the cost scaling OSQP derives from ``|q|`` at set-up shrinks the inputs' part of the
problem 175-fold (its rho then suits the slacks, not the inputs). :func:`scale_penalties`
rescales such variables so that their constant gradient is of the inputs' order; the backend then
terminates on an absolute tolerance. :func:`row_shift_map` shifts the previous dual solution one
sample for the warm start (the primal one is shifted by the controller).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from throttlectl.strategies.mpc.qp import ParametricQP

PENALTY_GRADIENT = 0.2
"""Target ``|q0_i|`` [solver units] of a variable that carries a constant linear cost (an exact
penalty's slack) after :func:`scale_penalties`. The inputs' Hessian diagonal is ~1 in the
solver's units (:func:`~throttlectl.strategies.mpc.qp._scaled`), their gradients 1e-6..10.
Measured (ADMM iterations p99 / max, ``ex31_1`` and ``ex31_1_si``, with the backend's other
settings): unscaled (|q0| = 175) 1125 / 1775 and 1950 / 2950; 0.17 (a factor 1e-3) 50 / 550 and
150 / 275; 0.5 the same; 0.017 and 1.7 worse on one of the two problems."""


def penalty_variables(qp: ParametricQP) -> np.ndarray:
    """Boolean mask of the variables with a constant, non-zero linear cost and no cost term
    from the parameter: the slacks of exact (linear) penalties."""
    return (qp.q0 != 0.0) & ~np.any(qp.Q_p != 0.0, axis=1)


def scale_penalties(qp: ParametricQP, gradient: float = PENALTY_GRADIENT) -> ParametricQP:
    """The same QP with each penalty variable ``x_i`` replaced by ``d_i x'_i``,
    ``d_i = min(1, gradient / |q0_i|)``.

    ``H' = D H D``, ``q' = D q``, ``A' = A D``; the leading ``n_bounds`` simple-bound rows stay
    the identity (their bounds divided by ``d_i``), every other row is renormalised to unit
    2-norm (row ``i`` and its bounds divided by the same positive number). ``x_scale`` is
    multiplied by ``d``, so :meth:`ParametricQP.unscale` still returns the physical variables.
    """
    d = np.ones(qp.n_variables)
    pen = penalty_variables(qp)
    d[pen] = np.minimum(1.0, gradient / np.abs(qp.q0[pen]))
    H = sp.csc_matrix(sp.diags(d) @ qp.H @ sp.diags(d))
    A = (qp.A @ sp.diags(d)).toarray()
    rows = np.ones(A.shape[0])
    nb = qp.n_bounds
    rows[:nb] = d[:nb]                      # identity row on x'_i: bounds / d_i
    norms = np.linalg.norm(A[nb:], axis=1)
    norms[norms == 0.0] = 1.0
    rows[nb:] = norms
    A = A / rows[:, None]
    return ParametricQP(H=H, A=sp.csc_matrix(A), Q_p=d[:, None] * qp.Q_p, q0=d * qp.q0,
                        L_p=qp.L_p / rows[:, None], l0=qp.l0 / rows,
                        U_p=qp.U_p / rows[:, None], u0=qp.u0 / rows,
                        first_move=qp.first_move, input_slice=qp.input_slice,
                        n_bounds=nb, formulation=qp.formulation, x_scale=qp.x_scale * d)


@dataclass(frozen=True)
class RowShift:
    """Dual warm start one sample later: ``y_new[dst] = factor * y_old[src]``; the rows of the
    horizon's last sample (``clear``: nothing shifts into them) start at 0; every other row
    (no time index, e.g. a slack's bound) keeps ``y_old``."""

    src: np.ndarray
    dst: np.ndarray
    factor: np.ndarray
    clear: np.ndarray

    def apply(self, y: np.ndarray) -> np.ndarray:
        out = y.copy()
        out[self.clear] = 0.0
        out[self.dst] = self.factor * y[self.src]
        return out


def row_shift_map(qp: ParametricQP, blocks: list[tuple[int, int, int]],
                  tol: float = 1e-9) -> RowShift:
    """Which row of the QP is which other row one sample later.

    ``blocks``: the time-indexed variables as ``(start, size, horizon)`` (condensed:
    ``[(0, p, N)]``, the inputs ``u~_0..u~_{N-1}``; sparse also ``(N p, n, N)``, the states
    ``z~_1..z~_N``). Row ``j`` is row ``i`` shifted when its entries on each block's samples
    ``1..N-1`` are a positive multiple ``c`` of row ``i``'s on samples ``0..N-2``, its other
    (slack) columns the same multiple, with the same finite bounds: with the plan shifted
    (``x_new[t] = x_old[t + 1]``) row ``j``'s constraint ``a_j x_old <= u_j`` reads
    ``c a_i x_new <= u_j``, so row ``i``'s multiplier is ``c y_j``. Found by comparing rows, not
    from the builder's layout, so it holds for any :class:`ParametricQP` of a time-invariant
    problem; ``j`` is searched among the next rows up to the largest block size."""
    A = qp.A.toarray()
    m, nv = A.shape
    head_cols, tail_cols, timed = [], [], np.zeros(nv, dtype=bool)
    for start, size, horizon in blocks:
        head_cols.append(np.arange(start, start + (horizon - 1) * size))
        tail_cols.append(np.arange(start + size, start + horizon * size))
        timed[start:start + horizon * size] = True
    rest = np.flatnonzero(~timed)
    head = np.hstack([A[:, np.concatenate(head_cols + [rest])]])
    tail = np.hstack([A[:, np.concatenate(tail_cols + [rest])]])
    reach = max(size for _, size, _ in blocks)
    fin_l, fin_u = np.isfinite(qp.l0), np.isfinite(qp.u0)
    src, dst, fac = [], [], []
    for i in range(m):
        a = head[i]
        na2 = float(a @ a)
        if na2 == 0.0:
            continue
        for j in range(i + 1, min(i + reach, m - 1) + 1):
            if fin_l[i] != fin_l[j] or fin_u[i] != fin_u[j]:
                continue
            c = float(a @ tail[j]) / na2
            if c > 0.0 and np.linalg.norm(tail[j] - c * a) <= tol * np.sqrt(na2) * max(1.0, c):
                src.append(j)
                dst.append(i)
                fac.append(c)
                break
    src, dst = np.array(src, dtype=int), np.array(dst, dtype=int)
    clear = np.setdiff1d(src, dst)   # rows of the last sample: nothing shifts into them
    return RowShift(src=src, dst=dst, factor=np.array(fac), clear=clear)
