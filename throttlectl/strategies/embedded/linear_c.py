"""C99 for the observer-based feedback strategies: Kalman observer, request limits, active
damping and LQG (:mod:`throttlectl.strategies.feedback`), step for step as in Python.

Each ECU sample the C does what the strategy's ``step(demand, measurement)`` does:

* *observer* (:class:`~throttlectl.strategies.observer.KalmanObserver`): the current-form correction
  ``x_k|k = x_k|k-1 + M (y_k - C x_k|k-1)`` with the measured engine and wheel speeds, then, once
  the requests are known, the prediction ``x_k+1|k = A x_k|k + B u_k``; its reset is the steady
  motion at the measured engine speed, ``x = S [-(B u + b_d T); w_e]`` with ``S`` the least-squares
  solution matrix of :func:`~throttlectl.strategies.observer.steady_state` (the same linear map);
* *request limits* (:class:`~throttlectl.strategies.requests.RequestLimits`): the air request
  clipped to its range and rate limit, then, with a fast path, the total request projected on the
  fast path's authority around the air torque predicted where it acts
  (:meth:`~throttlectl.strategies.torque_model.FastAuthority.project`, branches included);
* *active damping*: the PD on the predicted speed differences (Smith predictor), or on the measured
  difference with a plain clip to ``[M_f, M_max]`` (no observer);
* *LQG*: ``u = u_ref + u~_prev - K xi``, ``xi = (P x - z_r, u_prev - u_ref)``, ``z_r = Z_u u_ref +
  Z_d d`` the demand's steady motion, ``u_ref`` the demand clipped to each request's range.

Every table is written from the strategy's own arrays (no re-design), so the float64 build
matches the Python strategy to rounding.
"""

from __future__ import annotations

import math

import numpy as np

from throttlectl.strategies.embedded.cwriter import c_number, c_table

ERR_MEASUREMENT = 1
"""Return code of reset/step for a non-finite measured speed (the Python strategy raises a
SimulationError; the C leaves its state and the requests untouched)."""


def steady_solution_matrix(model) -> np.ndarray:
    """``S`` (n, n+1): the least-squares solution of the steady-state system of
    :func:`~throttlectl.strategies.observer.steady_state` for each unit right-hand side, so that
    ``x = S rhs`` (the solution is linear in the right-hand side)."""
    n = model.n_states - 1
    e = np.zeros(n)
    e[model.engine_speed_index] = 1.0
    lhs = np.vstack([model.A[:n, :n] - np.eye(n), e])
    return np.linalg.lstsq(lhs, np.eye(n + 1), rcond=None)[0]


def observer_c(observer, P: str) -> tuple[list[str], list[str], list[str]]:
    """``(tables, state members, functions)`` of the Kalman observer, identifiers ``P*``."""
    m = observer.model
    na, nu = m.n_states, m.n_inputs
    R = f"{P}_real"
    tables = [f"/* Kalman observer: {na} states ({', '.join(m.state_names)}) */",
              c_table("OBS_A", m.A, R),
              c_table("OBS_B", m.B, R), c_table("OBS_C", m.C, R),
              c_table("OBS_M", observer.gain, R),
              c_table("OBS_S", steady_solution_matrix(m), R),
              c_table("OBS_BD", m.A[:na - 1, na - 1], R)]
    members = [f"    {R} x_pred[{na}]; /* a priori estimate x_k|k-1 */",
               f"    {R} x[{na}]; /* a posteriori estimate x_k|k (load torque last) [N m] */"]
    funcs = [f"""\
/* x_k|k = x_k|k-1 + M (y - C x_k|k-1) */
static void obs_correct({P}_state *s, const {R} y[2])
{{
    {R} r[2];
    int i;
    mat_vec(r, OBS_C, s->x_pred, 2, {na});
    r[0] = y[0] - r[0];
    r[1] = y[1] - r[1];
    for (i = 0; i < {na}; ++i) s->x[i] = s->x_pred[i];
    mat_vec_add(s->x, OBS_M, r, {na}, 2);
}}

/* x_k+1|k = A x_k|k + B u */
static void obs_predict({P}_state *s, const {R} u[{nu}])
{{
    mat_vec(s->x_pred, OBS_A, s->x, {na}, {na});
    mat_vec_add(s->x_pred, OBS_B, u, {na}, {nu});
}}

/* Steady motion at engine speed w [rad/s], load torque T [N m], requests u [N m]. */
static void obs_reset({P}_state *s, {R} T, {R} w, const {R} u[{nu}])
{{
    {R} rhs[{na}];
    int i;
    mat_vec(rhs, OBS_B, u, {na - 1}, {nu});
    for (i = 0; i < {na - 1}; ++i) rhs[i] = -(rhs[i] + OBS_BD[i] * T);
    rhs[{na - 1}] = w;
    mat_vec(s->x_pred, OBS_S, rhs, {na - 1}, {na});
    s->x_pred[{na - 1}] = T;
    for (i = 0; i < {na}; ++i) s->x[i] = s->x_pred[i];
}}"""]
    return tables, members, funcs


