"""C99 for the MPC (:class:`~throttlectl.strategies.mpc.controller.MPCController`): the observer,
the QP parameter, OSQP 1.1.3's generated solver on the condensed QP, the fallbacks and the
projection on the hard limits, step for step as the Python strategy with the OSQP backend.

Each sample: the observer's correction; ``u_ref`` (the demand clipped to each request's range)
and ``p = G_x x + G_u u_prev + G_r u_ref`` (:func:`.mpc_maps.parameter_map`); OSQP's vectors
``q, l, u`` affine in ``p``, handed to the generated solver with ``osqp_update_data_vec`` (the
matrices never change); the warm start as the backend's: the previous primal solution shifted by
one sample (last sample repeated) and the previous dual one shifted by the backend's
:class:`~throttlectl.strategies.mpc.conditioning.RowShift`; on success the plan
``u_ref + x_scale x_s + x_offset`` and its first move, else the previous plan shifted, else the
demand through the fallback ZV shaper (which runs every step); the projection on the hard
limits, counted; the observer's prediction. Every map, setting and the shift come from
:meth:`~throttlectl.strategies.mpc.osqp_backend.OSQPBackend.embedded_maps` (one source of truth).

OSQP's code generation (``osqp.OSQP.codegen``, parameters ``"matrices"``: embedded mode 2, which
keeps the adaptive rho of the Python solver) writes the solver's whole workspace as static data.
Its embedded modes have no solution polishing; the backend's condensed default does not polish
either, so the C follows the Python solver iteration for iteration (measured: the same ADMM
iteration count on every step, commands within 1e-10 N m; README "Embedded C"). A backend that
polishes has no exact export (an error). The generated workspace is one global
(``P_solver``): one MPC instance per export.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from throttlectl.strategies.embedded.assemble import design_info, sources
from throttlectl.errors import ControllerFileError
from throttlectl.strategies.embedded.cwriter import EXPORT_SOURCE, c_number, c_table
from throttlectl.strategies.embedded.linear_c import limits_c, observer_c
from throttlectl.strategies.embedded.mpc_maps import parameter_map

LIMIT_TOL_Nm = 1e-6  # as throttlectl.strategies.mpc.controller.LIMIT_TOL_Nm


def embedded_backend(controller):
    """A fresh condensed OSQP backend (no solve yet) for ``controller``'s problem: the
    controller's own options if it runs OSQP condensed, else the backend's condensed defaults
    (:data:`~throttlectl.strategies.mpc.osqp_backend.CONDENSED_OPTIONS`)."""
    from throttlectl.strategies.mpc.osqp_backend import (CONDENSED_OPTIONS, OSQPBackend,
                                                         OSQPOptions)

    backend = controller.backend
    options = getattr(backend, "options", None)
    if not (isinstance(options, OSQPOptions) and getattr(backend, "formulation", "")
            == "condensed"):
        options = CONDENSED_OPTIONS
    return OSQPBackend(controller.problem, "condensed", options)


def checked_maps(backend):
    """``backend.embedded_maps()`` with the layout the C relies on checked: ``x_map``
    diagonal, the first move the first ``n_inputs`` variables (condensed)."""
    maps = backend.embedded_maps()
    scale = np.diag(maps.x_map).copy()
    pu = maps.n_inputs
    if np.any(maps.x_map != np.diag(scale)) or np.any(maps.first_move_rows != maps.x_map[:pu]) \
            or np.any(maps.first_move_offset != maps.x_offset[:pu]):
        raise ControllerFileError(EXPORT_SOURCE, "backend", "the embedded MPC expects a "
                                  "diagonal x_map with the first move the first n_inputs "
                                  "variables (OSQP condensed)")
    if maps.settings.get("polishing"):
        raise ControllerFileError(EXPORT_SOURCE, "backend", "OSQP's generated code has no "
                                  "polishing, so an OSQP backend that polishes has no exact C "
                                  "export: set OSQPOptions(polishing=False) (the condensed "
                                  "default)")
    return maps, scale


def osqp_files(backend, prefix: str) -> dict[str, str]:
    """OSQP's generated solver for ``backend`` (fresh: no solve yet) as ``{path: text}`` under
    ``osqp/``: OSQP's sources, the workspace ``<prefix>_workspace.[ch]`` and a configuration
    header that switches OSQP to float with THROTTLECTL_FLOAT32."""
    with tempfile.TemporaryDirectory(prefix="throttlectl-osqp-") as tmp:
        folder = Path(tmp) / "gen"
        backend.solver.codegen(str(folder), parameters="matrices", extension_name=None,
                               prefix=f"{prefix}_", force_rewrite=True)
        files = {}
        for path in sorted(folder.rglob("*")):
            rel = path.relative_to(folder).as_posix()
            if path.is_dir() or rel in ("emosqp.c", "Makefile"):  # OSQP's demo main, its build
                continue
            files[f"osqp/{rel}"] = path.read_text()
    files["osqp/osqp_configure.h"] = "\n".join([
        "/* OSQP configuration of the throttlectl export (OSQP's own, plus the float switch). */",
        "#ifndef OSQP_CONFIGURE_H", "#define OSQP_CONFIGURE_H", "",
        "#define OSQP_ALGEBRA_BUILTIN", "#define OSQP_EMBEDDED_MODE 2",
        "#ifdef THROTTLECTL_FLOAT32", "#define OSQP_USE_FLOAT", "#endif", "",
        "#endif /* ifndef OSQP_CONFIGURE_H */", ""])
    return files


def _int_table(name: str, values) -> str:
    values = [int(v) for v in values]
    return f"static const int {name}[{len(values)}] = {{{', '.join(map(str, values))}}};"


def dual_lines(shift, nc: int) -> str:
    """C lines of :meth:`~throttlectl.strategies.mpc.conditioning.RowShift.apply` on the last
    dual solution ``s->y_last`` into ``ys``."""
    lines = f"        for (i = 0; i < {nc}; ++i) ys[i] = s->y_last[i];\n"
    if shift.clear.size:
        lines += f"        for (i = 0; i < {shift.clear.size}; ++i) ys[DS_CLEAR[i]] = 0;\n"
    return lines + (f"        for (i = 0; i < {shift.src.size}; ++i) "
                    "ys[DS_DST[i]] = DS_FAC[i] * s->y_last[DS_SRC[i]];\n")


def _bounds_tables(name: str, Mp: np.ndarray, v0: np.ndarray, R: str) -> list[str]:
    free = ~np.isfinite(v0)
    return [c_table(f"QP_{name}P", np.where(free[:, None], 0.0, Mp), R),
            c_table(f"QP_{name}0", np.where(free, 0.0, v0), R),
            f"static const signed char QP_{name}FREE[{v0.size}] = {{"
            + ", ".join("1" if f else "0" for f in free) + "};"]


def _shaper_parts(shaper, R: str):
    """Tables, state members, reset and step lines of the fallback FIR shaper (None: the
    demand)."""
    if shaper is None:
        return [], [], "", f"    {R} shaped = demand_Nm;\n"
    delays, gains = list(shaper.fir_delays), list(shaper.fir_gains)
    if shaper.sos:
        raise ValueError("the MPC's fallback shaper has sections; only FIR shapers are exported")
    if delays == [0] and gains == [1.0]:
        return [], [], "", f"    {R} shaped = demand_Nm;\n"
    ring = max(delays) + 1
    tables = [f"static const int SH_DELAY[{len(delays)}] = {{{', '.join(map(str, delays))}}};",
              c_table("SH_GAIN", gains, R)]
    members = [f"    {R} sh_buf[{ring}]; /* fallback shaper's input ring [N m] */",
               "    int sh_pos;"]
    reset = (f"    for (i = 0; i < {ring}; ++i) s->sh_buf[i] = demand_Nm;\n"
             "    s->sh_pos = 0;\n")
    step = (f"    {R} shaped = 0;\n"
            f"    s->sh_pos = (s->sh_pos + 1 == {ring}) ? 0 : s->sh_pos + 1;\n"
            "    s->sh_buf[s->sh_pos] = demand_Nm;\n"
            f"    for (i = 0; i < {len(delays)}; ++i) {{\n"
            "        int j = s->sh_pos - SH_DELAY[i];\n"
            f"        shaped += SH_GAIN[i] * s->sh_buf[j < 0 ? j + {ring} : j];\n"
            "    }\n")
    return tables, members, reset, step


def mpc_parts(controller, backend, P: str) -> dict:
    """The parts of the MPC's C (see the module docstring)."""
    R = f"{P}_real"
    om = controller.observer.model
    na, pu = om.n_states, om.n_inputs
    pm = parameter_map(controller)
    maps, x_scale = checked_maps(backend)
    n_p = pm.G_x.shape[0]
    nv, nc = maps.q0.size, maps.l0.size
    N = maps.horizon
    ref_rows = maps.first_move_reference
    if np.any(pm.G_x[ref_rows] != 0) or np.any(pm.G_u[ref_rows] != 0) \
            or np.any(pm.G_r[ref_rows] != np.eye(pu)):
        raise ControllerFileError(EXPORT_SOURCE, "backend", "the QP parameter's "
                                  "first_move_reference entries are not u_ref")
    shift = maps.dual_shift
    dual = shift is not None and shift.src.size > 0
    tables, members, funcs = observer_c(controller.observer, P)
    lt, lf = limits_c(controller.limits, P, na)
    st, sm, sreset, sstep = _shaper_parts(controller.fallback_shaper, R)
    tables += [*lt, "/* QP parameter p = G_x x + G_u u_prev + G_r u_ref */",
               c_table("MPC_GX", pm.G_x, R), c_table("MPC_GU", pm.G_u, R),
               c_table("MPC_GR", pm.G_r, R),
               "/* OSQP vectors: q = Q_p p + q0, l = L_p p + l0, u = U_p p + u0 */",
               c_table("QP_QP", maps.Q_p, R), c_table("QP_Q0", maps.q0, R),
               *_bounds_tables("L", maps.L_p, maps.l0, R),
               *_bounds_tables("U", maps.U_p, maps.u0, R),
               "/* physical QP variables x = XSCALE x_s + XOFF (inputs' deviations, slacks) */",
               c_table("QP_XSCALE", x_scale, R), c_table("QP_XOFF", maps.x_offset, R), *st]
    if dual:
        tables += ["/* dual warm start: y0[DST] = FAC y[SRC], y0[CLEAR] = 0, else y0 = y */",
                   _int_table("DS_SRC", shift.src), _int_table("DS_DST", shift.dst),
                   c_table("DS_FAC", shift.factor, R)]
        if shift.clear.size:
            tables.append(_int_table("DS_CLEAR", shift.clear))
    members += [f"    {R} u_prev[{pu}]; /* requests sent last [N m] */",
                f"    {R} plan[{N * pu}]; /* last plan u_0..u_N-1 [N m], inputs fastest */",
                "    int plan_index; /* plan entry sent last */",
                "    int has_plan;",
                f"    {R} warm[{nv}]; /* warm start: the last solution shifted (physical) */",
                *([f"    {R} y_last[{nc}]; /* OSQP's last dual solution */"] if dual
                  else []),
                "    int has_warm;", *sm,
                "    long solver_failures; /* QPs OSQP did not solve */",
                "    long fallback_shifted; /* steps sent from the previous plan */",
                "    long fallback_shaped; /* steps sent from the fallback shaper */",
                "    long constraint_violations; /* QP answers beyond a hard limit */",
                "    long projections; /* commands the hard limits changed */",
                f"    {R} max_violation_Nm;",
                "    long last_iterations; /* ADMM iterations of the last solve */",
                "    long last_status; /* OSQP status_val of the last solve */"]
    reset = (f"    {R} req[{pu}];\n"
             "    int i;\n"
             "    s->solver_failures = s->fallback_shifted = s->fallback_shaped = 0;\n"
             "    s->constraint_violations = s->projections = 0;\n"
             "    s->max_violation_Nm = 0;\n"
             "    s->last_iterations = 0;\n    s->last_status = 0;\n"
             "    s->has_plan = s->has_warm = 0;\n    s->plan_index = 0;\n"
             "    /* a fresh solver, as the Python backend's reset: initial rho, zero iterates */\n"
             f"    osqp_update_rho(&{P}_solver, ({R}){c_number(maps.settings['rho'])});\n"
             f"    osqp_cold_start(&{P}_solver);\n"
             "    limits_steady(demand_Nm, s->u_prev);\n" + sreset +
             f"    for (i = 0; i < {pu}; ++i) req[i] = "
             + ("s->u_prev[i];\n" if controller.uses_fast_path else "demand_Nm;\n")
             + "    obs_reset(s, demand_Nm, engine_speed_radps, req);\n")
    tol = c_number(LIMIT_TOL_Nm)
    step = (f"    {R} y[2], ref[{pu}], p[{n_p}], u[{pu}], safe[{pu}], excess = 0;\n"
            f"    OSQPFloat q[{nv}], l[{nc}], ub[{nc}], ws[{nv}]"
            + (f", ys[{nc}];\n" if dual else ";\n") +
            "    int i, ok = 1;\n"
            "    y[0] = engine_speed_radps;\n    y[1] = wheel_speed_radps;\n"
            "    obs_correct(s, y);\n"
            "    limits_steady(demand_Nm, ref); /* u_ref */\n"
            f"    mat_vec(p, MPC_GX, s->x, {n_p}, {na});\n"
            f"    mat_vec_add(p, MPC_GU, s->u_prev, {n_p}, {pu});\n"
            f"    mat_vec_add(p, MPC_GR, ref, {n_p}, {pu});\n" + sstep +
            f"    for (i = 0; i < {n_p}; ++i) if (!isfinite(p[i])) ok = 0;\n"
            "    if (ok) {\n"
            f"        mat_vec(q, QP_QP, p, {nv}, {n_p});\n"
            f"        for (i = 0; i < {nv}; ++i) q[i] += QP_Q0[i];\n"
            f"        mat_vec(l, QP_LP, p, {nc}, {n_p});\n"
            f"        mat_vec(ub, QP_UP, p, {nc}, {n_p});\n"
            f"        for (i = 0; i < {nc}; ++i) {{\n"
            "            /* as the osqp Python interface: clipped to +-OSQP_INFTY */\n"
            "            l[i] = QP_LFREE[i] ? -OSQP_INFTY : max2(l[i] + QP_L0[i], -OSQP_INFTY);\n"
            "            ub[i] = QP_UFREE[i] ? OSQP_INFTY : min2(ub[i] + QP_U0[i], OSQP_INFTY);\n"
            "        }\n"
            f"        if (osqp_update_data_vec(&{P}_solver, q, l, ub)) ok = 0;\n"
            "    }\n"
            "    if (ok && s->has_warm) {\n"
            f"        for (i = 0; i < {nv}; ++i)\n"
            "            ws[i] = (s->warm[i] - QP_XOFF[i]) / QP_XSCALE[i];\n"
            + (dual_lines(shift, nc) if dual else "") +
            f"        if (osqp_warm_start(&{P}_solver, ws, {'ys' if dual else 'OSQP_NULL'}))"
            " ok = 0;\n"
            "    }\n"
            "    if (ok) {\n"
            f"        const OSQPFloat *xs = {P}_solver.solution->x;\n"
            f"        if (osqp_solve(&{P}_solver)) ok = 0;\n"
            f"        s->last_iterations = (long){P}_solver.info->iter;\n"
            f"        s->last_status = (long){P}_solver.info->status_val;\n"
            f"        if ({P}_solver.info->status_val != OSQP_SOLVED) ok = 0;\n"
            f"        for (i = 0; ok && i < {nv}; ++i) if (!isfinite(xs[i])) ok = 0;\n"
            "        if (ok) {\n"
            f"            for (i = 0; i < {nv}; ++i)\n"
            "                s->warm[i] = xs[i] * QP_XSCALE[i] + QP_XOFF[i];\n"
            + (f"            for (i = 0; i < {nc}; ++i) s->y_last[i] = {P}_solver.solution->y[i];\n"
               if dual else "") +
            f"            for (i = 0; i < {N * pu}; ++i) s->plan[i] = ref[i % {pu}] + s->warm[i];\n"
            f"            for (i = 0; i < {(N - 1) * pu}; ++i) s->warm[i] = s->warm[i + {pu}];\n"
            "            s->has_plan = 1;\n            s->has_warm = 1;\n"
            "            s->plan_index = 0;\n"
            f"            for (i = 0; i < {pu}; ++i) u[i] = s->plan[i];\n"
            "        }\n"
            "    }\n"
            "    if (!ok) {\n"
            "        s->solver_failures += 1;\n"
            "        s->has_warm = 0;\n"
            f"        if (s->has_plan && s->plan_index + 1 < {N}) {{\n"
            "            s->plan_index += 1;\n"
            f"            for (i = 0; i < {pu}; ++i) u[i] = s->plan[s->plan_index * {pu} + i];\n"
            "            s->fallback_shifted += 1;\n"
            "        } else {\n"
            "            limits_steady(shaped, u);\n"
            "            s->fallback_shaped += 1;\n"
            "        }\n"
            "    }\n"
            f"    for (i = 0; i < {pu}; ++i) safe[i] = u[i];\n"
            "    limits_project(safe, s->u_prev, s->x);\n"
            f"    for (i = 0; i < {pu}; ++i) {{\n"
            f"        {R} d = safe[i] > u[i] ? safe[i] - u[i] : u[i] - safe[i];\n"
            "        if (d > excess) excess = d;\n"
            "    }\n"
            f"    if (excess > ({R}){tol}) {{\n"
            "        s->projections += 1;\n"
            "        if (ok) {\n"
            "            s->constraint_violations += 1;\n"
            "            if (excess > s->max_violation_Nm) s->max_violation_Nm = excess;\n"
            "        }\n"
            "    }\n"
            f"    for (i = 0; i < {pu}; ++i) {{\n"
            "        s->u_prev[i] = safe[i];\n        requests_Nm[i] = safe[i];\n    }\n"
            "    obs_predict(s, s->u_prev);\n")
    return {"tables": tables, "members": members, "funcs": funcs + lf, "n_requests": pu,
            "reset": reset, "step": step, "helpers": ("mat_vec", "mat_vec_add", "max2", "min2"),
            "settings": maps.settings}


