"""The MPC's affine maps for the embedded export, each in ONE function so that it can be swapped
for the owner module's own once that exists.

* :func:`parameter_map`: the QP parameter ``p = (z~_0, u~_prev, u_ref, d)`` of
  :meth:`~throttlectl.strategies.mpc.problem.MPCProblem.parameter` as an affine function of the
  observer's a posteriori state ``x`` (load torque last), the requests sent last ``u_prev`` and
  the reference requests ``u_ref`` (the demand clipped to each request's range, the one nonlinear
  part, computed by the C as :func:`~throttlectl.strategies.torque_model.reference_requests`)::

      p = G_x x + G_u u_prev + G_r u_ref,   z~_0 = P x[:-1] - Z_u u_ref - Z_d d,   d = x[-1]

  read from :meth:`~throttlectl.strategies.mpc.controller.MPCController.parameter_map`, the
  controller's own map (the export covers ``reference_model = "step"``: a reference model
  with a state of its own is not exported yet);
* :func:`osqp_maps`: the vectors handed to OSQP, ``q = Q_p p + q0``, ``l = L_p p + l0``,
  ``u = U_p p + u0`` (``+-inf`` clipped to ``+-OSQP_INFTY`` as the osqp Python interface does),
  the first move from OSQP's primal solution (``u_0 = u_ref + x_scale[:p] x_s[:p]``) and the
  solver settings (to be replaced by ``OSQPBackend.embedded_maps()``).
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


@dataclass(frozen=True, eq=False)
class OSQPMaps:
    """What the embedded solver needs besides OSQP's own workspace.

    Attributes
    ----------
    Q_p, q0, L_p, l0, U_p, u0 : ndarray
        ``q = Q_p p + q0`` etc.; rows of ``l0`` (``u0``) at ``-inf`` (``+inf``) are constant
        ``-OSQP_INFTY`` (``+OSQP_INFTY``), their ``L_p`` (``U_p``) rows unused.
    x_scale : ndarray
        Physical variables from OSQP's, ``x = x_scale * x_s``.
    horizon, n_inputs : int
        The first ``horizon * n_inputs`` variables are the planned request deviations
        ``u~_0 .. u~_{N-1}``, inputs fastest.
    settings : dict
        OSQP settings of the backend (the embedded solver has no polishing: OSQP's embedded
        modes leave it out).
    infinity : float
        ``OSQP_INFTY``.
    """

    Q_p: np.ndarray
    q0: np.ndarray
    L_p: np.ndarray
    l0: np.ndarray
    U_p: np.ndarray
    u0: np.ndarray
    x_scale: np.ndarray
    horizon: int
    n_inputs: int
    settings: dict
    infinity: float


def osqp_maps(backend) -> OSQPMaps:
    """The maps of an :class:`~throttlectl.strategies.mpc.osqp_backend.OSQPBackend` (condensed
    formulation: the first move is the first ``n_inputs`` variables)."""
    qp = backend.qp
    pu = backend.problem.n_inputs
    horizon = backend.problem.settings.horizon
    inf = float(backend.solver.constant("OSQP_INFTY"))
    st = backend.solver.settings
    names = ("rho", "sigma", "alpha", "eps_abs", "eps_rel", "eps_prim_inf", "eps_dual_inf",
             "max_iter", "check_termination", "scaling", "adaptive_rho",
             "adaptive_rho_interval", "warm_starting", "polishing")
    settings = {k: (getattr(st, k).item() if hasattr(getattr(st, k), "item") else
                    getattr(st, k)) for k in names}
    return OSQPMaps(Q_p=np.asarray(qp.Q_p, float), q0=np.asarray(qp.q0, float),
                    L_p=np.asarray(qp.L_p, float), l0=np.asarray(qp.l0, float),
                    U_p=np.asarray(qp.U_p, float), u0=np.asarray(qp.u0, float),
                    x_scale=np.asarray(qp.x_scale, float), horizon=int(horizon), n_inputs=pu,
                    settings=settings, infinity=inf)


__all__ = ["OSQPMaps", "ParameterMap", "osqp_maps", "parameter_map"]
