"""What the simulator needs of a plant, and the linear plant behind that interface.

The simulator (:mod:`throttlectl.sim.loop`) advances a plant one ECU period at a time, giving
it the engine torque on each step of the finer output grid. A plant offers:

- ``prepare(output_step_s, substeps)``: precompute whatever stepping needs;
- ``steady_state(engine_speed_radps)``: the state of steady motion at that engine speed (driving
  torque equal to the road load, tire slip included) and that torque;
- ``advance(state, engine_torque)``: the states at the end of each of the ``substeps`` output
  steps, the engine torque being constant on each; the road load is the plant's own business;
- ``measure(state)``: the sensor quantities a strategy may use (engine and wheel speeds);
- ``signals(states, engine_torque)``: the named time series of a run.

:class:`LinearSimPlant` implements it for the linear plant of Eq. 31.54 with the exact
zero-order-hold discretisation, in the control-oriented coordinates (no state grows at constant
speed). The nonlinear plant of :mod:`throttlectl.plant.nonlinear` implements the same interface.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import weakref

import numpy as np
import scipy.linalg

from throttlectl.errors import SimulationError

from throttlectl.plant.driveline import Plant


class SimulationPlant(Protocol):
    """The interface :func:`throttlectl.sim.loop.simulate` drives (see the module docstring)."""

    name: str
    file_hash: str
    engine_speed_index: int

    def prepare(self, output_step_s: float, substeps: int) -> None: ...

    def steady_state(self, engine_speed_radps: float) -> tuple[np.ndarray, float]: ...

    def advance(self, state: np.ndarray, engine_torque: np.ndarray) -> np.ndarray: ...

    def measure(self, state: np.ndarray) -> dict[str, float]: ...

    def signals(self, states: np.ndarray, engine_torque: np.ndarray) -> dict[str, np.ndarray]: ...


def speed_measurements(state, engine_index: int, wheel_indices) -> dict[str, float]:
    """What the sensors see in ``state``: the engine speed and the mean of the wheel (hub)
    speeds, both reduced to the engine shaft [rad/s] (nan without wheel nodes)."""
    idx = wheel_indices
    wheel = sum(float(state[i]) for i in idx) / len(idx) if idx else float("nan")
    return {"engine_speed_radps": float(state[engine_index]), "wheel_speed_radps": wheel}


def zoh_discretise(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: ``Phi = e^{A dt}``, ``Gamma = int_0^dt e^{A s} ds B``."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    expo = scipy.linalg.expm(block * dt)
    return expo[:n, :n], expo[:n, n:]


_STEPPING_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def diverged(plant, state: np.ndarray) -> SimulationError:
    """The error for a run whose state left the floating-point range in the ECU period
    starting at ``state`` (instead of NaN reaching the scores, with overflow warnings)."""
    speed = float(state[plant.engine_speed_index])
    return SimulationError(f"{plant.name}: the simulation diverged (the state overflowed after an "
                           f"engine speed of {speed:.3g} rad/s): the plant or the torque demand "
                           "is far outside what the model can integrate")


@dataclass
class _Stepping:
    substeps: int
    phi: np.ndarray        # (S n, n): Phi^1 .. Phi^S stacked
    gamma_engine: np.ndarray  # (S n, S): response to the engine torque on each substep
    gamma_drag: np.ndarray    # (S n,): response to a drag torque held over the whole block
    combined: np.ndarray = None  # [phi | gamma_engine | gamma_drag]: one product per ECU period

    def __post_init__(self):
        self.combined = np.hstack([self.phi, self.gamma_engine, self.gamma_drag[:, None]])


class LinearSimPlant:
    """The linear plant of Eq. 31.54 behind the simulation interface.

    The road load ``M_r = A_r + B_r Omega_v^2 + C_r Omega_v^4`` (reduced to the engine shaft) is
    evaluated from the vehicle speed at the start of each ECU period and held over it: over 10 ms
    it changes by ``2 B_r Omega_v dOmega_v/dt T``, about 1e-3 N m in Example 31.1's tip-in, 3e-5
    of the driving torque. ``road_load="constant"`` holds the initial drag for the whole run
    (the model is then exactly LTI), ``"none"`` drops it.

    Parameters
    ----------
    plant : Plant
    road_load : {"speed", "constant", "none"}
    """

    def __init__(self, plant: Plant, road_load: str = "speed"):
        if road_load not in ("speed", "constant", "none"):
            raise ValueError(f"road_load must be 'speed', 'constant' or 'none', not {road_load!r}")
        self.plant = plant
        self.name = plant.name
        self.file_hash = plant.spec.file_hash
        self.road_load = road_load
        sys = plant.control_oriented
        self.sys = sys
        self.A, self.B, self.C, self.D = sys.A, sys.B, sys.C, sys.D
        self.n_states = sys.nstates
        self.state_names = list(sys.state_labels)
        self.output_names = list(sys.output_labels)
        self.engine_speed_index = self.state_names.index(f"{plant.engine_node}_speed_radps")
        v = plant.vehicle_node
        self._vehicle_index = self.state_names.index(f"{v}_speed_radps") if v else None
        wheels = plant.wheel_nodes or ((v,) if v else ())
        self._wheel_indices = [self.state_names.index(f"{w}_speed_radps") for w in wheels]
        self._stepping: _Stepping | None = None
        self._constant_drag = 0.0
        self._drag_coefficients = (0.0, 0.0, 0.0)

    # ---- interface -----------------------------------------------------------------------
    def prepare(self, output_step_s: float, substeps: int) -> None:
        """Precompute the stacked ZOH maps for one ECU period of ``substeps`` output steps.

        Cached per plant, so sweeps and comparisons pay for it once."""
        cache = _STEPPING_CACHE.setdefault(self.plant, {})
        key = (output_step_s, substeps)
        if key not in cache:
            cache[key] = self._stepping_maps(output_step_s, substeps)
        self._stepping = cache[key]
        self._input_buffer = np.empty(self.n_states + substeps + 1)
        self._drag_coefficients = (self.plant.derived.drag_A or 0.0, self.plant.derived.drag_B or 0.0,
                                   self.plant.derived.drag_C or 0.0)

    def _stepping_maps(self, output_step_s: float, substeps: int) -> _Stepping:
        n = self.n_states
        phi, gamma = zoh_discretise(self.A, self.B, output_step_s)
        g_e, g_d = gamma[:, 0], gamma[:, 1]
        powers = [np.eye(n)]
        for _ in range(substeps):
            powers.append(phi @ powers[-1])
        phi_stack = np.vstack(powers[1:])
        gamma_engine = np.zeros((substeps * n, substeps))
        gamma_drag = np.zeros(substeps * n)
        for j in range(substeps):          # state after substep j
            for i in range(j + 1):         # input applied on substep i
                gamma_engine[j * n:(j + 1) * n, i] = powers[j - i] @ g_e
            gamma_drag[j * n:(j + 1) * n] = sum(powers[k] @ g_d for k in range(j + 1))
        return _Stepping(substeps, phi_stack, gamma_engine, gamma_drag)

    def drag_torque(self, state: np.ndarray) -> float:
        """Road-load torque on the engine shaft [N m] in ``state``."""
        if self.road_load == "none" or self._vehicle_index is None:
            return 0.0
        if self.road_load == "constant":
            return self._constant_drag
        a, b, c = self._drag_coefficients
        w = float(state[self._vehicle_index])
        w2 = w * w
        return (a + b * w2 + c * w2 * w2) * (1.0 if w >= 0 else -1.0)

    def steady_state(self, engine_speed_radps: float) -> tuple[np.ndarray, float]:
        """Steady motion at ``engine_speed_radps``: every speed constant, driving torque = road
        load, the springs twisted by the torque they carry and the tires slipping.

        Returns
        -------
        state : ndarray
            Control-oriented state.
        engine_torque : float
            The torque that holds it [N m].
        """
        n = self.n_states
        e = np.zeros(n)
        e[self.engine_speed_index] = 1.0
        drag = 0.0
        state = np.zeros(n)
        # The drag depends on the vehicle speed, which the slip makes slightly lower than the
        # engine's: a fixed point, converged in a few passes (the slip is ~0.05 %).
        self._drag_coefficients = (self.plant.derived.drag_A or 0.0, self.plant.derived.drag_B or 0.0,
                                   self.plant.derived.drag_C or 0.0)
        speed_mode = self.road_load
        self.road_load = "speed" if speed_mode == "constant" else speed_mode
        for _ in range(6):
            u = np.array([drag, drag])
            lhs = np.vstack([self.A, e])
            rhs = np.concatenate([-self.B @ u, [engine_speed_radps]])
            state = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
            if self.road_load == "none":
                break
            new = self.drag_torque(state) if self._vehicle_index is not None else 0.0
            if abs(new - drag) <= 1e-13 * max(1.0, abs(new)):
                drag = new
                break
            drag = new
        self.road_load = speed_mode
        self._constant_drag = drag
        return state, drag

    def advance(self, state: np.ndarray, engine_torque: np.ndarray) -> np.ndarray:
        """States after each output step of one ECU period, shape ``(substeps, n_states)``."""
        s = self._stepping
        buf = self._input_buffer
        n = self.n_states
        buf[:n] = state
        buf[n:-1] = engine_torque
        buf[-1] = self.drag_torque(state)
        states = (s.combined @ buf).reshape(s.substeps, n)
        if not np.isfinite(states[-1]).all():
            raise diverged(self, state)
        return states

    def measure(self, state: np.ndarray) -> dict[str, float]:
        """Engine speed and mean wheel speed, both reduced to the engine shaft [rad/s]."""
        return speed_measurements(state, self.engine_speed_index, self._wheel_indices)

    def signals(self, states: np.ndarray, engine_torque: np.ndarray) -> dict[str, np.ndarray]:
        """Every named output of the plant for a run, plus the road load it applied.

        ``states[i]`` is the state at output sample ``i`` and ``engine_torque[i]`` the torque that
        acted over the step ending there (sample 0: the initial torque); outputs with a direct
        input term (the acceleration) are the left limits at the sample.
        """
        if self.road_load == "speed" and self._vehicle_index is not None:
            # The drag actually applied: held from the start of each ECU period.
            S = self._stepping.substeps
            starts = np.maximum(np.arange(len(states)) - 1, 0) // S * S
            drag = self.plant.derived.drag(states[starts, self._vehicle_index])
        else:
            drag = np.full(len(states), self.drag_torque(states[0]))
        u = np.column_stack([engine_torque, drag])
        y = states @ self.C.T + u @ self.D.T
        out = {name: y[:, i] for i, name in enumerate(self.output_names)}
        out["drag_torque_Nm"] = drag
        wheel = [states[:, i] for i in self._wheel_indices]
        out["wheel_speed_radps"] = np.mean(wheel, axis=0) if wheel else np.full(len(states), np.nan)
        # By role: the engine node need not be named "engine".
        out["engine_speed_radps"] = states[:, self.engine_speed_index]
        return out
