"""OSQP backend: the QP is set up once, each step updates ``q``, ``l``, ``u`` and warm starts.

OSQP is a first-order (ADMM) solver. What makes it fast and exact on the MPC's QP (measured,
``benchmarks/mpc_speed.py``; the levers tried are in :mod:`.conditioning` and the README):

* the exact slack penalties are rescaled (:func:`~.conditioning.scale_penalties`) and the
  termination test is absolute (``eps_rel = 0``): the relative test measured the inputs against
  the slacks' large multiplier, so ``eps_rel = 1e-6`` was effectively 2e-4 on them;
* the previous primal solution (shifted by the controller) *and* the dual one, shifted one sample
  here (:func:`~.conditioning.row_shift_map`), start each solve: with the exact primal-dual
  solution as a start every bundled QP stops at OSQP's first termination check (25 iterations);
* ``rho = 1``, no Ruiz scaling (the QP is already scaled by :mod:`.qp`), no polishing
  (:data:`CONDENSED_OPTIONS`);
* :meth:`reset` sets the solver up again, so a reset controller runs as a fresh one.

:meth:`OSQPBackend.embedded_maps` gives what the solver object is handed, for code generation.
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from throttlectl.strategies.mpc.conditioning import RowShift, row_shift_map, scale_penalties
from throttlectl.strategies.mpc.problem import MPCProblem, ParametricQP
from throttlectl.strategies.mpc.solution import BackendUnavailable, Solution, SolverError


@dataclass(frozen=True)
class OSQPOptions:
    """OSQP settings used by the backend (see the OSQP documentation), and its warm starts.

    ``eps_abs`` applies to the residuals in the solver's units (inputs in N m, the cost scaled
    to a Hessian diagonal of ~1); ``eps_rel = 0``: see the module docstring."""

    eps_abs: float = 1e-5
    eps_rel: float = 0.0
    polishing: bool = False      # condensed: see CONDENSED_OPTIONS
    max_iter: int = 4000
    adaptive_rho: bool = True
    rho: float = 1.0
    scaling: int = 0             # condensed; the sparse formulation needs Ruiz (SPARSE_OPTIONS)
    check_termination: int = 25
    time_limit_s: float = 1e10  # [s]; OSQP needs > 0, so "none" is a very large value
    condition: bool = True       # rescale the exact penalties (conditioning.scale_penalties)
    dual_warm_start: bool = True  # shift the previous dual solution one sample

    def osqp_settings(self) -> dict:
        """The keyword arguments of ``osqp.OSQP.setup``."""
        return dict(verbose=False, eps_abs=self.eps_abs, eps_rel=self.eps_rel,
                    polishing=self.polishing, max_iter=self.max_iter,
                    adaptive_rho=self.adaptive_rho, rho=self.rho, scaling=self.scaling,
                    check_termination=self.check_termination, time_limit=self.time_limit_s,
                    warm_starting=True)


CONDENSED_OPTIONS = OSQPOptions()
"""Unpolished: at ``eps_abs = 1e-5`` the first moves lie within 4e-4 N m of daqp's on every
bundled plant (polished: 1.8e-4) and a step saves the polish's factorisation (measured on
``ex31_1_si``: noise-free p99 1.04 against 1.24 ms); OSQP's embedded code has no polishing, so
the generated C follows the same iterations."""
SPARSE_OPTIONS = OSQPOptions(scaling=10, polishing=True)
"""With the states as variables OSQP needs its own (Ruiz) scaling: without it 5 of 800
``ex31_1`` steps reach max_iter (with it 1; 2 on ``ex31_1_si``, its tip-in)."""


@dataclass(frozen=True, eq=False)
class EmbeddedMaps:
    """What :class:`OSQPBackend` hands the OSQP solver object, as affine maps of the parameter.

    OSQP solves ``min 1/2 x_s' P x_s + q' x_s  s.t.  l <= A x_s <= u`` with
    ``q = Q_p p + q0``, ``l = L_p p + l0``, ``u = U_p p + u0`` (``p`` the MPC parameter,
    :meth:`~throttlectl.strategies.mpc.problem.MPCProblem.parameter`; ``+-inf`` in ``l0``/``u0``:
    no bound, OSQP's ``OSQP_INFTY``). ``P`` is the upper triangle (as OSQP takes it).
    The physical QP variables are ``x = x_map @ x_s + x_offset`` (the inputs' deviations
    ``u~`` [N m], then the slacks); the first move ``u~_0`` [N m] (one value per input) is
    ``first_move_rows @ x_s + first_move_offset``; the command is ``u_ref + u~_0`` with ``u_ref``
    the parameter's entries ``first_move_reference`` (indices into ``p``).
    ``settings``: the keyword arguments given to ``osqp.OSQP.setup``. Warm start between steps:
    the primal solution shifted by ``n_inputs`` entries over the first ``horizon * n_inputs``
    (last sample repeated), the dual one by ``dual_shift`` (None: not used). OSQP's generated
    code has no polishing (``osqp_api.c``: ``#ifndef OSQP_EMBEDDED_MODE``, hence the condensed
    default without it) and adapts rho only in embedded mode 2: generate with mode 2 for the
    same iterations."""

    P: sp.csc_matrix
    A: sp.csc_matrix
    Q_p: np.ndarray
    q0: np.ndarray
    L_p: np.ndarray
    l0: np.ndarray
    U_p: np.ndarray
    u0: np.ndarray
    x_map: np.ndarray
    x_offset: np.ndarray
    first_move_rows: np.ndarray
    first_move_offset: np.ndarray
    first_move_reference: np.ndarray
    settings: dict
    n_inputs: int
    horizon: int
    dual_shift: RowShift | None


class OSQPBackend:
    """MPC QP solved by OSQP.

    Parameters
    ----------
    problem : MPCProblem
    formulation : {"condensed", "sparse"}
    options : OSQPOptions or None
        None: :data:`CONDENSED_OPTIONS` or :data:`SPARSE_OPTIONS`.

    Attributes
    ----------
    qp : ParametricQP
        The QP as handed to OSQP (after :func:`~.conditioning.scale_penalties`).
    last_iterations : int
        ADMM iterations of the last solve.
    """

    name = "osqp"

    def __init__(self, problem: MPCProblem, formulation: str = "condensed",
                 options: OSQPOptions | None = None):
        try:
            import osqp
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise BackendUnavailable("the 'osqp' backend needs the osqp package "
                                     "(pip install osqp)") from exc
        self._osqp = osqp
        if options is None:
            options = SPARSE_OPTIONS if formulation == "sparse" else CONDENSED_OPTIONS
        self.problem = problem
        qp: ParametricQP = problem.qp(formulation)
        self.qp = scale_penalties(qp) if options.condition else qp
        self.formulation = formulation
        self.options = options
        self._P = sp.triu(self.qp.H, format="csc")
        self._n_inputs = problem.n_inputs
        self._horizon = problem.horizon
        blocks = [(0, self._n_inputs, self._horizon)]
        if formulation == "sparse":
            blocks.append((self._horizon * self._n_inputs, problem.n_states,
                           self._horizon))
        self._shift = row_shift_map(self.qp, blocks) if options.dual_warm_start else None
        self._solved = osqp.SolverStatus.OSQP_SOLVED
        self._interrupted = osqp.SolverStatus.OSQP_SIGINT
        self.reset()

    def reset(self) -> None:
        """A fresh solver: set up again, so that nothing of a previous run carries over.

        OSQP keeps, between solves, the last primal and dual iterates (its internal warm start)
        and the step size rho it adapted; after a whole run these start the next run's first
        QP far from its solution with a rho tuned to the last one (measured on ``ex31_1``:
        median 14 ms per step in a second run against 0.2 ms in the first, ~1500 against ~25
        iterations). A new setup costs about a millisecond, once per run."""
        q, l, u = self.qp.vectors(np.zeros(self.problem.n_parameters))
        self.solver = self._osqp.OSQP()
        self.solver.setup(self._P, q, self.qp.A, l, u, **self.options.osqp_settings())
        self.last_iterations = 0
        self._y_last: np.ndarray | None = None

    def solve(self, p: np.ndarray, x0: np.ndarray | None = None,
              y0: np.ndarray | None = None) -> Solution:
        """Solve for parameter ``p``, warm started at ``(x0, y0)`` if given (``x0`` in the
        physical variables, ``y0`` in the solver's rows, as :attr:`Solution.y`). With ``x0``
        and no ``y0`` the previous dual solution, shifted one sample, is the dual start."""
        if not np.all(np.isfinite(p)):  # a solver is never handed a NaN (see casadi_backend)
            return Solution(False, "non-finite QP parameter")
        q, l, u = self.qp.vectors(p)
        if x0 is not None and y0 is None and self._shift is not None \
                and self._y_last is not None:
            y0 = self._shift.apply(self._y_last)
        try:
            self.solver.update(q=q, l=l, u=u)
            if x0 is not None:
                self.solver.warm_start(x=self.qp.scale(x0), y=y0)
            with quiet_stdout():
                res = self.solver.solve(raise_error=False)
        except self._osqp.OSQPException as exc:  # the solver's own error: the controller falls back
            raise SolverError(f"osqp: {exc}") from exc
        self.last_iterations = int(res.info.iter)
        if res.info.status_val == self._interrupted:
            # OSQP catches Ctrl-C itself while it iterates and only reports it: pass it on, or
            # the run would go on and write a silently different result.
            raise KeyboardInterrupt
        ok = res.info.status_val == self._solved and np.all(np.isfinite(res.x))
        if not ok:
            self._y_last = None
            return Solution(False, str(res.info.status))
        self._y_last = res.y.copy()
        x = self.qp.unscale(res.x)
        return Solution(True, str(res.info.status), x[self.qp.input_slice].copy(), x,
                        res.y.copy())

    def embedded_maps(self) -> EmbeddedMaps:
        """The data OSQP is set up with and the maps around it (:class:`EmbeddedMaps`)."""
        qp, pu = self.qp, self._n_inputs
        x_map = np.diag(qp.x_scale)
        first = np.arange(qp.input_slice.start, qp.input_slice.start + pu)
        n = self.problem.n_states
        return EmbeddedMaps(P=self._P.copy(), A=sp.csc_matrix(qp.A, copy=True),
                            Q_p=qp.Q_p.copy(), q0=qp.q0.copy(), L_p=qp.L_p.copy(),
                            l0=qp.l0.copy(), U_p=qp.U_p.copy(), u0=qp.u0.copy(),
                            x_map=x_map, x_offset=np.zeros(qp.n_variables),
                            first_move_rows=x_map[first].copy(), first_move_offset=np.zeros(pu),
                            first_move_reference=np.arange(n + pu, n + 2 * pu),
                            settings=self.options.osqp_settings(), n_inputs=pu,
                            horizon=self._horizon, dual_shift=self._shift)


@contextlib.contextmanager
def quiet_stdout():
    """Silence the C library's own prints ("Polishing not needed ...", printed even with
    ``verbose=False``) by pointing file descriptor 1 at the null device for the call; a few
    microseconds, and it keeps a benchmark's one-line JSON output clean."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # captured stdout (pytest): nothing to do
        yield
        return
    global _NULL_FD
    if _NULL_FD is None:
        _NULL_FD = os.open(os.devnull, os.O_WRONLY)
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        os.dup2(_NULL_FD, fd)
        yield
    finally:
        _flush_c_stdio()  # C/C++ buffers (qpOASES's banner) must drain into the null device
        os.dup2(saved, fd)
        os.close(saved)


def _flush_c_stdio():
    global _LIBC
    if _LIBC is None:
        import ctypes

        try:
            _LIBC = ctypes.CDLL(None)
        except OSError:
            _LIBC = False
    if _LIBC:
        _LIBC.fflush(None)


_LIBC = None


_NULL_FD: int | None = None
