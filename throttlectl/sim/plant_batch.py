"""Batch simulation of varied plants: one feedforward manoeuvre on many linear plants, together.

:func:`simulate_varied` runs the loop of :func:`throttlectl.sim.loop.simulate` for ``m`` cases
that each have their OWN linear plant (the samples of a robustness study: stiffness, mass, gear,
torque path varied) but the same structure (the same state names), manoeuvre and settings, and
whose strategies are feedforward (:func:`varied_batchable`). Unlike
:func:`throttlectl.sim.batch.simulate_batch` (one plant, one stepping map), every case keeps its
own stepping map ``W_i = [Phi^1..Phi^S | Gamma_engine | gamma_drag]_i`` (exact ZOH, Eq. 31.54)
and each ECU period the ``m`` states advance in one batched product
``X'_i = W_i [x_i; M_1..M_S; M_r]_i`` (``numpy.matmul`` over the stack). The rest of the loop is
vectorised over the cases too, with the one-case arithmetic element by element:

* the pedal: a manoeuvre whose phases end on time only (no engine-speed event, no replayed log)
  has one phase schedule for every case; only the cruise level ``limits.pedal_for(M_0)`` (the
  case's steady torque) differs, so :class:`~throttlectl.sim.manoeuvres.PedalProgram` runs once
  with an array of cruise levels;
* the demand ``M_f + clip(p, 0, 1) (M_max - M_f)`` and the clip of the command to
  ``[M_f, M_max]``, with each case's torque limits;
* the strategy: the direct-form-II-transposed sections and sparse FIR of
  :class:`~throttlectl.strategies.filters.linear.LinearFilter` on a vector of states, one per
  case (cases that share a design share its coefficients), the same operations in the same
  order, so the commands equal the one-case filter's bit for bit;
* the torque path: the delay ``(m + f) dt`` and exact first-order lag of
  :class:`~throttlectl.sim.torque_actuator.TorqueActuator` with each case's own delay and time
  constant: each case's one-period map ``[means; y_next] = M_i [y; window]`` padded with zero
  columns to a common window of ECU commands, one batched product per period. A spark or
  e-machine fast path is neutral for these air-only strategies (its contribution is the spark's
  neutral retard, ``means(q) - means(q + reserve)``), which requires a fast path that is settled
  from the start (an infinite rate, or an e-machine); otherwise the case is not batchable.

Results equal the one-case loop to rounding: a batched product sums in another order than the
one-case matrix-vector product (states ~1e-12 relative; tested to 1e-10 against
:func:`throttlectl.studies.pipeline.run_case`). Each result is a
:class:`~throttlectl.evaluation.result.SimulationResult` built by the same ``from_run``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from throttlectl.errors import SimulationError
from throttlectl.plant.driveline import Plant
from throttlectl.sim.batch import stacked_road_load
from throttlectl.sim.loop import (PassThrough, SimulationSettings, initial_engine_speed,
                                  run_grid, simulated_torque_path, single_threaded_blas,
                                  torque_limits)
from throttlectl.sim.manoeuvres import PedalProgram, get_manoeuvre
from throttlectl.sim.stepping import LinearSimPlant, diverged
from throttlectl.sim.torque_actuator import TorqueActuator, _DelayedLag
from throttlectl.strategies.filters.linear import LinearFilter


def varied_batchable(plant, strategy, manoeuvre, settings: SimulationSettings | None = None
                     ) -> bool:
    """Whether a case can join a batch of :func:`simulate_varied`: a linear :class:`Plant`, a
    feedforward strategy (None, the pass-through or a :class:`LinearFilter` with its own
    ``reset``/``step``: the low-passes, notches and input shapers), a manoeuvre whose
    phases end on time only, and a torque path whose fast path (if any) stays neutral."""
    if not isinstance(plant, Plant):
        return False
    # The batch re-implements LinearFilter's reset/step: a subclass that overrides them is not
    # batched.
    linear_filter = (isinstance(strategy, LinearFilter)
                     and type(strategy).step is LinearFilter.step
                     and type(strategy).reset is LinearFilter.reset)
    if not (strategy is None or type(strategy) is PassThrough or linear_filter):
        return False
    m = get_manoeuvre(manoeuvre)
    if m.replay is not None or any(ph.until_engine_rpm is not None for ph in m.phases):
        return False
    settings = settings or SimulationSettings()
    try:
        path = simulated_torque_path(plant, settings, initial_engine_speed(plant, settings))
    except SimulationError:
        return False
    fast = path.fast
    return fast is None or math.isinf(fast.rate_Nm_per_s) or fast.kind == "emachine"


def simulate_varied(plants: Sequence[Plant], strategies: Sequence, manoeuvre="ex31_1",
                    settings: SimulationSettings | None = None) -> list:
    """Run one manoeuvre on several linear plants, each with its feedforward strategy, together.

    Parameters
    ----------
    plants : sequence of Plant
        One per case; all with the same state names (one plant file varied).
    strategies : sequence
        One per case (None: the pass-through), for which :func:`varied_batchable` holds, all at
        one ECU sample time. Cases may share a strategy object: the batch keeps its own filter
        states per case and never steps the object itself (it is only reset, as the one-case
        loop resets it, and named in the results).
    manoeuvre : str or Manoeuvre
    settings : SimulationSettings, optional
        Shared by every case.

    Returns
    -------
    list of SimulationResult
        One per case, in order, as :func:`throttlectl.sim.loop.simulate` would return it (module
        docstring: equal to rounding).
    """
    if len(plants) != len(strategies):
        raise SimulationError(f"simulate_varied: {len(plants)} plants for {len(strategies)} "
                              "strategies")
    if not plants:
        return []
    strategies = [s if s is not None else PassThrough() for s in strategies]
    for p, s in zip(plants, strategies):
        if not varied_batchable(p, s, manoeuvre, settings):
            raise SimulationError(f"simulate_varied: strategy {getattr(s, 'name', s)!r} on "
                                  f"{getattr(p, 'name', type(p).__name__)} cannot be batched (a "
                                  "linear Plant, a feedforward strategy, a manoeuvre timed "
                                  "without engine-speed events and a neutral fast path)")
    with single_threaded_blas():
        return _simulate_varied(list(plants), strategies, manoeuvre, settings)


class _FilterBank:
    """One :class:`LinearFilter`'s ``reset``/``step`` on a vector of cases (same operations)."""

    def __init__(self, f: LinearFilter, demand0: np.ndarray):
        self.coef = f._coef
        self.taps = f._taps
        self.fir = f._fir_active
        m = len(demand0)
        x = np.array(demand0, dtype=float)
        self.buf = np.tile(x, (len(f._buf), 1))
        self.pos = 0
        x = x * math.fsum(f.fir_gains)
        self.z = np.empty((2 * len(self.coef), m))
        for i, (b0, b1, b2, a1, a2) in enumerate(self.coef):
            y = x * (b0 + b1 + b2) / (1.0 + a1 + a2)
            self.z[2 * i + 1] = b2 * x - a2 * y
            self.z[2 * i] = b1 * x - a1 * y + self.z[2 * i + 1]
            x = y

    def step(self, x: np.ndarray) -> np.ndarray:
        if self.fir:
            buf = self.buf
            pos = self.pos + 1
            if pos == len(buf):
                pos = 0
            self.pos = pos
            buf[pos] = x
            x = 0.0
            for d, g in self.taps:
                x = x + g * buf[pos - d]
        z = self.z
        i = 0
        for b0, b1, b2, a1, a2 in self.coef:
            y = b0 * x + z[i]
            z[i] = b1 * x - a1 * y + z[i + 1]
            z[i + 1] = b2 * x - a2 * y
            x = y
            i += 2
        return x


