"""Textbook linear MPC on the full Example 31.1 driveline, through the general MPC layer.

The problem (issue 12, item 2), stated exactly:

* plant ``genta_ex31_1`` (Eq. 31.54, no structural damping): 16 states, all measured, exact
  ZOH discretisation at ``Ts = 10 ms``;
* input ``u``: engine torque in deviation from the 3.5 N m trim [N m],
  ``-3.5 <= u <= 36.5`` (0..40 N m absolute), ``|u_k - u_{k-1}| <= 4 N m`` per step, ``u_{-1}``
  the input applied last; the road load is held at its trim (deviation 0);
* output ``y``: the vehicle node's angular acceleration reduced to the engine shaft [rad/s^2]
  (the derivative of the state ``vehicle_speed_radps``; at sample ``k`` with the torque held
  from ``k - 1``, the convention of :mod:`throttlectl.strategies.mpc.terms`), in deviation from
  the trim;
* cost ``sum_{k=1..N} (y_k - r_k)^2 + 1e-4 sum_{k=0..N-1} (u_k - u_{k-1})^2``, ``N = 30``, no
  terminal cost, no preview (the reference is held over the horizon at its present value);
* ``r`` steps at sample 10 (0.1 s) from 0 to ``36.5 N m / J_tot`` [rad/s^2], ``J_tot`` the sum of
  all reduced inertias (the rigid driveline's acceleration at the full torque deviation).

:func:`closed_loop` runs 200 closed-loop steps on the exact discrete plant from the trim on one
backend; :func:`run_all` on every backend. OSQP runs with tightened tolerances,
``eps_abs = eps_rel = 1e-8``, OSQP's Ruiz scaling, rho 0.1 and polishing (the backend's defaults
are tuned on the reduced 2-state anti-jerk model, unscaled; on this full 16-state model they reach
OSQP's iteration limit at the reference step): measured max first-move difference from daqp over
the 200 steps 1.9e-4 N m condensed and sparse; at 1e-6, 1.3e-3 N m condensed (beyond the 1e-3
the test asks). CasADi's osqp plugin keeps the backend's own
1e-7 (1.2e-4 N m); qpOASES is exact (1.4e-9 N m).

Usage::

    python examples/genta_ex31_1_mpc.py OUT.csv

writes one row per step: ``step, time_s, reference_radps2`` and, per backend, ``u_<b>_Nm``
and ``y_<b>_radps2``.
"""

from __future__ import annotations

import argparse
import sys

import control
import numpy as np

from throttlectl.io.atomic import atomic_write_text
from throttlectl.io.tables import rows_to_csv
from throttlectl.plant.driveline import load_plant
from throttlectl.strategies.mpc import (InputLimit, InputMoveLimit, LinearMPC, OSQPOptions,
                                        PenaliseMove, TrackOutput, make_backend)

TS = 0.01                    # [s]
HORIZON = 30
STEPS = 200
STEP_SAMPLE = 10
TRIM_NM = 3.5                # engine torque at the trim [N m]
TORQUE_RANGE_NM = (0.0, 40.0)
MOVE_MAX_NM = 4.0            # per step [N m]
MOVE_WEIGHT = 1e-4
OUTPUT = "vehicle_accel_radps2"
INPUT = "engine_torque_Nm"
BACKENDS = (("daqp", "condensed", None), ("osqp", "condensed", None), ("osqp", "sparse", None),
            ("casadi", "condensed", "qpoases"), ("casadi", "condensed", "osqp"))
OSQP_OPTIONS = OSQPOptions(eps_abs=1e-8, eps_rel=1e-8, max_iter=20000, rho=0.1, scaling=10,
                           polishing=True)  # the full 16-state model needs Ruiz scaling


