"""Closed-loop tip-in / tip-out simulation: pedal -> strategy -> actuator -> plant -> scores.

The by-wire strategy is a discrete-time block run at the ECU rate (default 10 ms). Between its
samples the plant advances on a finer output grid (default 1 ms); for the linear plant each output
step is the exact zero-order-hold solution (:mod:`throttlectl.sim.stepping`). The loop:

1. at each ECU sample ``t_k`` the driver's pedal (the manoeuvre, whose phases may end on an engine
   speed event) gives the torque demand between ``M_f`` and ``M_max``;
2. the sensors give the strategy the engine and wheel speeds (noise, quantisation, delay);
3. the strategy returns the torque request, held until the next sample: a number (the air path
   only) or a :class:`~throttlectl.plant.torque_path.TorqueRequest` (air path and fast path);
4. the engine's torque path (the plant's own, :attr:`Plant.torque_path
   <throttlectl.plant.driveline.Plant.torque_path>`, unless the settings override it; delay, lag
   and fast path evaluated exactly on the output grid, :mod:`throttlectl.sim.torque_actuator`)
   and the engine torque limits give the torque the plant receives;
5. the plant advances one ECU period.

The run returns a passive record (:class:`~throttlectl.evaluation.result.SimulationResult`);
seat accelerations and scores are the separate scoring step
(:func:`throttlectl.evaluation.scores.score`, which :func:`throttlectl.studies.pipeline.run_case`
applies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from throttlectl.plant.engine import TorqueLimits
from throttlectl.plant.torque_path import TorquePath, TorquePathSpec, torque_path_at
from throttlectl.errors import SimulationError
from throttlectl.sim.manoeuvres import Manoeuvre, PedalProgram, get_manoeuvre
from throttlectl.plant.driveline import Plant
from throttlectl.sim.sensors import Sensors, SensorSettings
from throttlectl.sim.stepping import LinearSimPlant, SimulationPlant
from throttlectl.sim.torque_actuator import TorqueActuator, as_request

DEFAULT_ECU_STEP_S = 0.01
DEFAULT_OUTPUT_STEP_S = 0.001
_BLAS = None


def single_threaded_blas():
    """Context in which BLAS runs on one thread.

    The loop multiplies tiny matrices (14 x 25); a multi-threaded BLAS only adds thread
    hand-offs, and on a busy 2-core machine it made the output products 40 times slower
    (13 ms instead of 0.3 ms per run). The controller is built once: discovering the
    libraries costs 0.5 ms, entering the limit about 10 us.
    """
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


class PassThrough:
    """The ``none`` strategy: the ECU passes the sampled demand through."""

    name = "none"

    def __init__(self, sample_time_s: float = DEFAULT_ECU_STEP_S):
        self.sample_time_s = sample_time_s

    def reset(self, demand_Nm, measurement):
        pass

    def step(self, demand_Nm, measurement):
        return demand_Nm


@dataclass(frozen=True)
class SimulationSettings:
    """Options of a run.

    Attributes
    ----------
    output_step_s : float
        Output grid [s], > 0; the ECU period must be a whole multiple of it. Default 1 ms.
    torque_path : TorquePath, TorquePathSpec or None
        None (default): the plant's own torque path (``plant.torque_path``, from its file's
        ``[engine.torque_path]``) at the run's initial engine speed. A :class:`TorquePath`: a
        deliberate simulation override, as it is; a :class:`TorquePathSpec` (e.g. another plant
        file's): an override evaluated at the run's initial engine speed, for studies over several
        operating points. The result's metadata records what was simulated as
        ``simulated_torque_path`` beside the strategy's ``design_torque_path``.
    sensors : SensorSettings
    road_load : {"speed", "constant", "none"}
        For the linear plant: drag from the vehicle speed (default), held at its initial value,
        or none.
    seat : SeatModel or None
        Body/seat transfer functions the scoring step uses; None:
        :meth:`~throttlectl.evaluation.seat.SeatModel.default`.
    engine_speed_rpm : float or None
        Initial engine speed; None: the plant's operating point.
    score : bool
        Whether :func:`~throttlectl.studies.pipeline.run_case` scores the run (default). Off, a
        case has the plant's signals only. :func:`simulate` itself never scores.
    """

    output_step_s: float = DEFAULT_OUTPUT_STEP_S
    torque_path: TorquePath | TorquePathSpec | None = None
    sensors: SensorSettings = SensorSettings()
    road_load: str = "speed"
    seat: object | None = None
    engine_speed_rpm: float | None = None
    score: bool = True


def as_simulation_plant(plant, road_load: str = "speed") -> SimulationPlant:
    """Wrap a :class:`~throttlectl.plant.driveline.Plant` for the simulator; pass others through."""
    if isinstance(plant, Plant):
        return LinearSimPlant(plant, road_load=road_load)
    return plant


def torque_limits(plant) -> TorqueLimits:
    """The engine's torque range from the plant file's ``[engine]`` block."""
    spec = getattr(plant, "spec", None)
    engine = getattr(spec, "engine", None)
    if engine is None or engine.max_torque is None or engine.braking_torque is None:
        path = getattr(spec, "path", getattr(plant, "name", "plant"))
        raise SimulationError(f"{path}: engine: a simulation needs max_torque_Nm and "
                              "braking_torque_Nm in the [engine] block")
    return TorqueLimits(braking=engine.braking_torque, maximum=engine.max_torque)


def simulated_torque_path(plant, settings: SimulationSettings, engine_speed_radps: float
                          ) -> TorquePath:
    """The torque path a run simulates: the settings' override (a TorquePathSpec evaluated at
    the initial engine speed), else the plant's own.

    The plant's own is evaluated at the run's initial engine speed: at the plant's operating
    point :attr:`Plant.torque_path <throttlectl.plant.driveline.Plant.torque_path>` itself; from
    another speed (``SimulationSettings.engine_speed_rpm``) the plant file's torque path at that
    speed, whose delay and lag differ from a design's at the operating point (recorded as a
    mismatch).
    """
    override = settings.torque_path
    if isinstance(override, TorquePathSpec):
        return override.at(engine_speed_radps * 30 / math.pi)
    if override is not None:
        if not isinstance(override, TorquePath):
            raise SimulationError("SimulationSettings.torque_path must be a TorquePath, a "
                                  f"TorquePathSpec or None, found {type(override).__name__}")
        return override
    engine = getattr(getattr(plant, "spec", None), "engine", None)
    if engine is None:
        return TorquePath.ideal(f"{getattr(plant, 'name', 'plant')} (no torque path)")
    operating = getattr(plant, "engine_speed_radps", None)
    if operating is not None and math.isclose(operating, engine_speed_radps, rel_tol=1e-12):
        return plant.torque_path
    spec = engine.torque_path
    return torque_path_at(spec, engine_speed_radps,
                          f"{plant.name} at {engine_speed_radps * 30 / math.pi:.0f} rpm")


def simulate(plant, strategy=None, manoeuvre: str | Manoeuvre = "ex31_1",
             settings: SimulationSettings | None = None):
    """Run a manoeuvre through a strategy on a plant.

    Parameters
    ----------
    plant : Plant or SimulationPlant
        The linear plant (wrapped in :class:`~throttlectl.sim.stepping.LinearSimPlant`) or any object
        with the simulation interface (the nonlinear plant).
    strategy : Strategy or None
        By-wire strategy (``reset``/``step``/``sample_time_s``); None: :class:`PassThrough`.
    manoeuvre : str or Manoeuvre
        See :mod:`throttlectl.sim.manoeuvres`.
    settings : SimulationSettings

    Returns
    -------
    SimulationResult
        The passive record of the run (signals, events, the strategy's diagnostics, metadata);
        score it with :func:`throttlectl.evaluation.scores.score`.
    """
    with single_threaded_blas():
        return _simulate(plant, strategy, manoeuvre, settings)


def run_grid(settings: SimulationSettings, strategy, manoeuvre: Manoeuvre
             ) -> tuple[float, float, int, int]:
    """The time grid of a run: output step ``dt`` [s], ECU period ``ts`` [s], output steps per
    ECU period and ECU periods, checked (``ts`` a whole multiple of ``dt``, a duration > 0)."""
    dt = settings.output_step_s
    ts = getattr(strategy, "sample_time_s", DEFAULT_ECU_STEP_S)
    name = getattr(strategy, "name", type(strategy).__name__)
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise SimulationError(f"output step must be > 0, found {dt!r}")
    if not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
        raise SimulationError(f"strategy {name!r}: sample time must be > 0, found {ts!r}")
    ratio = ts / dt
    substeps = int(round(ratio))
    if substeps < 1 or abs(ratio - substeps) > 1e-9 * ratio:
        raise SimulationError(f"strategy {name!r}: ECU sample time {ts:g} s is not a "
                              f"whole multiple of the output step {dt:g} s")
    n_ecu = int(math.ceil(manoeuvre.duration_s / ts - 1e-9))
    if n_ecu < 1:
        raise SimulationError(f"manoeuvre {manoeuvre.name!r}: duration must be > 0")
    return dt, ts, substeps, n_ecu


def initial_engine_speed(plant, settings: SimulationSettings) -> float:
    """The run's initial engine speed [rad/s]: the settings', else the plant's operating point."""
    rpm0 = settings.engine_speed_rpm
    if rpm0 is None:
        omega0 = getattr(plant, "engine_speed_radps", None)
        if omega0 is None:
            raise SimulationError("the plant has no operating engine speed; give engine_speed_rpm")
        return omega0
    return rpm0 * math.pi / 30


def _simulate(plant, strategy, manoeuvre, settings):
    from throttlectl.evaluation.result import SimulationResult

    settings = settings or SimulationSettings()
    manoeuvre = get_manoeuvre(manoeuvre)
    strategy = strategy if strategy is not None else PassThrough()
    sim_plant = as_simulation_plant(plant, settings.road_load)
    linear = getattr(sim_plant, "plant", plant)
    limits = torque_limits(linear)

    dt, ts, substeps, n_ecu = run_grid(settings, strategy, manoeuvre)
    omega0 = initial_engine_speed(linear, settings)
    sim_plant.prepare(dt, substeps)
    x0, torque0 = sim_plant.steady_state(omega0)
    cruise = limits.pedal_for(torque0)
    program = PedalProgram(manoeuvre, cruise, limits)
    torque_path = simulated_torque_path(linear, settings, omega0)
    actuator = TorqueActuator(torque_path, limits, dt, substeps, n_ecu, torque0,
                              getattr(strategy, "name", type(strategy).__name__))
    sensors = Sensors(settings.sensors)
    strategy.reset(torque0, sensors(sim_plant.measure(x0)))
    sensors = Sensors(settings.sensors)  # the run's noise sequence starts at its first sample

    n_out = n_ecu * substeps + 1
    states = np.empty((n_out, len(x0)))
    states[0] = x0
    torque = np.empty(n_out)
    air = np.empty(n_out)
    fast = np.empty(n_out)
    torque[0], air[0], fast[0] = actuator.initial
    demand = np.empty(n_ecu)
    command = np.empty(n_ecu)
    fast_command = np.full(n_ecu, np.nan)
    pedal = np.empty(n_ecu)
    name = getattr(strategy, "name", type(strategy).__name__)
    x = x0
    for k in range(n_ecu):
        t = k * ts
        true = sim_plant.measure(x)
        p = program.pedal(t, true["engine_speed_radps"])
        d = limits.demand(p)
        request = as_request(strategy.step(d, sensors(true)), name, t)
        pedal[k], demand[k], command[k] = p, d, request.air_Nm
        if request.total_Nm is not None:
            fast_command[k] = request.total_Nm
        lo, hi = k * substeps + 1, (k + 1) * substeps + 1
        torque[lo:hi], air[lo:hi], fast[lo:hi] = actuator.block(k, request, t)
        block = sim_plant.advance(x, torque[lo:hi])
        states[lo:hi] = block
        x = block[-1]

    return SimulationResult.from_run(
        sim_plant=sim_plant, plant=linear, strategy=strategy, manoeuvre=manoeuvre,
        settings=settings, torque_path=torque_path, states=states, torque=torque,
        air_torque=air, fast_torque=fast, demand=demand, command=command,
        fast_command=fast_command, ignored_fast_requests=actuator.ignored_fast_requests,
        pedal=pedal, events=program.events,
        output_step_s=dt, ecu_step_s=ts, substeps=substeps)