def limits_c(limits, P: str, na: int) -> tuple[list[str], list[str]]:
    """``(tables, functions)`` of :class:`~throttlectl.strategies.requests.RequestLimits`:
    ``limits_steady(T, u)`` and ``limits_project(u, u_prev, x)``."""
    R = f"{P}_real"
    nu = limits.n_inputs
    lo, hi = limits.air_range
    rate = limits.rate_max_Nm_per_s
    tables = [f"/* request limits: air range [{lo:g}, {hi:g}] N m, rate {rate:g} N m/s */"]
    if math.isfinite(rate):
        air = (f"    {R} dr = (({R}){c_number(rate)}) * (({R}){c_number(limits.sample_time_s)});\n"
               f"    {R} lo = max2(({R}){c_number(lo)}, u_prev[0] - dr);\n"
               f"    {R} hi = min2(({R}){c_number(hi)}, u_prev[0] + dr);\n")
    else:
        air = f"    {R} lo = ({R}){c_number(lo)};\n    {R} hi = ({R}){c_number(hi)};\n"
    air += "    u[0] = min2(hi, max2(lo, u[0]));\n"
    tmin, tmax = limits.torque_min_Nm, limits.torque_max_Nm
    if limits.fast is None:
        steady = f"    u[0] = min2(({R}){c_number(tmax)}, max2(({R}){c_number(tmin)}, T));\n"
        funcs = [f"static void limits_steady({R} T, {R} u[1])\n{{\n{steady}}}",
                 f"static void limits_project({R} u[1], const {R} u_prev[1], const {R} *x)\n"
                 f"{{\n{air}    (void)x;\n    (void)u_prev;\n}}"]
        return tables, funcs
    f = limits.fast
    (sa, ua), (sp, up) = limits._air, limits._previous
    tables += [c_table("LIM_AIR_X", sa, R), c_table("LIM_AIR_U", ua, R),
               c_table("LIM_PREV_X", sp, R), c_table("LIM_PREV_U", up, R)]
    tlo, thi = limits.total_range
    steady = (f"    u[0] = min2(({R}){c_number(hi)}, max2(({R}){c_number(lo)}, T));\n"
              f"    u[1] = min2(({R}){c_number(thi)}, max2(({R}){c_number(tlo)}, "
              f"min2(({R}){c_number(tmax)}, max2(({R}){c_number(tmin)}, T))));\n")
    fast = [f"    {R} held[2], air, c_prev, flo, fhi;",
            "    held[0] = u[0];", "    held[1] = u_prev[1];",
            f"    mat_vec(&air, LIM_AIR_X, x, 1, {na});",
            "    mat_vec_add(&air, LIM_AIR_U, held, 1, 2);",
            f"    mat_vec(&c_prev, LIM_PREV_X, x, 1, {na});",
            "    mat_vec_add(&c_prev, LIM_PREV_U, held, 1, 2);",
            f"    flo = air + ({R}){c_number(f.lower_Nm)};",
            f"    fhi = air + ({R}){c_number(f.upper_Nm)};"]
    if math.isfinite(f.rate_Nm_per_s):
        step = f"(({R}){c_number(f.rate_Nm_per_s)}) * (({R}){c_number(limits.sample_time_s)})"
        fast += [f"    flo = max2(flo, min2(fhi, air + c_prev - {step}));",
                 f"    fhi = min2(fhi, max2(flo, air + c_prev + {step}));"]
    else:
        fast.append("    (void)c_prev;")
    fast += [f"    flo = max2(flo, ({R}){c_number(tlo)});",
             f"    fhi = min2(fhi, ({R}){c_number(thi)});",
             "    if (flo > fhi) /* the air torque is outside the total range */",
             f"        u[1] = fhi < ({R}){c_number(tlo)} ? ({R}){c_number(tlo)} : "
             f"({R}){c_number(thi)};",
             "    else",
             "        u[1] = min2(fhi, max2(flo, u[1]));"]
    funcs = [f"static void limits_steady({R} T, {R} u[{nu}])\n{{\n{steady}}}",
             "/* Air request on its range and rate, then the total on the fast path's "
             "authority. */\n"
             f"static void limits_project({R} u[{nu}], const {R} u_prev[{nu}], const {R} *x)\n"
             "{\n" + air + "\n".join(fast) + "\n}"]
    return tables, funcs


