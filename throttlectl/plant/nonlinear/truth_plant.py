"""The nonlinear "truth" plant behind the simulation interface (:mod:`throttlectl.sim.stepping`).

Integration: classical fixed-step RK4 on the CasADi expression of the equations
(:mod:`.model`), ``N = ceil(output_step / max_step_s)`` steps per output step, the output steps of
an ECU period in one function (:mod:`.rk4`): one call from Python per ECU period. By default that
function and the output map are compiled C (:mod:`.compiled`: generated once per plant, cached on
disk), else CasADi's virtual machine runs them, with the same results. Why RK4 and not an
implicit or event-locating integrator:

- the equations are only mildly stiff: the fastest mode of Example 31.1 is 872 rad/s and the
  stuck clutch friction (pre-sliding spring) adds one near 1.6e3 rad/s; with the default
  ``max_step_s = 1.25e-4`` the largest ``|lambda h|`` is 0.2, far inside RK4's stability region
  (2.8) and accurate (local error ~ (lambda h)^5 / 120);
- every element law is continuous in the state (kinks only, :mod:`.elements`): the
  elasto-plastic friction has no stick/slip switch and the backlash contact damping ramps in,
  so there is no discontinuity to locate and no chattering; kinks cost RK4 at most a local
  error of the size of the step at each crossing, which the convergence tests measure;
- one call per 10 ms keeps a 10 s run at ~0.05 s compiled (~0.3 s interpreted), where a
  variable-step CVODES call per ECU period pays its restart overhead 1000 times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from throttlectl.errors import SimulationError
from throttlectl.plant.driveline import Plant, build_plant
from throttlectl.plant.spec import PlantSpec, load_plant_spec
from throttlectl.sim.stepping import diverged, speed_measurements
from throttlectl.plant.nonlinear import rk4
from throttlectl.plant.nonlinear.compiled import Library
from throttlectl.plant.nonlinear.model import Model, build_model
from throttlectl.plant.nonlinear.rk4_stability import check_rk4_step
from throttlectl.plant.nonlinear.spec import NonlinearSpec, parse_nonlinear

FEATURES = ("elements", "tire", "engine_drag", "road_load")
BACKENDS = ("compiled", "interpreted")


@dataclass(frozen=True)
class OperatingPoint:
    """A point to linearise about: a simulation state and the inputs acting there.

    Attributes
    ----------
    state : ndarray
        Simulation-coordinate state (:attr:`NonlinearSimPlant.state_names`).
    engine_torque : float
        [N m].
    drag_torque : float
        External drag torque at the vehicle node [N m] (0 when the plant applies its own road load).
    acceleration : float
        Common acceleration of the nodes at a loaded (accelerating) point [rad/s^2]; 0 at a
        steady point.
    """

    state: np.ndarray
    engine_torque: float
    drag_torque: float = 0.0
    acceleration: float = 0.0


class NonlinearSimPlant:
    """The nonlinear driveline plant with the :class:`~throttlectl.sim.stepping.SimulationPlant`
    interface.

    Parameters
    ----------
    plant : Plant
        The linear plant of the same file and operating point (exposed as ``.plant``: the
        simulator reads torque limits and element names from it).
    nonlinear : NonlinearSpec
    backend : {"compiled", "interpreted"}
        How :meth:`prepare` evaluates the ECU periods and the outputs: compiled C (cached on disk,
        :mod:`.compiled`; falls back to interpreted, with a notice, without a C compiler) or
        CasADi's virtual machine. The same arithmetic either way.

    Attributes
    ----------
    backend_used : str or None
        What the last :meth:`prepare` chose.
    library : Library or None
        The compiled library of the last :meth:`prepare` (its cache path, key, build time).
    """

    def __init__(self, plant: Plant, nonlinear: NonlinearSpec, backend: str = "compiled"):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, not {backend!r}")
        self.backend = backend
        self.backend_used: str | None = None
        self.library: Library | None = None
        self.plant = plant
        self.nonlinear = nonlinear
        self.name = plant.name
        self.file_hash = plant.spec.file_hash
        self.road_load = nonlinear.road_load
        self.model: Model = build_model(plant, nonlinear)
        self.state_names = list(self.model.state_names)
        self.output_names = list(self.model.output_names)
        self.n_states = len(self.state_names)
        self.engine_speed_index = self.state_names.index(f"{plant.engine_node}_speed_radps")
        v = plant.vehicle_node
        self._vehicle_index = self.state_names.index(f"{v}_speed_radps") if v else None
        wheels = plant.wheel_nodes or ((v,) if v else ())
        self._wheel_indices = [self.state_names.index(f"{w}_speed_radps") for w in wheels]
        self._stepping: rk4.Stepping | None = None
        self._substeps = None
        self._constant_drag = 0.0
        self._jac = None

    # ---- configuration -------------------------------------------------------------------
    @property
    def _internal_drag(self) -> float:
        """``p`` of the model: 1 if the road load is evaluated inside the integration."""
        return 1.0 if self.road_load == "speed" else 0.0

    def internal_steps(self, output_step_s: float) -> int:
        """RK4 steps per output step for ``output_step_s`` [s]."""
        return max(1, math.ceil(output_step_s / self.nonlinear.max_step_s - 1e-9))

    def prepare(self, output_step_s: float, substeps: int) -> None:
        """Build (or load compiled) the RK4 function of one ECU period (``substeps`` output
        steps) and the output map; cached per setting on the plant (and on disk, compiled)."""
        key = (output_step_s, substeps, self.backend)
        cache = self.__dict__.setdefault("_block_cache", {})
        if key not in cache:
            cache[key] = self._build_stepping(output_step_s, substeps)
        self._stepping = cache[key]
        self.backend_used = self._stepping.backend
        self.library = self._stepping.library
        self._substeps = substeps
        self._output_step_s = output_step_s

    def _build_stepping(self, output_step_s: float, substeps: int) -> rk4.Stepping:
        return rk4.build_stepping(self.model, output_step_s, self.internal_steps(output_step_s),
                                  substeps, compiled=self.backend == "compiled",
                                  what=f"the nonlinear plant {self.name}")

    def __getstate__(self):
        # The buffered calls hold raw pointers: a copy (or pickle) prepares afresh.
        state = dict(self.__dict__)
        state.pop("_block_cache", None)
        state.pop("_outputs_vm", None)
        state["_stepping"] = None
        return state

    # ---- steady and loaded points ----------------------------------------------------------
    def drag_torque(self, state: np.ndarray) -> float:
        """Road load the plant applies from outside the integration in ``state`` [N m]."""
        if self.road_load == "none" or self._vehicle_index is None:
            return 0.0
        if self.road_load == "constant":
            return self._constant_drag
        if self.road_load == "held":
            return float(self.plant.derived.drag(float(state[self._vehicle_index])))
        return 0.0

    def steady_state(self, engine_speed_radps: float) -> tuple[np.ndarray, float]:
        """Steady motion at ``engine_speed_radps``: constant speeds, driving torque = road load
        (and engine drag), springs twisted by what they carry, the tires slipping; friction
        states at zero (the friction element unloaded, which is one of its equilibria).

        Returns
        -------
        state : ndarray
        engine_torque : float
            [N m].
        """
        point = self._solve_point(engine_speed_radps, engine_torque=None)
        self._constant_drag = self._road_load_at(point.state)
        return point.state, point.engine_torque

    def accelerating_point(self, engine_torque: float, engine_speed_radps: float) -> OperatingPoint:
        """The loaded point of a tip-in: every node accelerating together under
        ``engine_torque`` at ``engine_speed_radps`` (the quasi-static twist the oscillation of
        the first mode swings about), friction states at zero."""
        return self._solve_point(engine_speed_radps, engine_torque=engine_torque)

    def _road_load_at(self, state) -> float:
        if self._vehicle_index is None or self.road_load == "none":
            return 0.0
        return float(self.plant.derived.drag(float(state[self._vehicle_index])))

    def _solve_point(self, omega: float, engine_torque: float | None) -> OperatingPoint:
        """Newton on the equations with the engine speed fixed; unknown: the linear part of the
        state and either the engine torque (steady) or the common acceleration (loaded)."""
        n = self.model.n_linear
        m = self.plant.n_massive
        p = 0.0 if self.road_load == "none" else 1.0
        if self._jac is None:
            y = ca.SX.sym("y", n + 1)
            xs = ca.vertcat(y[:n], ca.DM.zeros(self.n_states - n))
            torque_sym = ca.SX.sym("M")
            # unknown y[n]: the engine torque (steady) ...
            pp = ca.SX.sym("pp")
            f_steady = self.model.rhs(xs, ca.vertcat(y[n], 0.0), pp)[:n]
            # ... or the common acceleration (loaded), engine torque given.
            f_loaded = self.model.rhs(xs, ca.vertcat(torque_sym, 0.0), pp)[:n]
            f_loaded[:m] = f_loaded[:m] - y[n]
            self._jac = (
                ca.Function("steady", [y, pp], [f_steady, ca.jacobian(f_steady, y)]),
                ca.Function("loaded", [y, pp, torque_sym], [f_loaded, ca.jacobian(f_loaded, y)]),
            )
        e = self.engine_speed_index
        # Start from the linear plant's steady state: the nonlinear elements are in the stage
        # (and the backlash on the side) the linear torques put them.
        from throttlectl.sim.stepping import LinearSimPlant

        x_lin, torque_lin = LinearSimPlant(self.plant, road_load="none" if p == 0 else
                                           "speed").steady_state(omega)
        y = np.concatenate([self._take_up_backlash(x_lin),
                            [torque_lin if engine_torque is None else 0.0]])
        # Residuals: the massive nodes' accelerations weighted by their share of the largest
        # inertia (a torque balance, so that a very light node's acceleration, a tiny torque
        # error, does not stall convergence), the other rows as they are.
        inertia = np.diag(self.plant.M)[:m]
        weight = np.ones(n + 1)
        weight[:m] = inertia / inertia.max()
        for _ in range(60):
            if engine_torque is None:
                f, J = self._jac[0](y, p)
            else:
                f, J = self._jac[1](y, p, engine_torque)
            f = np.concatenate([np.array(f).ravel(), [y[e] - omega]])
            J = np.vstack([np.array(J), np.eye(n + 1)[e]])
            step = np.linalg.lstsq(J, -f, rcond=None)[0]
            y = y + step
            if (np.max(np.abs(step[:n])) <= 1e-14 * max(1.0, omega)
                    and np.max(weight * np.abs(f)) < 1e-9):
                break
        else:
            raise SimulationError(f"{self.name}: no steady state found at "
                                  f"{omega * 30 / math.pi:.0f} rpm (residual {np.abs(f).max():.3g})")
        state = np.concatenate([y[:n], np.zeros(self.n_states - n)])
        if engine_torque is None:
            return OperatingPoint(state, float(y[n]), 0.0, 0.0)
        return OperatingPoint(state, float(engine_torque), 0.0, float(y[n]))

    def _take_up_backlash(self, x_lin: np.ndarray) -> np.ndarray:
        """The linear steady state with each backlash taken up on the side its torque loads it.

        Newton cannot start inside a clearance: the branch is then disconnected and its slipping
        tire makes the linearised equations inconsistent. The node angles are refitted (least
        squares on the element twists, engine angle fixed) to the linear twists shifted by half
        the gap in the direction of the torque each element carries.
        """
        from throttlectl.plant.nonlinear.spec import BacklashSpec

        gaps = {name: e.gap for name, e in self.nonlinear.elements.items()
                if isinstance(e, BacklashSpec) and e.gap > 0}
        if not gaps:
            return x_lin
        m = self.plant.n_massive
        labels = self.state_names[m:self.model.n_linear]
        nodes = [lb.rsplit("_twist_from_engine_rad", 1)[0].rsplit("_angle_rad", 1)[0]
                 for lb in labels]
        col = {nd: i for i, nd in enumerate(nodes)}
        angle = dict(zip(nodes, x_lin[m:self.model.n_linear]))
        rows, target = [], []
        for e in self.plant.elements:
            if not e.stiffness:
                continue
            a, b = e.spring_nodes
            g = np.zeros(len(nodes))
            for nd, sign in ((a, 1.0), (b, -1.0)):
                if nd in col:
                    g[col[nd]] = sign
            twist = angle.get(a, 0.0) - angle.get(b, 0.0)
            if e.name in gaps:
                twist += np.sign(twist) * 0.5 * gaps[e.name] / e.ratio
            rows.append(g)
            target.append(twist)
        fitted = np.linalg.lstsq(np.array(rows), np.array(target), rcond=None)[0]
        x = x_lin.copy()
        x[m:self.model.n_linear] = fitted
        return x

    # ---- stepping ----------------------------------------------------------------------------
    def advance(self, state: np.ndarray, engine_torque: np.ndarray) -> np.ndarray:
        """States after each output step of one ECU period, shape ``(substeps, n_states)``."""
        if self._stepping is None:
            raise SimulationError("prepare() must be called before advance()")
        call = self._stepping.period
        x, ue, ud, p = call.args
        x[:] = state
        ue[:] = engine_torque
        ud[0] = self.drag_torque(state)
        p[0] = self._internal_drag
        call()
        states = call.results[0].copy()
        if not np.isfinite(states[-1]).all():
            raise diverged(self, state)
        return states

    def measure(self, state: np.ndarray) -> dict[str, float]:
        """Engine speed and mean wheel speed, both reduced to the engine shaft [rad/s]."""
        return speed_measurements(state, self.engine_speed_index, self._wheel_indices)

    def signals(self, states: np.ndarray, engine_torque: np.ndarray) -> dict[str, np.ndarray]:
        """Every named output for a run (node speeds ``<node>_speed_radps``,
        ``vehicle_accel_mps2``, ``vehicle_speed_mps``, ``<element>_torque_Nm`` / ``_twist_rad`` on
        the element's shaft, ``<clutch>_friction_torque_Nm``, ``drag_torque_Nm``,
        ``engine_drag_torque_Nm``, ``wheel_speed_radps``, ``engine_speed_radps``).

        ``states[i]`` is the state at output sample ``i`` and ``engine_torque[i]`` the torque over
        the step ending there (left limits, as :class:`~throttlectl.sim.stepping.LinearSimPlant`).
        """
        states = np.asarray(states, float)
        n = len(states)
        if self.road_load == "held" and self._vehicle_index is not None:
            S = self._substeps or 1
            starts = np.maximum(np.arange(n) - 1, 0) // S * S
            drag = self.plant.derived.drag(states[starts, self._vehicle_index])
        else:
            drag = np.full(n, self.drag_torque(states[0]))
        if self._stepping is not None:
            call = self._stepping.outputs
        else:                                   # not prepared: the interpreted output map
            chunked = self.__dict__.get("_outputs_vm")
            if chunked is None:
                chunked = self._outputs_vm = rk4.outputs_chunk(self.model.outputs)
            call = rk4.output_call(chunked, self.n_states, len(self.output_names))
        y = rk4.evaluate_outputs(call, states,
                                 np.column_stack([engine_torque, drag]), self._internal_drag,
                                 len(self.output_names))
        out = {name: y[i] for i, name in enumerate(self.output_names)}
        wheel = [states[:, i] for i in self._wheel_indices]
        out["wheel_speed_radps"] = np.mean(wheel, axis=0) if wheel else np.full(n, np.nan)
        out["engine_speed_radps"] = out[f"{self.plant.engine_node}_speed_radps"]
        return out


# ---------------------------------------------------------------------------------------------
def build_nonlinear_plant(spec: PlantSpec, gear: int | None = None,
                          engine_speed_rpm: float | None = None, *,
                          switch_off: str | tuple[str, ...] = (),
                          road_load: str | None = None,
                          max_step_s: float | None = None,
                          backend: str = "compiled") -> NonlinearSimPlant:
    """The nonlinear truth plant of a plant file at an operating point.

    Parameters
    ----------
    spec : PlantSpec
    gear, engine_speed_rpm : optional
        Override the file's operating point (as :func:`throttlectl.plant.driveline.build_plant`).
    switch_off : "all" or tuple of {"elements", "tire", "engine_drag", "road_load"}
        Nonlinearities to turn off: nonlinear elements back to the linear springs, tire back to
        the fixed ``c_p`` of Eq. 31.40, no engine drag, road load held per ECU period as the
        linear simulator does. ``"all"`` gives the plant of Eq. 31.54.
    road_load : {"speed", "held", "constant", "none"}, optional
        Overrides ``nonlinear.road_load``.
    max_step_s : float, optional
        Overrides ``nonlinear.max_step_s`` (the largest RK4 step) [s].
    backend : {"compiled", "interpreted"}
        See :class:`NonlinearSimPlant`.
    """
    from dataclasses import replace

    from throttlectl.plant.nonlinear.spec import EngineDragSpec, TireSpec

    nl = parse_nonlinear(spec)
    off = FEATURES if switch_off == "all" else tuple(switch_off)
    unknown = [f for f in off if f not in FEATURES]
    if unknown:
        raise ValueError(f"switch_off: unknown feature {unknown[0]!r} (known: {', '.join(FEATURES)})")
    if "elements" in off:
        nl = replace(nl, elements={})
    if "tire" in off:
        nl = replace(nl, tire=TireSpec())
    if "engine_drag" in off:
        nl = replace(nl, engine_drag=EngineDragSpec())
    if "road_load" in off:
        nl = replace(nl, road_load="held")
    if road_load is not None:
        from throttlectl.plant.nonlinear.spec import ROAD_LOAD_MODES

        if road_load not in ROAD_LOAD_MODES:
            raise ValueError(f"road_load must be one of {ROAD_LOAD_MODES}, not {road_load!r}")
        nl = replace(nl, road_load=road_load)
    if max_step_s is not None:
        if not (math.isfinite(max_step_s) and max_step_s > 0):
            raise ValueError(f"max_step_s must be > 0, found {max_step_s!r}")
        nl = replace(nl, max_step_s=max_step_s)
    plant = build_plant(spec, gear=gear, engine_speed_rpm=engine_speed_rpm)
    check_rk4_step(plant, nl)
    return NonlinearSimPlant(plant, nl, backend=backend)


def load_nonlinear_plant(path_or_name: str | Path, gear: int | None = None,
                         engine_speed_rpm: float | None = None, **options) -> NonlinearSimPlant:
    """Read a plant file (path or bundled name) and build its nonlinear truth plant.

    See :func:`build_nonlinear_plant` for ``options``. A file without ``[nonlinear]`` gives the
    linear network with the road load at the actual speed.
    """
    return build_nonlinear_plant(load_plant_spec(path_or_name), gear, engine_speed_rpm, **options)
