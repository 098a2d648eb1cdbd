"""CasADi backend: the compiled :class:`~throttlectl.strategies.mpc.qp.ParametricQP` handed to
CasADi's low-level QP interface ``casadi.conic`` (plugins ``"qpoases"``, active set, exact, or
``"osqp"``).

One formulation, not two: the matrices are the problem's condensed QP (the same every other
backend solves, :mod:`.linear_qp`), set up once; each step passes the parameter's vectors
``q, l, u``. The QP's leading simple bounds (:attr:`~.qp.ParametricQP.n_bounds`) go to CasADi as
variable bounds ``lbx, ubx``, the other rows as ``lba <= A x <= uba``. The independent check of
the condensing that the symbolic formulation used to give is now ``tests/test_linear_mpc.py``
(the QP against a least-squares closed form, and ``control.optimal``).
"""

from __future__ import annotations

import numpy as np

from throttlectl.errors import design_error
from throttlectl.strategies.mpc.osqp_backend import quiet_stdout
from throttlectl.strategies.mpc.solution import BackendUnavailable, Solution

QP_PLUGINS = ("qpoases", "osqp")
INFINITY = 1e20
"""CasADi's conic takes no infinite variable bound for every plugin; this large value is
"none" (qpOASES' own infinity is 1e20)."""


def _dm(ca, M):
    """A ``casadi.DM`` with the sparsity of the scipy matrix ``M``."""
    M = M.tocsc()
    M.sort_indices()
    sparsity = ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())
    return ca.DM(sparsity, M.data.tolist())


class CasadiBackend:
    """The problem's condensed QP solved through ``casadi.conic``.

    Parameters
    ----------
    problem
        Anything with ``qp(formulation)`` and ``n_parameters`` (an anti-jerk
        :class:`~.problem.MPCProblem` or a general :class:`~.linear_mpc.LinearMPC`).
    plugin : {"qpoases", "osqp"}
        CasADi QP plugin.
    """

    name = "casadi"

    def __init__(self, problem, plugin: str = "qpoases"):
        try:
            import casadi as ca
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise BackendUnavailable("the 'casadi' backend needs casadi (pip install casadi)") \
                from exc
        if plugin not in QP_PLUGINS:
            raise design_error("qp_plugin", f"expected one of {', '.join(QP_PLUGINS)}, got "
                                            f"{plugin!r}")
        if not ca.has_conic(plugin):
            raise BackendUnavailable(f"this casadi build has no {plugin!r} QP plugin")
        self.problem = problem
        self.plugin = plugin
        self.formulation = "condensed"
        self.qp = problem.qp("condensed")
        nb = self.qp.n_bounds
        A = self.qp.A.tocsr()
        self._H = _dm(ca, self.qp.H)
        self._A = _dm(ca, A[nb:])
        opts = {"error_on_fail": False, "print_time": False}
        if plugin == "qpoases":
            opts.update(printLevel="none", sparse=False)
        else:
            opts["osqp"] = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7,
                            "polishing": True, "max_iter": 8000}
        with quiet_stdout():  # qpOASES prints its banner when the solver is instantiated
            self._solver = ca.conic("throttlectl_mpc", plugin,
                                    {"h": self._H.sparsity(), "a": self._A.sparsity()}, opts)
        self._nb = nb

    def reset(self) -> None:
        """Nothing to reset here: each call is given no warm start (measured by
        ``benchmarks/mpc_speed.py``: a re-used controller solves as fast as a fresh one)."""

    def solve(self, p: np.ndarray, x0=None, y0=None) -> Solution:
        if not np.all(np.isfinite(p)):
            # CasADi's conic checks its bounds (NaN fails "LBA <= UBA") and, on that exception,
            # prints every input of the QP to the C-level stderr (~4 kB per call, 1.5 MB a run)
            # before raising: never call it with a non-finite parameter.
            return Solution(False, "non-finite QP parameter")
        q, l, u = self.qp.vectors(p)
        l, u = np.clip(l, -INFINITY, INFINITY), np.clip(u, -INFINITY, INFINITY)
        nb, nv = self._nb, self.qp.n_variables
        lbx, ubx = np.full(nv, -INFINITY), np.full(nv, INFINITY)
        lbx[:nb], ubx[:nb] = l[:nb], u[:nb]
        try:
            with quiet_stdout():  # qpOASES prints its banner when its first QP is created
                sol = self._solver(h=self._H, g=q, a=self._A, lba=l[nb:], uba=u[nb:], lbx=lbx,
                                   ubx=ubx)
        except RuntimeError as exc:  # a failed solve with error_on_fail
            return Solution(False, f"casadi: {exc}")
        x = np.asarray(sol["x"], dtype=float).ravel()
        ok = bool(self._solver.stats().get("success", False))
        if not ok or not np.all(np.isfinite(x)):
            return Solution(False, f"{self.plugin}: not solved")
        x = self.qp.unscale(x)
        return Solution(True, "optimal", x[self.qp.input_slice].copy(), x)
