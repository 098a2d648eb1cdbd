"""OSQP backend: the QP is set up once, each step updates ``q``, ``l``, ``u`` and warm starts.

OSQP is a first-order (ADMM) solver; on the reduced control model the Hessian is well enough
conditioned that tight tolerances plus *polishing* (an equality-constrained solve on the guessed
active set) give the active-set solution to ~1e-9 in a few tens of iterations. Without
polishing the default tolerance leaves the moves off by up to ~1 N m when saturated (see
``/work/shared/notes/mpc_solvers.md``).
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from throttlectl.strategies.mpc.problem import MPCProblem, ParametricQP
from throttlectl.strategies.mpc.solution import BackendUnavailable, Solution, SolverError


@dataclass(frozen=True)
class OSQPOptions:
    """OSQP settings used by the backend (see the OSQP documentation)."""

    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    polishing: bool = True
    max_iter: int = 4000
    adaptive_rho: bool = True
    scaling: int = 10
    time_limit_s: float = 1e10  # [s]; OSQP needs > 0, so "none" is a very large value


class OSQPBackend:
    """MPC QP solved by OSQP.

    Parameters
    ----------
    problem : MPCProblem
    formulation : {"condensed", "sparse"}
    options : OSQPOptions
    """

    name = "osqp"

    def __init__(self, problem: MPCProblem, formulation: str = "condensed",
                 options: OSQPOptions = OSQPOptions()):
        try:
            import osqp
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise BackendUnavailable("the 'osqp' backend needs the osqp package "
                                     "(pip install osqp)") from exc
        self._osqp = osqp
        self.problem = problem
        self.qp: ParametricQP = problem.qp(formulation)
        self.formulation = formulation
        self.options = options
        self._P = sp.triu(self.qp.H, format="csc")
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
        o = self.options
        q, l, u = self.qp.vectors(np.zeros(self.problem.n_parameters))
        self.solver = self._osqp.OSQP()
        self.solver.setup(self._P, q, self.qp.A, l, u, verbose=False,
                          eps_abs=o.eps_abs, eps_rel=o.eps_rel, polishing=o.polishing,
                          max_iter=o.max_iter, adaptive_rho=o.adaptive_rho, scaling=o.scaling,
                          time_limit=o.time_limit_s, warm_starting=True)
        self.last_iterations = 0

    def solve(self, p: np.ndarray, x0: np.ndarray | None = None,
              y0: np.ndarray | None = None) -> Solution:
        """Solve for parameter ``p``, warm started at ``(x0, y0)`` if given."""
        if not np.all(np.isfinite(p)):  # a solver is never handed a NaN (see casadi_backend)
            return Solution(False, "non-finite QP parameter")
        q, l, u = self.qp.vectors(p)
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
            return Solution(False, str(res.info.status))
        x = self.qp.unscale(res.x)
        return Solution(True, str(res.info.status), x[self.qp.input_slice].copy(), x,
                        res.y.copy())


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
