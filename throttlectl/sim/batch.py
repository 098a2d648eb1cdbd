"""Batch simulation: many feedforward strategies on one linear plant, stepped together.

:func:`simulate_batch` runs the loop of :func:`throttlectl.sim.loop.simulate` for ``m`` cases that
share a linear plant, a manoeuvre and the settings, and whose strategies are feedforward
(:func:`batchable`: the pass-through, LTI filters and input shapers, which never read the
sensors). Each ECU period the ``m`` plant states advance in one matrix product,

    [x_1 ... x_S]_i = [Phi^1..Phi^S | Gamma_engine | gamma_drag] [x_0; M_1..M_S; M_r]_i,

``X' = U W^T`` with ``U`` the ``m x (n + S + 1)`` stacked inputs (state, the ``S`` output-step
engine torques, the held road load) and ``W`` the one-case stepping map of
:class:`~throttlectl.sim.stepping.LinearSimPlant` (exact ZOH, Eq. 31.54), instead of ``m``
matrix-vector products; the road loads ``M_r = (A_r + B_r w^2 + C_r w^4) sign(w)`` of the ``m``
vehicle speeds in one vector expression. The pedal program, the strategy and the torque path
(:class:`~throttlectl.sim.torque_actuator.TorqueActuator`) of each case run as in the one-case
loop: the pedal may wait for an engine-speed event of its own case, and the actuator's clips
are per case.

The results are the one-case loop's to rounding (a matrix product instead of a matrix-vector
product sums in another order: states agree to ~1e-12 relative), each a
:class:`~throttlectl.evaluation.result.SimulationResult` built by the same ``from_run``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from throttlectl.errors import SimulationError
from throttlectl.plant.driveline import Plant
from throttlectl.sim.loop import (PassThrough, SimulationSettings, initial_engine_speed,
                                  run_grid, simulated_torque_path, single_threaded_blas,
                                  torque_limits)
from throttlectl.sim.manoeuvres import Manoeuvre, PedalProgram, get_manoeuvre
from throttlectl.sim.sensors import Sensors
from throttlectl.sim.stepping import LinearSimPlant, diverged
from throttlectl.sim.torque_actuator import TorqueActuator, as_request
from throttlectl.strategies.filters.linear import LinearFilter


def batchable(plant, strategy) -> bool:
    """Whether a case can join a batch: the linear plant and a feedforward strategy (None, the
    pass-through, or an LTI filter / input shaper, :class:`LinearFilter`), which returns a torque
    from the demand alone."""
    return isinstance(plant, Plant) and (strategy is None or type(strategy) is PassThrough
                                         or isinstance(strategy, LinearFilter))


def simulate_batch(plant: Plant, strategies: Sequence, manoeuvre: str | Manoeuvre = "ex31_1",
                   settings: SimulationSettings | None = None) -> list:
    """Run one manoeuvre through several feedforward strategies on one linear plant, together.

    Parameters
    ----------
    plant : Plant
        The linear plant (Eq. 31.54), stepped exactly (ZOH) on the output grid.
    strategies : sequence
        Strategies for which :func:`batchable` holds (None: the pass-through), all at one ECU
        sample time; each is reset and run once.
    manoeuvre : str or Manoeuvre
    settings : SimulationSettings, optional
        Shared by every case.

    Returns
    -------
    list of SimulationResult
        One per strategy, in order, as :func:`throttlectl.sim.loop.simulate` would return it
        (module docstring: equal to rounding).
    """
    if not strategies:
        return []
    strategies = [s if s is not None else PassThrough() for s in strategies]
    for s in strategies:
        if not batchable(plant, s):
            raise SimulationError(f"simulate_batch: strategy {getattr(s, 'name', s)!r} on "
                                  f"{type(plant).__name__} cannot be batched (a linear Plant and a "
                                  "feedforward strategy: pass-through, filter or shaper)")
    with single_threaded_blas():
        return _simulate_batch(plant, strategies, manoeuvre, settings)


def _simulate_batch(plant, strategies, manoeuvre, settings):
    from throttlectl.evaluation.result import SimulationResult

    settings = settings or SimulationSettings()
    manoeuvre = get_manoeuvre(manoeuvre)
    limits = torque_limits(plant)
    grids = {run_grid(settings, s, manoeuvre) for s in strategies}
    if len(grids) > 1:
        raise SimulationError("simulate_batch: the strategies have different ECU sample times "
                              f"({', '.join(sorted({f'{g[1]:g} s' for g in grids}))})")
    dt, ts, substeps, n_ecu = grids.pop()
    omega0 = initial_engine_speed(plant, settings)
    torque_path = simulated_torque_path(plant, settings, omega0)
    m = len(strategies)

    plants, programs, actuators = [], [], []
    for s in strategies:           # per case, as the one-case loop sets it up
        sim_plant = LinearSimPlant(plant, road_load=settings.road_load)
        sim_plant.prepare(dt, substeps)
        x0, torque0 = sim_plant.steady_state(omega0)
        programs.append(PedalProgram(manoeuvre, limits.pedal_for(torque0), limits))
        actuators.append(TorqueActuator(torque_path, limits, dt, substeps, n_ecu, torque0,
                                        getattr(s, "name", type(s).__name__)))
        s.reset(torque0, Sensors(settings.sensors)(sim_plant.measure(x0)))
        plants.append(sim_plant)
    ref = plants[0]
    n = ref.n_states
    W_T = np.ascontiguousarray(ref._stepping.combined.T)   # (n + S + 1, S n)
    engine = ref.engine_speed_index
    drag = stacked_road_load([ref], ref.road_load)

    n_out = n_ecu * substeps + 1
    states = np.empty((m, n_out, n))
    states[:, 0] = x0
    torque, air, fast = (np.empty((m, n_out)) for _ in range(3))
    for i, act in enumerate(actuators):
        torque[i, 0], air[i, 0], fast[i, 0] = act.initial
    demand, command, pedal = (np.empty((m, n_ecu)) for _ in range(3))
    fast_command = np.full((m, n_ecu), np.nan)
    names = [getattr(s, "name", type(s).__name__) for s in strategies]
    U = np.empty((m, n + substeps + 1))
    X = states[:, 0].copy()
    for k in range(n_ecu):
        t = k * ts
        lo, hi = k * substeps + 1, (k + 1) * substeps + 1
        for i, s in enumerate(strategies):
            p = programs[i].pedal(t, float(X[i, engine]))
            d = limits.demand(p)
            request = as_request(s.step(d, None), names[i], t)
            pedal[i, k], demand[i, k], command[i, k] = p, d, request.air_Nm
            if request.total_Nm is not None:
                fast_command[i, k] = request.total_Nm
            torque[i, lo:hi], air[i, lo:hi], fast[i, lo:hi] = actuators[i].block(k, request, t)
        U[:, :n] = X
        U[:, n:-1] = torque[:, lo:hi]
        U[:, -1] = drag(X)
        block = (U @ W_T).reshape(m, substeps, n)
        if not np.isfinite(block[:, -1]).all():
            bad = int(np.flatnonzero(~np.isfinite(block[:, -1]).all(axis=1))[0])
            raise diverged(plants[bad], X[bad])
        states[:, lo:hi] = block
        X = block[:, -1]

    return [SimulationResult.from_run(
        sim_plant=plants[i], plant=plant, strategy=s, manoeuvre=manoeuvre, settings=settings,
        torque_path=torque_path, states=states[i], torque=torque[i], air_torque=air[i],
        fast_torque=fast[i], demand=demand[i], command=command[i],
        fast_command=fast_command[i], ignored_fast_requests=actuators[i].ignored_fast_requests,
        pedal=pedal[i], events=programs[i].events, output_step_s=dt, ecu_step_s=ts,
        substeps=substeps) for i, s in enumerate(strategies)]


def stacked_road_load(sims: Sequence[LinearSimPlant], road_load: str):
    """``X -> M_r`` for stacked states ``X`` (one row per case), the arithmetic of
    :meth:`~throttlectl.sim.stepping.LinearSimPlant.drag_torque` element by element: one plant
    per case (each its own coefficients), or one plant shared by every case (broadcast)."""
    vehicle = sims[0]._vehicle_index
    if road_load == "none" or vehicle is None:
        return lambda X: 0.0
    if road_load == "constant":
        value = np.array([s._constant_drag for s in sims])
        return lambda X: value
    a, b, c = (np.array(v) for v in zip(*(s._drag_coefficients for s in sims)))

    def drag(X):
        w = X[:, vehicle]
        w2 = w * w
        return (a + b * w2 + c * w2 * w2) * np.where(w >= 0, 1.0, -1.0)

    return drag