def plant_system() -> tuple[control.StateSpace, float]:
    """The discrete plant: states of Eq. 31.54 (all measured), input ``engine_torque_Nm``,
    outputs the states and ``vehicle_accel_radps2``; and ``J_tot`` [kg m^2]."""
    plant = load_plant("genta_ex31_1")
    sys_c = plant.state_space()
    i = sys_c.state_labels.index(f"{plant.vehicle_node}_speed_radps")
    A, B = sys_c.A, sys_c.B[:, [sys_c.input_labels.index(INPUT)]]
    n = A.shape[0]
    C = np.vstack([np.eye(n), A[i]])
    D = np.vstack([np.zeros((n, 1)), B[i]])
    cont = control.ss(A, B, C, D, inputs=[INPUT], outputs=[*sys_c.state_labels, OUTPUT],
                      states=sys_c.state_labels, name="genta_ex31_1")
    return control.c2d(cont, TS, method="zoh"), plant.total_inertia


def textbook_mpc(system: control.StateSpace, constrained: bool = True) -> LinearMPC:
    """The problem of the module docstring (without its limits if not ``constrained``)."""
    lo, hi = (t - TRIM_NM for t in TORQUE_RANGE_NM)
    limits = [InputLimit(INPUT, lo, hi), InputMoveLimit(INPUT, MOVE_MAX_NM / TS)]
    return LinearMPC(system, inputs=[INPUT],
                     terms=[TrackOutput(OUTPUT, 1.0), PenaliseMove(INPUT, MOVE_WEIGHT)],
                     constraints=limits if constrained else [], horizon=HORIZON,
                     terminal="none")


def reference(total_inertia: float) -> np.ndarray:
    """``r_k`` [rad/s^2], ``k = 0..STEPS-1``."""
    r = np.zeros(STEPS)
    r[STEP_SAMPLE:] = (TORQUE_RANGE_NM[1] - TRIM_NM) / total_inertia
    return r


def closed_loop(mpc: LinearMPC, r: np.ndarray, backend: str, formulation: str = "condensed",
                plugin: str | None = None) -> dict[str, np.ndarray]:
    """``STEPS`` steps on the exact discrete plant from the trim, the state measured.

    Returns ``u`` [N m] (applied at each step), ``y`` [rad/s^2] (at each sample, the torque of
    the step before held) and ``x`` (states at each sample)."""
    qp_backend = make_backend(mpc, backend, formulation, plugin or "qpoases",
                              osqp_options=OSQP_OPTIONS if backend == "osqp" else None)
    M = mpc.matrices
    iy = mpc.output_row(OUTPUT)
    x, u_prev = np.zeros(mpc.n_states), np.zeros(mpc.n_inputs)
    us, ys, xs = [], [], []
    for k in range(len(r)):
        ys.append(float(M["C"][iy] @ x + M["D_u"][iy] @ u_prev))
        xs.append(x.copy())
        sol = qp_backend.solve(mpc.parameter(x, u_prev, references=[r[k]]))
        if not sol.ok:
            raise RuntimeError(f"{backend}: step {k}: {sol.status}")
        u = mpc.plan(sol.moves)[0]
        us.append(float(u[0]))
        x = M["A"] @ x + M["B"] @ u
        u_prev = u
    return {"u": np.array(us), "y": np.array(ys), "x": np.array(xs)}


def backend_label(backend: str, formulation: str, plugin: str | None) -> str:
    return f"{backend}_{plugin}" if plugin else (
        f"{backend}_{formulation}" if backend == "osqp" else backend)


def run_all() -> tuple[np.ndarray, dict[str, dict[str, np.ndarray]]]:
    """The reference and every backend's closed loop, by :func:`backend_label`."""
    system, j_tot = plant_system()
    mpc = textbook_mpc(system)
    r = reference(j_tot)
    return r, {backend_label(*b): closed_loop(mpc, r, *b) for b in BACKENDS}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="CSV file to write (one row per step)")
    args = parser.parse_args(argv)
    r, runs = run_all()
    rows = []
    for k in range(STEPS):
        row = {"step": k, "time_s": round(k * TS, 10), "reference_radps2": r[k]}
        for label, run in runs.items():
            row[f"u_{label}_Nm"] = run["u"][k]
            row[f"y_{label}_radps2"] = run["y"][k]
        rows.append(row)
    atomic_write_text(args.out, rows_to_csv(rows))
    ref = runs["daqp"]["u"]
    for label, run in runs.items():
        print(f"{label:16s} max |u - u_daqp| = {np.abs(run['u'] - ref).max():.2e} N m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
