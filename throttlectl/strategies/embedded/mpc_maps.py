"""The MPC's parameter map for the embedded export.

:func:`parameter_map`: the QP parameter ``p = (z~_0, u~_prev, u_ref, d)`` of
  :meth:`~throttlectl.strategies.mpc.problem.MPCProblem.parameter` as an affine function of the
  observer's a posteriori state ``x`` (load torque last), the requests sent last ``u_prev`` and
  the reference requests ``u_ref`` (the demand clipped to each request's range, the one nonlinear
  part, computed by the C as :func:`~throttlectl.strategies.torque_model.reference_requests`)::

      p = G_x x + G_u u_prev + G_r u_ref,   z~_0 = P x[:-1] - Z_u u_ref - Z_d d,   d = x[-1]

  read from :meth:`~throttlectl.strategies.mpc.controller.MPCController.parameter_map`, the
  controller's own map (the export covers ``reference_model = "step"``: a reference model
  with a state of its own is not exported yet).

The vectors handed to OSQP (``q, l, u`` affine in ``p``), the solver settings and the warm
starts come from :meth:`~throttlectl.strategies.mpc.osqp_backend.OSQPBackend.embedded_maps`, the
backend's own (:mod:`.mpc_c`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class ParameterMap:
    """``p = G_x x + G_u u_prev + G_r u_ref`` (see the module docstring).

    Attributes
    ----------
    G_x : ndarray (n_p, n_a)
    G_u, G_r : ndarray (n_p, p)
    """

    G_x: np.ndarray
    G_u: np.ndarray
    G_r: np.ndarray

    def __call__(self, x: np.ndarray, u_prev: np.ndarray, u_ref: np.ndarray) -> np.ndarray:
        return self.G_x @ x + self.G_u @ u_prev + self.G_r @ u_ref


def parameter_map(controller) -> ParameterMap:
    """The parameter map of an :class:`~throttlectl.strategies.mpc.controller.MPCController`:
    its own :meth:`~throttlectl.strategies.mpc.controller.MPCController.parameter_map` (one
    source of truth), without the reference model's state, which the export does not cover."""
    from throttlectl.errors import ControllerFileError

    pm = controller.parameter_map()
    if pm.M_s.size:
        raise ControllerFileError(controller.name, "parameters.reference_model",
                                  "the embedded C export covers reference_model = \"step\" "
                                  "only (a reference model's own state is not exported yet)")
    return ParameterMap(np.asarray(pm.M_x, float), np.asarray(pm.M_u, float),
                        np.asarray(pm.M_r, float))


__all__ = ["ParameterMap", "parameter_map"]
