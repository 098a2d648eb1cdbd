"""Loop margins of a feedback strategy on the linearised plant with its torque path.

The loop is the one the simulator closes (:mod:`throttlectl.sim.loop`), linearised: the ECU's
requests pass through the plant's :class:`~throttlectl.plant.torque_path.TorquePath` at the
operating point (air-path delay and manifold lag, and the fast path's delay when the strategy
uses it) into the driveline (:attr:`~throttlectl.plant.driveline.Plant.control_oriented`); the
measured speeds (engine, mean of the driven wheels, both on the engine shaft) go back to the
strategy. :func:`plant_loop_model` samples it exactly at the strategy's ECU period (zero-order
hold, fractional delays as in :func:`throttlectl.strategies.torque_model.path_model`); the
strategy is its linear controller (:mod:`throttlectl.strategies.linear_form`).

**Where the loop is broken: at the engine-torque input**, i.e. at the request that drives the
plant's torque (the air request; with the fast path, the total request: the air request then
only sets the fast path's authority, a limit, and stays inside the controller). The torque path
from that request to the crankshaft torque is linear and single-channel (a delay, and the
manifold lag), so a gain or phase change at the request is the same change at the engine torque.
With ``v`` injected at the plant's torque request and ``u`` the strategy's torque request,
``u = -L(z) v``, and python-control's conventions apply (``S = 1 / (1 + L)``):

* gain margin ``GM`` and phase margin ``PM`` with their crossovers from
  ``control.stability_margins`` (on a dense frequency response up to the Nyquist frequency,
  ``returnall``: the smallest margin of each kind);
* delay margin ``DM = min_i (PM_i mod 360 deg) / w_c,i`` [s] over every gain crossover ``w_c,i``:
  the extra delay at the engine torque that turns one crossover's phase margin into -180 deg;
* disk margin ``alpha`` (``skew = 0``, balanced) with its disk gain and phase margins from
  ``control.disk_margins``;
* peak sensitivity ``Ms = max |S(e^{jw Ts})|`` from the frequency response (``1 / Ms`` is the
  shortest distance of the Nyquist curve from -1);
* closed-loop stability from the eigenvalues of the closed loop: every eigenvalue inside the unit
  circle except the driveline's rigid-body modes (``z = 1``, the vehicle's speed: no feedback sees
  it; the road load, a disturbance here, holds it in the simulation).

A feedforward strategy (filter, shaper, pedal-rate limiter) has no feedback loop: its margins
are infinite by construction and the record says so (``feedback = False``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from throttlectl.errors import SimulationError
from throttlectl.strategies.linear_form import MEASUREMENT_INPUTS
from throttlectl.strategies.torque_model import path_model

ACCEL = "vehicle_accel_mps2"
N_FREQUENCIES = 4000
"""Points of the logarithmic frequency grid of the margins."""
F_MIN_HZ = 0.05
"""Lowest frequency of the grid [Hz] (the grid ends just below the Nyquist frequency)."""
RIGID_TOL = 1e-7
"""A closed-loop eigenvalue within this of ``z = 1`` is taken as a rigid-body mode."""
NO_LOOP = "no feedback loop (feedforward strategy): margins infinite by construction"


def plant_loop_model(plant, sample_time_s: float, torque_path=None,
                     use_fast: bool = True) -> control.StateSpace:
    """The plant at an ECU period, driven through its torque path, as a discrete state space.

    Parameters
    ----------
    plant : Plant
        The linear plant at its operating point.
    sample_time_s : float
        ECU period ``Ts`` [s].
    torque_path : TorquePath or None
        Default: the plant's own.
    use_fast : bool
        Model the fast path (second input ``total_request``), if the path has one.

    Returns
    -------
    control.StateSpace
        Inputs the requests (``air_request`` [, ``total_request``]) [N m]; outputs
        ``engine_speed_radps``, ``wheel_speed_radps`` (mean of the driven wheels) and
        ``vehicle_accel_mps2``, each at sample ``k`` with the requests sent from ``k`` on not yet
        felt (``D = 0``).
    """
    sys = plant.control_oriented
    path = plant.torque_path if torque_path is None else torque_path
    pm = path_model(sys.A, sys.B[:, 0], sys.B[:, 1], path, sample_time_s, use_fast)
    states = list(sys.state_labels)
    outputs = list(sys.output_labels)
    n = sys.nstates
    wheels = plant.wheel_nodes or (plant.vehicle_node,)
    C = np.zeros((3, pm.n_states))
    C[0, states.index(f"{plant.engine_node}_speed_radps")] = 1.0
    for w in wheels:
        C[1, states.index(f"{w}_speed_radps")] = 1.0 / len(wheels)
    row = outputs.index(ACCEL)
    C[2, :n] = sys.C[row]
    torque_feedthrough = sys.D[row, 0]
    D = np.zeros((3, pm.n_inputs))
    if pm.torque_row is None:              # ideal path: the torque is the request held from k
        D[2, 0] = torque_feedthrough
    else:                                  # the torque just before the sample
        C[2] += torque_feedthrough * pm.torque_row
    return control.ss(pm.A, pm.B, C, D, float(sample_time_s),
                      inputs=list(pm.input_names),
                      outputs=list(MEASUREMENT_INPUTS) + [ACCEL], name=f"{plant.name} loop plant")


@dataclass(frozen=True)
class LoopMargins:
    """Margins of a loop broken at the engine-torque input (see the module docstring).

    Attributes
    ----------
    feedback : bool
        False for a strategy without a feedback loop (every margin infinite, ``note`` says so).
    gain_margin_db : float
        The gain margin nearest to 0 dB (python-control's choice) [dB] (``inf``: the phase never
        crosses -180 deg); negative: the gain *reduction* that destabilises the loop.
    phase_crossover_hz : float
        Where it is taken [Hz].
    phase_margin_deg : float
        The phase margin of smallest magnitude (python-control's choice, in (-180, 180]) [deg]
        (``inf``: ``|L|`` never crosses 1); negative: a phase *lead* of that much destabilises
        the loop (or, for an unstable loop, the lag missing).
    gain_crossover_hz : float
        [Hz].
    delay_margin_s : float
        Extra delay at the engine torque that destabilises the loop [s].
    disk_margin : dict
        ``alpha`` [-], ``gain_margin_db`` [dB], ``phase_margin_deg`` [deg] (``skew = 0``).
    peak_sensitivity : float
        ``Ms`` [-].
    peak_sensitivity_hz : float
        [Hz].
    closed_loop_stable : bool
    spectral_radius : float
        Largest ``|z|`` of the closed loop without the rigid-body modes [-].
    note : str
    """

    feedback: bool
    gain_margin_db: float = math.inf
    phase_crossover_hz: float = math.nan
    phase_margin_deg: float = math.inf
    gain_crossover_hz: float = math.nan
    delay_margin_s: float = math.inf
    disk_margin: dict = field(default_factory=lambda: {"alpha": math.inf,
                                                       "gain_margin_db": math.inf,
                                                       "phase_margin_deg": math.inf})
    peak_sensitivity: float = 1.0
    peak_sensitivity_hz: float = math.nan
    closed_loop_stable: bool = True
    spectral_radius: float = math.nan
    note: str = ""

    def meets(self, gain_margin_db: float, phase_margin_deg: float,
              peak_sensitivity_max: float = math.inf) -> bool:
        """Stable closed loop that stays stable for a gain change of ``gain_margin_db`` [dB]
        either way and a phase change of ``phase_margin_deg`` [deg] either way
        (``|GM| >= gain_margin_db``, ``|PM| >= phase_margin_deg``), with ``Ms`` at most
        ``peak_sensitivity_max``."""
        return (self.closed_loop_stable and abs(self.gain_margin_db) >= gain_margin_db
                and abs(self.phase_margin_deg) >= phase_margin_deg
                and self.peak_sensitivity <= peak_sensitivity_max)


def no_loop() -> LoopMargins:
    """The margins of a strategy without a feedback loop."""
    return LoopMargins(feedback=False, note=NO_LOOP)


def torque_channel(plant_model: control.StateSpace) -> int:
    """Index of the request that drives the plant's torque (the total request with a fast
    path, else the air request)."""
    return plant_model.ninputs - 1


def loop_transfer(plant_model: control.StateSpace, controller: control.StateSpace,
                  channel: int | None = None) -> control.StateSpace:
    """``L(z)`` of the loop broken at the plant's request ``channel`` (module docstring).

    ``controller``'s inputs named like the plant's measurement outputs are connected (any other
    input, the demand, is held at 0); its outputs are the plant's inputs, in order.
    """
    Ag, Bg = plant_model.A, plant_model.B
    Cy, Dy = _measurements(plant_model, controller)
    Ak, Bk, Ck, Dk = _controller_on(controller, plant_model)
    j = torque_channel(plant_model) if channel is None else channel
    if np.any(Dy):
        raise SimulationError("loop_transfer: the measurements must not feed through (D = 0)")
    keep = np.eye(plant_model.ninputs)
    keep[j, j] = 0.0                           # the broken channel comes from outside
    A = np.block([[Ag + Bg @ keep @ Dk @ Cy, Bg @ keep @ Ck], [Bk @ Cy, Ak]])
    B = np.concatenate([Bg[:, j], np.zeros(Ak.shape[0])])[:, None]
    C = -np.concatenate([Dk[j] @ Cy, Ck[j]])[None, :]
    return control.ss(A, B, C, [[0.0]], plant_model.dt, name="L")


def closed_loop_eigenvalues(plant_model: control.StateSpace,
                            controller: control.StateSpace) -> np.ndarray:
    """Eigenvalues of the closed loop (demand held)."""
    Ag, Bg = plant_model.A, plant_model.B
    Cy, _ = _measurements(plant_model, controller)
    Ak, Bk, Ck, Dk = _controller_on(controller, plant_model)
    A = np.block([[Ag + Bg @ Dk @ Cy, Bg @ Ck], [Bk @ Cy, Ak]])
    return np.linalg.eigvals(A)


def frequency_grid(sample_time_s: float, n: int = N_FREQUENCIES) -> np.ndarray:
    """Logarithmic grid [rad/s] from :data:`F_MIN_HZ` to just below the Nyquist frequency."""
    nyquist = math.pi / sample_time_s
    return np.logspace(math.log10(2 * math.pi * F_MIN_HZ), math.log10(0.9995 * nyquist), n)


def margins(L: control.StateSpace, eigenvalues: np.ndarray | None = None,
            rigid_body_modes: int = 0, omega: np.ndarray | None = None) -> LoopMargins:
    """The margins of the loop transfer ``L`` (discrete SISO, negative feedback).

    Parameters
    ----------
    L : control.StateSpace
    eigenvalues : ndarray or None
        Closed-loop eigenvalues (default: those of ``feedback(L)``).
    rigid_body_modes : int
        How many eigenvalues at ``z = 1`` are the plant's rigid-body modes (not counted against
        stability).
    omega : ndarray or None
        Frequency grid [rad/s] (default :func:`frequency_grid`).
    """
    w = frequency_grid(L.dt) if omega is None else omega
    resp = L(np.exp(1j * w * L.dt)).ravel()
    gm, pm, _, w180, wc, _ = control.stability_margins(
        control.frd(resp, w, smooth=True), returnall=True)
    gm_db = 20 * np.log10(np.asarray(gm, dtype=float)) if len(gm) else np.array([])
    gain_margin_db, phase_crossover = math.inf, math.nan
    if gm_db.size:                         # python-control's choice: nearest to 0 dB
        i = int(np.argmin(np.abs(gm_db)))
        gain_margin_db, phase_crossover = float(gm_db[i]), float(w180[i]) / (2 * math.pi)
    phase_margin, gain_crossover, delay = math.inf, math.nan, math.inf
    if len(pm):                            # python-control's choice: smallest |PM|
        i = int(np.argmin(np.abs(pm)))
        phase_margin, gain_crossover = float(pm[i]), float(wc[i]) / (2 * math.pi)
        delay = float(np.min(np.radians(np.mod(pm, 360.0)) / np.asarray(wc)))
    dm, dgm, dpm = control.disk_margins(L, w, skew=0.0)
    S = 1.0 / (1.0 + resp)
    k = int(np.argmax(np.abs(S)))
    if eigenvalues is None:
        eigenvalues = np.linalg.eigvals(control.feedback(L, 1).A)
    radius, stable = _stability(eigenvalues, rigid_body_modes)
    return LoopMargins(feedback=True, gain_margin_db=gain_margin_db,
                       phase_crossover_hz=phase_crossover, phase_margin_deg=phase_margin,
                       gain_crossover_hz=gain_crossover, delay_margin_s=delay,
                       disk_margin={"alpha": float(dm), "gain_margin_db": float(dgm),
                                    "phase_margin_deg": float(dpm)},
                       peak_sensitivity=float(np.abs(S[k])),
                       peak_sensitivity_hz=float(w[k]) / (2 * math.pi),
                       closed_loop_stable=stable, spectral_radius=radius,
                       note="" if stable else "closed loop unstable: the margins describe an "
                                              "unstable loop")


def strategy_margins(strategy, plant, torque_path=None,
                     omega: np.ndarray | None = None) -> LoopMargins:
    """Margins of ``strategy`` on ``plant`` driven through ``torque_path`` (default: the plant's
    own, the one the simulator runs).

    A strategy without ``linear_controller`` is a feedforward one (:func:`no_loop`).
    """
    if not callable(getattr(strategy, "linear_controller", None)):
        return no_loop()
    K = strategy.linear_controller()
    G = plant_loop_model(plant, strategy.sample_time_s, torque_path,
                         getattr(strategy, "uses_fast_path", False))
    L = loop_transfer(G, K)
    rigid = int(np.sum(np.abs(np.linalg.eigvals(G.A) - 1.0) < RIGID_TOL))
    return margins(L, closed_loop_eigenvalues(G, K), rigid, omega)


# ---- internals ------------------------------------------------------------------------------
def _measurements(plant_model, controller):
    names = list(plant_model.output_labels)
    rows = [names.index(i) for i in controller.input_labels if i in names]
    if not rows:
        raise SimulationError("the controller reads none of the plant's outputs "
                              f"({', '.join(names)})")
    return plant_model.C[rows], plant_model.D[rows]


def _controller_on(controller, plant_model):
    """The controller's matrices with only the measured inputs, outputs = the plant's inputs."""
    names = list(plant_model.output_labels)
    cols = [i for i, label in enumerate(controller.input_labels) if label in names]
    if list(controller.output_labels) != list(plant_model.input_labels):
        raise SimulationError(f"the controller's outputs {list(controller.output_labels)} are "
                              f"not the plant's inputs {list(plant_model.input_labels)}")
    if not math.isclose(controller.dt, plant_model.dt):
        raise SimulationError(f"controller at Ts = {controller.dt} s, plant at "
                              f"{plant_model.dt} s")
    return controller.A, controller.B[:, cols], controller.C, controller.D[:, cols]


def _stability(eigenvalues, rigid_body_modes: int) -> tuple[float, bool]:
    mags = np.abs(eigenvalues)
    order = np.argsort(np.abs(eigenvalues - 1.0))
    rigid = [i for i in order[:rigid_body_modes] if abs(eigenvalues[i] - 1.0) < RIGID_TOL]
    rest = np.delete(mags, rigid)
    radius = float(rest.max()) if rest.size else 0.0
    return radius, bool(radius < 1.0)


__all__ = ["LoopMargins", "NO_LOOP", "closed_loop_eigenvalues", "frequency_grid",
           "loop_transfer", "margins", "no_loop", "plant_loop_model", "strategy_margins",
           "torque_channel"]