class _LagBank:
    """The air paths of ``m`` cases (:class:`~throttlectl.sim.torque_actuator._DelayedLag`
    with two channels: the command with the reserve and without it), in one batched product
    per ECU period over a common window of ECU commands."""

    def __init__(self, lags: Sequence[_DelayedLag], n_ecu: int, initial: np.ndarray):
        self.lo = min(g.lo for g in lags)
        hi = max(g.lo + g.width for g in lags)
        width = hi - self.lo
        self.pad = max(0, -self.lo)
        S = lags[0].M.shape[0] - 1
        M = np.zeros((len(lags), S + 1, 1 + width))
        for i, g in enumerate(lags):
            M[i, :, 0] = g.M[:, 0]
            c = g.lo - self.lo
            M[i, :, 1 + c:1 + c + g.width] = g.M[:, 1:]
        self.M = M
        self.width = width
        self.buf = np.empty((len(lags), n_ecu + self.pad + 1, 2))
        self.buf[:] = initial[:, None, :]
        self.z = np.empty((len(lags), 1 + width, 2))
        self.z[:, 0] = initial

    def block(self, k: int, values: np.ndarray) -> np.ndarray:
        """Step means ``(m, S, 2)`` of period ``k`` with ``values`` ``(m, 2)`` pushed at ``k``."""
        self.buf[:, self.pad + k] = values
        start = self.pad + k + self.lo
        self.z[:, 1:] = self.buf[:, start:start + self.width]
        out = np.matmul(self.M, self.z)
        self.z[:, 0] = out[:, -1]
        return out[:, :-1]


