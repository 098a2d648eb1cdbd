"""The feedback strategies as discrete linear controllers: ``control.StateSpace`` realisations.

Within its limits (no request projected on the torque range, the rate limit or the fast path's
authority) every feedback strategy of :mod:`throttlectl.strategies.feedback` and the MPC's
unconstrained equivalent is an affine map of its measurements and the driver's demand; this
module writes it as a discrete state space at the ECU period, for loop analysis
(:mod:`throttlectl.evaluation.margins`)::

    s[k+1] = A s[k] + B [y_k; u_d,k]
    u_k    = C s[k] + D [y_k; u_d,k]

inputs ``y = (engine_speed_radps, wheel_speed_radps)`` (both on the engine shaft) and
``torque_demand_Nm``; outputs the requests (``air_request``, and ``total_request`` with the fast
path), in deviations from a steady motion (the strategy's steady state is a fixed point of its
step, so the deviations of a stepped strategy follow this system exactly while no limit acts:
``tests/test_margins.py`` checks it to 1e-9).

*Active damping* (classic): ``s = dw_{k-1}``, ``u = u_d - (K_p + K_d/Ts) dw_k + (K_d/Ts) dw_{k-1}``.
With the Smith predictor, ``s = (x^_k|k-1, dw^_{k-1}, u_{k-1})``: the current-form Kalman
correction ``x^_k|k = (I - M C) x^_k|k-1 + M y_k``, the predicted speed differences
``dw^ = S x^_k|k + H u_{k-1}`` (one row per horizon), the PD on them, then the observer's
prediction ``x^_k+1|k = A_o x^_k|k + B_o u_k``.

*LQG* and the unconstrained MPC: ``s = (x^_k|k-1, u_{k-1})``; with ``z~ = P x^_k|k - Z_u u_r`` the
deviation of the reduced state from the demand's steady motion (``P`` the projection minus the
load's share ``(I - A)^-1 E`` of the steady state, ``Z_u = (I - A)^-1 B``) and
``xi = (z~, u_{k-1} - u_r)``, the move ``u_k = u_{k-1} - K xi`` (:func:`lq_controller`), ``u_r``
the demand on every request (inside the requests' ranges).
"""

from __future__ import annotations

import control
import numpy as np

MEASUREMENT_INPUTS = ("engine_speed_radps", "wheel_speed_radps")
DEMAND_INPUT = "torque_demand_Nm"
INPUTS = MEASUREMENT_INPUTS + (DEMAND_INPUT,)


def _ss(A, B, C, D, sample_time_s: float, outputs, name: str) -> control.StateSpace:
    A = np.atleast_2d(np.asarray(A, dtype=float))
    return control.ss(A, np.asarray(B, dtype=float).reshape(A.shape[0], len(INPUTS)),
                      np.asarray(C, dtype=float).reshape(len(outputs), A.shape[0]),
                      np.asarray(D, dtype=float).reshape(len(outputs), len(INPUTS)),
                      sample_time_s, inputs=list(INPUTS), outputs=list(outputs),
                      name=name.replace(".", "_"))  # python-control forbids '.' in a name


def _correction(observer):
    """``(A_x, M)``: the current-form correction ``x^_k|k = A_x x^_k|k-1 + M y_k``."""
    m = observer.model
    M = observer.gain
    return np.eye(m.n_states) - M @ m.C, M


def active_damping_controller(ad) -> control.StateSpace:
    """The linear controller of an :class:`~throttlectl.strategies.feedback.ActiveDamping`.

    Returns
    -------
    control.StateSpace
        Discrete at ``ad.sample_time_s``; inputs :data:`INPUTS`, outputs the requests (module
        docstring).
    """
    ts, g, h = ad.sample_time_s, ad.kp + ad.kd / ad.sample_time_s, ad.kd / ad.sample_time_s
    name = f"{ad.name} (linear)"
    if ad.observer is None:
        cy = np.array([1.0, -1.0, 0.0])
        return _ss([[0.0]], cy, [[h]], -g * cy + np.array([0.0, 0.0, 1.0]), ts,
                   ("air_request",), name)
    m = ad.observer.model
    Ax, M = _correction(ad.observer)
    na, p = m.n_states, m.n_inputs
    S, H = ad._predict_state, ad._predict_held           # (nh, na), (nh, p)
    nh = S.shape[0]
    # The requests from the PD outputs: air only -> the first; fast path -> (air, total).
    sel = np.zeros((p, nh))
    pass_demand = np.zeros(p)
    if ad.uses_fast_path:
        sel[1, 0] = 1.0
        if nh > 1:
            sel[0, 1] = 1.0
        else:
            pass_demand[0] = 1.0                          # air request = the driver's demand
    else:
        sel[0, 0] = 1.0
    ns = na + nh + p
    X = np.hstack([Ax, np.zeros((na, nh + p))])           # x^_k|k from the state
    DW = S @ X
    DW[:, na + nh:] += H
    DWy = S @ M
    U = sel @ (-g * DW + np.hstack([np.zeros((nh, na)), h * np.eye(nh), np.zeros((nh, p))]))
    Uy = -g * sel @ DWy
    Ud = sel @ np.ones(nh) + pass_demand
    A = np.zeros((ns, ns))
    B = np.zeros((ns, len(INPUTS)))
    A[:na] = m.A @ X + m.B @ U
    B[:na, :2] = m.A @ M + m.B @ Uy
    B[:na, 2] = m.B @ Ud
    A[na:na + nh] = DW
    B[na:na + nh, :2] = DWy
    A[na + nh:] = U
    B[na + nh:, :2] = Uy
    B[na + nh:, 2] = Ud
    D = np.column_stack([Uy, Ud])
    return _ss(A, B, U, D, ts, m.path.input_names, name)


def lq_controller(observer, model, problem, sample_time_s: float,
                  name: str) -> control.StateSpace:
    """The linear controller ``Kalman filter + LQR`` of LQG and of the unconstrained MPC.

    Parameters
    ----------
    observer : KalmanObserver
    model : ControlModel
        The reduced control model (its projection maps the observer's state).
    problem : MPCProblem
        Its ``K`` is the LQR gain on ``xi = (z~, u~_prev)``.
    sample_time_s : float
    name : str
    """
    om = observer.model
    Ax, M = _correction(observer)
    na, p, nz = om.n_states, om.n_inputs, model.n_states
    inv = np.linalg.inv(np.eye(nz) - model.A)
    Zu, Ze = inv @ model.B, inv @ model.E
    Px = np.hstack([model.projection, -Ze[:, None]])       # z~ from x^_k|k (the load is last)
    Kz, Ku = problem.K[:, :nz], problem.K[:, nz:]
    ones = np.ones(p)
    Ux = -Kz @ Px                                         # on x^_k|k
    Uu = np.eye(p) - Ku
    Ud = Kz @ Zu @ ones + Ku @ ones
    U = np.hstack([Ux @ Ax, Uu])
    Uy = Ux @ M
    ns = na + p
    A = np.zeros((ns, ns))
    B = np.zeros((ns, len(INPUTS)))
    A[:na, :na] = om.A @ Ax
    A[:na] += om.B @ U
    B[:na, :2] = om.A @ M + om.B @ Uy
    B[:na, 2] = om.B @ Ud
    A[na:] = U
    B[na:, :2] = Uy
    B[na:, 2] = Ud
    return _ss(A, B, U, np.column_stack([Uy, Ud]), sample_time_s, om.path.input_names, name)


__all__ = ["DEMAND_INPUT", "INPUTS", "MEASUREMENT_INPUTS", "active_damping_controller",
           "lq_controller"]
