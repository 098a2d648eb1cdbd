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
        self._model = None
        self.last_iterations = 0

    def reset(self) -> None:
        """Forget the workspace: the next solve sets it up afresh, so that a controller reset
        and run again takes the same steps as a new one (the kept workspace warm-starts each
        solve from the previous active set)."""
        self._model = None

    def solve(self, p: np.ndarray, x0=None, y0=None) -> Solution:
        if not np.all(np.isfinite(p)):  # a solver is never handed a NaN (see casadi_backend)
            return Solution(False, "non-finite QP parameter")
        q, l, u = self.qp.vectors(p)
        if self._model is None:
            # One workspace per run: H and A are constant, so daqp factorises them once
            # (``daqp.solve`` sets up on every call: measured 0.84-1.07 ms against 0.08-0.09 ms
            # per QP of an SI closed loop, the same solutions to daqp's tolerance, 9e-7).
            # daqp reads the vectors in place: they live in buffers of this backend.
            self._f, self._upper, self._lower = q.copy(), u.clip(-INFINITY, INFINITY), \
                l.clip(-INFINITY, INFINITY)
            self._model = self._daqp.Model()
            flag, _ = self._model.setup(self.H, self._f, self.A, self._upper, self._lower)
        else:
            np.copyto(self._f, q)
            np.clip(u, -INFINITY, INFINITY, out=self._upper)
            np.clip(l, -INFINITY, INFINITY, out=self._lower)
            flag = self._model.update(f=self._f, bupper=self._upper, blower=self._lower)
        if flag < 0:
            self._model = None
            return Solution(False, f"daqp set-up exitflag {flag}")
        x, _, flag, info = self._model.solve()
        self.last_iterations = int(info.get("iterations", 0))
        if flag != 1 or not np.all(np.isfinite(x)):
            self._model = None  # start the next solve from a clean workspace
            return Solution(False, f"daqp exitflag {flag}")
        x = self.qp.unscale(np.asarray(x, dtype=float))
        return Solution(True, "optimal", x[self.qp.input_slice].copy(), x)