def active_damping_c(ad, P: str) -> dict:
    """The parts of the C of an :class:`~throttlectl.strategies.feedback.ActiveDamping`."""
    R = f"{P}_real"
    ts, kp, kd = c_number(ad.sample_time_s), c_number(ad.kp), c_number(ad.kd)
    if ad.observer is None:
        lo, hi = ad.limits
        return {"tables": [], "members": [f"    {R} previous; /* dw_k-1 [rad/s] */"],
                "funcs": [], "n_requests": 1, "helpers": ("max2", "min2"),
                "reset": ("    (void)demand_Nm;\n"
                          "    s->previous = engine_speed_radps - wheel_speed_radps;\n"),
                "step": (f"    {R} dw = engine_speed_radps - wheel_speed_radps;\n"
                         f"    {R} rate = (dw - s->previous) / ({R}){ts};\n"
                         f"    {R} u;\n"
                         "    s->previous = dw;\n"
                         f"    u = demand_Nm - ({R}){kp} * dw - ({R}){kd} * rate;\n"
                         f"    requests_Nm[0] = min2(({R}){c_number(hi)}, "
                         f"max2(({R}){c_number(lo)}, u));\n")}
    m = ad.observer.model
    na, nu = m.n_states, m.n_inputs
    nh = ad._predict_state.shape[0]
    tables, members, funcs = observer_c(ad.observer, P)
    lt, lf = limits_c(ad._requests, P, na)
    tables += [c_table("AD_S", ad._predict_state, R), c_table("AD_H", ad._predict_held, R), *lt]
    members += [f"    {R} u_prev[{nu}]; /* requests sent last [N m] */",
                f"    {R} previous[{nh}]; /* predicted speed differences of the last step */"]
    reset = (f"    {R} req[{nu}];\n"
             "    int i;\n"
             "    limits_steady(demand_Nm, s->u_prev);\n"
             f"    for (i = 0; i < {nu}; ++i) req[i] = "
             + ("s->u_prev[i];\n" if ad.uses_fast_path else "demand_Nm;\n")
             + "    obs_reset(s, demand_Nm, engine_speed_radps, req);\n"
             f"    mat_vec(s->previous, AD_S, s->x, {nh}, {na});\n"
             f"    mat_vec_add(s->previous, AD_H, s->u_prev, {nh}, {nu});\n")
    if ad.uses_fast_path:
        pick = ("    wanted[0] = " + ("u[1]" if nh > 1 else "demand_Nm") + ";\n"
                "    wanted[1] = u[0];\n")
    else:
        pick = "    wanted[0] = u[0];\n"
    step = (f"    {R} y[2], dw[{nh}], u[{nh}], wanted[{nu}];\n"
            "    int i;\n"
            "    y[0] = engine_speed_radps;\n    y[1] = wheel_speed_radps;\n"
            "    obs_correct(s, y);\n"
            f"    mat_vec(dw, AD_S, s->x, {nh}, {na});\n"
            f"    mat_vec_add(dw, AD_H, s->u_prev, {nh}, {nu});\n"
            f"    for (i = 0; i < {nh}; ++i) {{\n"
            f"        {R} rate = (dw[i] - s->previous[i]) / ({R}){ts};\n"
            "        s->previous[i] = dw[i];\n"
            f"        u[i] = demand_Nm - ({R}){kp} * dw[i] - ({R}){kd} * rate;\n"
            "    }\n" + pick +
            "    limits_project(wanted, s->u_prev, s->x);\n"
            f"    for (i = 0; i < {nu}; ++i) {{\n"
            "        s->u_prev[i] = wanted[i];\n"
            "        requests_Nm[i] = wanted[i];\n"
            "    }\n"
            "    obs_predict(s, s->u_prev);\n")
    return {"tables": tables, "members": members, "funcs": funcs + lf, "n_requests": nu,
            "reset": reset, "step": step,
            "helpers": ("mat_vec", "mat_vec_add", "max2", "min2")}


