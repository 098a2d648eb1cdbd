"""DAQP backend: the condensed QP solved by a dual active-set solver (dense).

Exact to round-off and, on a few tens of variables, the fastest solver measured on this problem
(``/work/shared/notes/mpc_solvers.md``); used as the near-limit reference of the benchmark and as
an oracle in the tests.
"""

from __future__ import annotations

import numpy as np

from throttlectl.errors import design_error
from throttlectl.strategies.mpc.problem import MPCProblem
from throttlectl.strategies.mpc.solution import BackendUnavailable, Solution

INFINITY = 1e30


class DAQPBackend:
    """MPC QP (condensed) solved by daqp. Parameters as :class:`OSQPBackend`."""

    name = "daqp"

    def __init__(self, problem: MPCProblem, formulation: str = "condensed"):
        if formulation != "condensed":
            raise design_error("formulation", "the daqp backend needs the condensed formulation")
        try:
            import daqp
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise BackendUnavailable("the 'daqp' backend needs the daqp package "
                                     "(pip install daqp)") from exc
        self._daqp = daqp
        self.problem = problem
        self.qp = problem.qp("condensed")
        self.H = np.ascontiguousarray(self.qp.H.toarray())
        self.A = np.ascontiguousarray(self.qp.A.toarray()[self.qp.n_bounds:])
        self.formulation = formulation

    def reset(self) -> None:
        """Nothing carries over between solves (each call starts from scratch)."""

    def solve(self, p: np.ndarray, x0=None, y0=None) -> Solution:
        if not np.all(np.isfinite(p)):  # a solver is never handed a NaN (see casadi_backend)
            return Solution(False, "non-finite QP parameter")
        q, l, u = self.qp.vectors(p)
        l = np.clip(l, -INFINITY, INFINITY)
        u = np.clip(u, -INFINITY, INFINITY)
        x, _, flag, _ = self._daqp.solve(self.H, q, self.A, u, l)
        if flag != 1 or not np.all(np.isfinite(x)):
            return Solution(False, f"daqp exitflag {flag}")
        x = self.qp.unscale(np.asarray(x))
        return Solution(True, "optimal", x[self.qp.input_slice].copy(), x)
