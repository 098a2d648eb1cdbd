"""Reference models of the desired vehicle acceleration: the calibrator's "feel" of the MPC.

The pedal asks for a torque; its steady acceleration ``a_t`` [m/s^2] (the uniformly
accelerating driveline at the demand, :mod:`.problem`) is the *target*. A reference model shapes
how the desired acceleration ``a_des`` approaches it, a unit-DC-gain linear system sampled
exactly (ZOH) at the ECU period::

    s_{k+1} = A_r s_k + B_r a_t,k,      a_des,k = C_r s_k

* ``"step"``: no state, ``a_des = a_t`` (the MPC alone decides how fast to follow);
* ``"first_order"``: ``1 / (tau s + 1)``, ``time_constant_s``;
* ``"second_order"``: ``w^2 / (s^2 + 2 zeta w s + w^2)``, ``natural_frequency_hz`` and
  ``damping_ratio`` (1: critically damped, no overshoot).

Over the horizon the target is held (no preview of the pedal), so the desired accelerations
``a_des,k+1..a_des,k+N`` are affine in ``(s_k, a_t,k)`` (:meth:`ReferenceModel.preview`). A
nonlinear shape (a jerk-limited ramp whose duration grows with the step) would make the QP's
parameter a nonlinear function of the reference state; the linear models keep the whole step of
the controller an affine map before the QP (:meth:`~.problem.MPCProblem.parameter_map`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from throttlectl.errors import design_error

REFERENCE_MODELS = ("step", "first_order", "second_order")

__all__ = ["REFERENCE_MODELS", "ReferenceModel"]


@dataclass(frozen=True)
class ReferenceModel:
    """A reference model (module docstring).

    Attributes
    ----------
    kind : {"step", "first_order", "second_order"}
    time_constant_s : float
        ``tau`` of ``"first_order"`` [s], > 0.
    natural_frequency_hz : float
        ``w / 2 pi`` of ``"second_order"`` [Hz], > 0.
    damping_ratio : float
        ``zeta`` of ``"second_order"`` [-], > 0.
    """

    kind: str = "step"
    time_constant_s: float = 0.1
    natural_frequency_hz: float = 2.0
    damping_ratio: float = 1.0

    def __post_init__(self):
        if self.kind not in REFERENCE_MODELS:
            raise design_error("reference_model", f"expected one of "
                                                  f"{', '.join(REFERENCE_MODELS)}, got "
                                                  f"{self.kind!r}")
        for name in ("time_constant_s", "natural_frequency_hz", "damping_ratio"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise design_error(f"reference_{name}" if name != "natural_frequency_hz"
                                   else "reference_frequency_hz",
                                   f"must be a finite number > 0, got {v!r}")

    @property
    def n_states(self) -> int:
        return {"step": 0, "first_order": 1, "second_order": 2}[self.kind]

    def discrete(self, sample_time_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(A_r, B_r, C_r)``: ``(nr, nr)``, ``(nr,)``, ``(nr,)``, exact ZOH at the period."""
        ts = float(sample_time_s)
        if self.kind == "step":
            return np.zeros((0, 0)), np.zeros(0), np.zeros(0)
        if self.kind == "first_order":
            a = math.exp(-ts / self.time_constant_s)
            return np.array([[a]]), np.array([1.0 - a]), np.array([1.0])
        w = 2.0 * math.pi * self.natural_frequency_hz
        Ac = np.array([[0.0, 1.0], [-w * w, -2.0 * self.damping_ratio * w]])
        Bc = np.array([0.0, w * w])
        # exp([[A, B], [0, 0]] ts) = [[A_d, B_d], [0, 1]]: the exact ZOH discretisation.
        E = np.zeros((3, 3))
        E[:2, :2], E[:2, 2] = Ac * ts, Bc * ts
        Phi = scipy.linalg.expm(E)
        return Phi[:2, :2], Phi[:2, 2], np.array([1.0, 0.0])

    def steady_state(self, target: float, sample_time_s: float) -> np.ndarray:
        """The state at rest at ``target`` (``a_des = target``)."""
        A, B, _ = self.discrete(sample_time_s)
        if not A.size:
            return np.zeros(0)
        return np.linalg.solve(np.eye(A.shape[0]) - A, B * float(target))

    def preview(self, sample_time_s: float, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """``(P_s, P_a)``, ``(N, nr)`` and ``(N,)``: ``a_des,k+j = P_s[j-1] s_k + P_a[j-1] a_t``
        for ``j = 1..N``, the target held."""
        A, B, C = self.discrete(sample_time_s)
        if not A.size:
            return np.zeros((horizon, 0)), np.ones(horizon)
        Ps, Pa = np.zeros((horizon, A.shape[0])), np.zeros(horizon)
        S, b = np.eye(A.shape[0]), np.zeros(A.shape[0])
        for j in range(horizon):
            S, b = A @ S, A @ b + B           # s_{k+j+1} = A^(j+1) s_k + (sum A^i B) a_t
            Ps[j], Pa[j] = C @ S, C @ b
        return Ps, Pa