def reference_tables(strategy, P: str) -> list[str]:
    """Tables of the reduced model's reference: ``RED_P`` the projection of the observer state
    (load excluded) on the reduced state, ``RED_ZR = [(I - A)^-1 B, (I - A)^-1 E]`` the steady
    motion ``z_r`` of the requests ``u_ref`` and the load ``d`` (LQG and the MPC's parameter)."""
    R = f"{P}_real"
    model = strategy.model
    nz = model.n_states
    zr = np.column_stack([np.linalg.solve(np.eye(nz) - model.A, model.B),
                          np.linalg.solve(np.eye(nz) - model.A, model.E)])
    return [c_table("RED_P", model.projection, R), c_table("RED_ZR", zr, R)]


def lqg_c(lqg, P: str) -> dict:
    """The parts of the C of an :class:`~throttlectl.strategies.feedback.LQGController`."""
    R = f"{P}_real"
    m = lqg.observer.model
    na, nu = m.n_states, m.n_inputs
    nz = lqg.model.n_states
    tables, members, funcs = observer_c(lqg.observer, P)
    lt, lf = limits_c(lqg.limits, P, na)
    tables += [*reference_tables(lqg, P), c_table("LQ_K", lqg.problem.K, R), *lt]
    members += [f"    {R} u_prev[{nu}]; /* requests sent last [N m] */",
                "    long saturated_steps; /* steps a limit changed the LQ request */"]
    reset = (f"    {R} req[{nu}];\n"
             "    int i;\n"
             "    limits_steady(demand_Nm, s->u_prev);\n"
             f"    for (i = 0; i < {nu}; ++i) req[i] = "
             + ("s->u_prev[i];\n" if lqg.uses_fast_path else "demand_Nm;\n")
             + "    obs_reset(s, demand_Nm, engine_speed_radps, req);\n"
             "    s->saturated_steps = 0;\n")
    step = (f"    {R} y[2], xi[{nz + nu}], ref[{nu + 1}], zr[{nz}], u[{nu}], safe[{nu}], "
            f"excess = 0;\n"
            "    int i;\n"
            "    y[0] = engine_speed_radps;\n    y[1] = wheel_speed_radps;\n"
            "    obs_correct(s, y);\n"
            "    limits_steady(demand_Nm, ref); /* u_ref: the demand on each request's range */\n"
            f"    ref[{nu}] = s->x[{na - 1}]; /* load torque estimate [N m] */\n"
            f"    mat_vec(xi, RED_P, s->x, {nz}, {na - 1});\n"
            f"    mat_vec(zr, RED_ZR, ref, {nz}, {nu + 1});\n"
            f"    for (i = 0; i < {nz}; ++i) xi[i] -= zr[i];\n"
            f"    for (i = 0; i < {nu}; ++i) xi[{nz} + i] = s->u_prev[i] - ref[i];\n"
            f"    mat_vec(u, LQ_K, xi, {nu}, {nz + nu});\n"
            f"    for (i = 0; i < {nu}; ++i) {{\n"
            f"        u[i] = ref[i] + xi[{nz} + i] - u[i];\n"
            "        safe[i] = u[i];\n"
            "    }\n"
            "    limits_project(safe, s->u_prev, s->x);\n"
            f"    for (i = 0; i < {nu}; ++i) {{\n"
            f"        {R} d = safe[i] > u[i] ? safe[i] - u[i] : u[i] - safe[i];\n"
            "        if (d > excess) excess = d;\n"
            "        s->u_prev[i] = safe[i];\n"
            "        requests_Nm[i] = safe[i];\n"
            "    }\n"
            f"    if (excess > ({R})1e-6) s->saturated_steps += 1;\n"
            "    obs_predict(s, s->u_prev);\n")
    return {"tables": tables, "members": members, "funcs": funcs + lf, "n_requests": nu,
            "reset": reset, "step": step,
            "helpers": ("mat_vec", "mat_vec_add", "max2", "min2")}


__all__ = ["ERR_MEASUREMENT", "active_damping_c", "limits_c", "lqg_c", "observer_c",
           "reference_tables", "steady_solution_matrix"]
