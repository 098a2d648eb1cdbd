"""What a backend returns for one MPC step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from throttlectl.errors import ThrottlectlError


class BackendUnavailable(ThrottlectlError, ImportError):
    """The solver a backend needs is not installed (or lacks the QP plugin asked for)."""


class SolverError(ThrottlectlError):
    """The QP solver itself raised (its own error type, e.g. ``osqp.OSQPException``), converted
    by the backend. The controller falls back on it; any other exception from a backend is a
    programming error and propagates."""


@dataclass(frozen=True)
class Solution:
    """Result of one solve.

    Attributes
    ----------
    ok : bool
        The solver reports an optimal solution.
    status : str
        The solver's own status text.
    moves : ndarray or None
        Planned torque deviations ``u~_0..u~_{N-1}`` from the reference torque [N m].
    x : ndarray or None
        Whole primal solution (for warm starts).
    y : ndarray or None
        Dual solution, where the solver gives one.
    """

    ok: bool
    status: str
    moves: np.ndarray | None = None
    x: np.ndarray | None = None
    y: np.ndarray | None = None

    @property
    def first_move(self) -> float:
        return float(self.moves[0])