def mpc_sources(controller, prefix: str, design=None, precision: str = "float64") -> dict:
    """``{file name: text}``: ``prefix.h``, ``prefix.c`` and OSQP's generated solver under
    ``osqp/``."""
    backend = embedded_backend(controller)
    parts = mpc_parts(controller, backend, prefix)
    settings = parts["settings"]
    extra = {"QP solver": (f"OSQP {_osqp_version()} generated code (embedded mode 2: vectors "
                           "q, l, u updated each step, adaptive rho, no polishing, as the "
                           f"backend), condensed QP, horizon {controller.settings.horizon}; "
                           "warm start: the last primal and dual solutions shifted one sample, "
                           "as the backend; Python backend of the controller: "
                           f"{getattr(controller.backend, 'name', '?')}"),
             "OSQP settings": settings,
             "build": ("gcc -std=c99 -Wall -Wextra -Werror -Iosqp/inc/public -Iosqp/inc/private "
                       "-Iosqp (OSQP's own sources: add -Wno-empty-body "
                       "-Wno-missing-field-initializers -Wno-parentheses -Wno-unused-function "
                       "-Wno-unused-parameter), link with -lm"),
             "instances": f"one: OSQP's workspace is the global {prefix}_solver",
             "float32": ("compiles (OSQP_USE_FLOAT), but OSQP does not reach its tolerances in "
                         "float: not usable as it is (README, 'Embedded C')")}
    info = design_info(controller, design, precision, extra)
    files = sources(prefix, "anti-jerk MPC (Kalman filter + condensed QP on OSQP)", parts, info,
                    precision, controller.sample_time_s,
                    includes=("osqp.h", "types.h", "algebra_impl.h", "auxil.h",
                              f"{prefix}_workspace.h"),
                    header_extra=(f"#define {prefix.upper()}_HORIZON "
                                  f"{controller.settings.horizon}",))
    files.update(osqp_files(backend, prefix))
    return files


def _osqp_version() -> str:
    try:
        import osqp

        return osqp.__version__
    except ImportError:  # pragma: no cover - the backend needed it already
        return "?"


__all__ = ["embedded_backend", "mpc_parts", "mpc_sources", "osqp_files"]