def _simulate_varied(plants, strategies, manoeuvre, settings):
    from throttlectl.evaluation.result import SimulationResult

    settings = settings or SimulationSettings()
    manoeuvre = get_manoeuvre(manoeuvre)
    grids = {run_grid(settings, s, manoeuvre) for s in strategies}
    if len(grids) > 1:
        raise SimulationError("simulate_varied: the strategies have different ECU sample times")
    dt, ts, substeps, n_ecu = grids.pop()
    m = len(plants)

    sims, paths, acts = [], [], []
    x0s, torque0 = [], np.empty(m)
    br, mx, cruise = np.empty(m), np.empty(m), np.empty(m)
    for i, (plant, s) in enumerate(zip(plants, strategies)):   # per case, as the one-case loop
        limits = torque_limits(plant)
        omega0 = initial_engine_speed(plant, settings)
        sim = LinearSimPlant(plant, road_load=settings.road_load)
        sim.prepare(dt, substeps)
        x0, torque0[i] = sim.steady_state(omega0)
        cruise[i] = limits.pedal_for(torque0[i])
        br[i], mx[i] = limits.braking, limits.maximum
        path = simulated_torque_path(plant, settings, omega0)
        name = getattr(s, "name", type(s).__name__)
        acts.append(TorqueActuator(path, limits, dt, substeps, n_ecu, torque0[i], name))
        s.reset(torque0[i], None)   # feedforward: the measurement is not read
        sims.append(sim)
        paths.append(path)
        x0s.append(x0)
    ref = sims[0]
    if any(s.state_names != ref.state_names for s in sims):
        raise SimulationError("simulate_varied: the plants have different states (one plant "
                              "file's variations only)")
    n = ref.n_states
    W_T = np.stack([s._stepping.combined.T for s in sims])        # (m, n + S + 1, S n)
    drag = stacked_road_load(sims, settings.road_load)

    reserve = np.array([a.reserve for a in acts])
    ideal = np.array([a.ideal for a in acts])
    has_fast = np.array([a.fast is not None for a in acts])
    initial = np.array([a.initial for a in acts])                 # total, air, fast at t = 0
    lag = _LagBank([a.air for a in acts], n_ecu, np.column_stack([initial[:, 1], initial[:, 0]]))

    program = PedalProgram(manoeuvre, cruise, None)
    banks = _filter_banks(strategies, torque0)

    n_out = n_ecu * substeps + 1
    states = np.empty((m, n_out, n))
    states[:, 0] = np.array(x0s)
    torque, air, fast = (np.empty((m, n_out)) for _ in range(3))
    torque[:, 0], air[:, 0], fast[:, 0] = initial.T
    demand, command, pedal = (np.empty((m, n_ecu)) for _ in range(3))
    U = np.empty((m, 1, n + substeps + 1))
    X = states[:, 0].copy()
    for k in range(n_ecu):
        t = k * ts
        lo, hi = k * substeps + 1, (k + 1) * substeps + 1
        p = np.broadcast_to(program.pedal(t, 0.0), (m,))   # time-only phases: rpm unused
        d = br + np.minimum(1.0, np.maximum(0.0, p)) * (mx - br)
        c = np.empty(m)
        for idx, bank in banks:
            c[idx] = bank.step(d[idx]) if bank is not None else d[idx]
        if not np.isfinite(c).all():
            bad = int(np.flatnonzero(~np.isfinite(c))[0])
            raise SimulationError(f"strategy {acts[bad].strategy!r} returned a non-finite torque "
                                  f"({c[bad]}) at t = {t:.3f} s")
        pedal[:, k], demand[:, k], command[:, k] = p, d, c
        q = np.minimum(mx, np.maximum(br, c))
        a = np.where(reserve > 0, np.minimum(mx, np.maximum(br, c + reserve)), q)
        means = lag.block(k, np.column_stack([a, q]))
        a_mean = means[:, :, 0]
        neutral = np.where((reserve > 0)[:, None], means[:, :, 1] - a_mean, 0.0)
        neutral = np.where(has_fast[:, None], neutral, 0.0)
        torque[:, lo:hi] = np.where(ideal[:, None], q[:, None], a_mean + neutral)
        air[:, lo:hi] = np.where(ideal[:, None], q[:, None], a_mean)
        fast[:, lo:hi] = np.where(ideal[:, None], 0.0, neutral)
        U[:, 0, :n] = X
        U[:, 0, n:-1] = torque[:, lo:hi]
        U[:, 0, -1] = drag(X)
        block = np.matmul(U, W_T)[:, 0].reshape(m, substeps, n)
        if not np.isfinite(block[:, -1]).all():
            bad = int(np.flatnonzero(~np.isfinite(block[:, -1]).all(axis=1))[0])
            raise diverged(sims[bad], X[bad])
        states[:, lo:hi] = block
        X = block[:, -1]

    no_fast = np.full(n_ecu, np.nan)
    return [SimulationResult.from_run(
        sim_plant=sims[i], plant=plants[i], strategy=s, manoeuvre=manoeuvre, settings=settings,
        torque_path=paths[i], states=states[i], torque=torque[i], air_torque=air[i],
        fast_torque=fast[i], demand=demand[i], command=command[i], fast_command=no_fast.copy(),
        ignored_fast_requests=0, pedal=pedal[i], events=dict(program.events),
        output_step_s=dt, ecu_step_s=ts, substeps=substeps) for i, s in enumerate(strategies)]


def _filter_banks(strategies, torque0):
    """``[(case indices, _FilterBank or None for the pass-through)]``, one per distinct design
    (a shared design object: one bank of per-case states with its coefficients)."""
    groups: dict[int, list[int]] = {}
    for i, s in enumerate(strategies):
        groups.setdefault(id(s), []).append(i)
    out = []
    for members in groups.values():
        s = strategies[members[0]]
        idx = np.array(members)
        out.append((idx, _FilterBank(s, torque0[idx]) if isinstance(s, LinearFilter) else None))
    return out
