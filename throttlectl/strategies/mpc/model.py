"""Reduced control model of the driveline for MPC and LQR design.

The control-oriented model of :attr:`throttlectl.plant.driveline.Plant.control_oriented` (Example 31.1: 14
states) has, besides the first torsional mode (5.7 Hz) and a real tire-slip pole, eight lightly
damped modes between 55 and 140 Hz, all above the Nyquist frequency of a 10 ms ECU. Sampled,
they alias and make the prediction matrices badly conditioned (see
``/work/shared/notes/mpc_solvers.md``) while the occupant never feels them (the comfort scores
low-pass at 25 Hz). :func:`reduce_model` keeps the modes below a cut-off and *residualises* the
others (singular perturbation: their states are replaced by their quasi-static response), so the
DC gains of every output are kept exactly.

The rigid-body mode (eigenvalue 0) is left out of the control model too: none of the outputs used
in the cost (vehicle acceleration, shaft torques) depends on the absolute speed. What remains is a
stable model (Example 31.1: 3 states) whose steady state for a constant torque is the uniformly
accelerating driveline.

The torque path (by default the plant's own, :attr:`throttlectl.plant.driveline.Plant.torque_path`)
is appended exactly like the observer's (:func:`throttlectl.strategies.torque_model.path_model`):
state ``w = (z, air_torque?, registers)``, outputs ``y = C w + F d`` with the residualised modes'
quasi-static response to the torque the plant receives just before the sample (``torque_row``;
the requests' own ``D`` is then 0), and ``projection`` maps the observer's ``(x, path states)``
to ``w``. With the fast path modelled the inputs are ``(air_request, total_request)``.

Outputs are resolved from the plant by *role*, never by element or node names: the acceleration
is the vehicle node's (``role = "vehicle"``, the plant's ``vehicle_accel_mps2`` output), the
shaft-torque output (oscillation penalty, soft torque limit) that of the element joining the
engine node (``role = "engine"``) to the first driven inertia (:func:`shaft_element`; the clutch
of Example 31.1, whatever it is called), unless the controller file names another element.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from throttlectl.errors import DESIGN_SOURCE, ControllerFileError
from throttlectl.plant.torque_path import TorquePath
from throttlectl.strategies.torque_model import FastAuthority, path_model

DEFAULT_CUTOFF_HZ = 20.0
"""Modes above this natural frequency [Hz] are residualised."""

RIGID_TOL = 1e-6
"""Eigenvalues with ``|s| < RIGID_TOL`` [1/s] are the rigid-body mode."""


@dataclass(frozen=True, eq=False)
class ControlModel:
    """Discrete reduced model ``z+ = A z + B u + E d``, ``y = C z + D u + F d``.

    ``u`` are the requests [N m] (``input_names``: the air request, and the total request when
    the fast path is modelled), ``d`` the load torque at the vehicle node [N m] (positive
    resisting, the ``drag_torque_Nm`` input of the plant). Outputs are named (``output_names``); the
    ``D`` term is the quasi-static response of the residualised modes (ideal torque path; else it
    acts through ``torque_row`` in ``C``).

    Attributes
    ----------
    A, E : ndarray
        ``(nz, nz)``, ``(nz,)``.
    B : ndarray
        ``(nz, p)``.
    C, D, F : ndarray
        ``(ny, nz)``, ``(ny, p)``, ``(ny,)``.
    output_names : tuple of str
        ``("vehicle_accel_mps2", "<shaft element>_torque_Nm")``.
    projection : ndarray
        ``(nz, nx)``: reduced state from a state of the control-oriented model (with its
        torque-path states, without the load).
    sample_time_s : float
    eigenvalues : ndarray
        Continuous-time eigenvalues kept [1/s].
    torque_path : TorquePath
        The torque path the model includes.
    input_names : tuple of str
    fast : FastAuthority or None
        The fast path's authority, when modelled.
    fast_row, air_row : ndarray (nz,) or None
        Fast contribution ``c = T - T_a`` and reserve-free air torque ``T_a`` just before the
        sample [N m].
    fast_check_steps : int
        A total request sent at ``k`` acts just before sample ``k + fast_check_steps``.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    C: np.ndarray
    D: np.ndarray
    F: np.ndarray
    output_names: tuple[str, ...]
    projection: np.ndarray
    sample_time_s: float
    eigenvalues: np.ndarray
    torque_path: TorquePath = TorquePath()
    input_names: tuple[str, ...] = ("air_request",)
    fast: FastAuthority | None = None
    fast_row: np.ndarray | None = None
    air_row: np.ndarray | None = None
    fast_check_steps: int = 0

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def accel_row(self) -> int:
        return self.output_row("vehicle_accel_mps2")

    @property
    def shaft_row(self) -> int:
        """Row of the shaft torque (the element downstream of the engine) [N m]."""
        return 1

    def output_row(self, name: str) -> int:
        """Index of output ``name``; ``KeyError`` naming the outputs available."""
        try:
            return self.output_names.index(name)
        except ValueError:
            raise KeyError(f"output {name!r} not in the control model "
                           f"({', '.join(self.output_names)})") from None

    def steady_state(self, torque_Nm, load_Nm: float) -> np.ndarray:
        """Reduced state of the steady (uniformly accelerating) motion with the requests
        ``torque_Nm`` (a number: every request) and the load ``load_Nm`` [N m]."""
        u = np.asarray(torque_Nm, dtype=float)
        rhs = (self.B.sum(axis=1) * u if u.ndim == 0 else self.B @ u) + self.E * load_Nm
        return np.linalg.solve(np.eye(self.n_states) - self.A, rhs)

    def outputs(self, z: np.ndarray, torque_Nm, load_Nm: float) -> np.ndarray:
        """All outputs at state ``z`` with the requests ``torque_Nm`` held (a number: every
        request) [their units]."""
        u = np.broadcast_to(np.asarray(torque_Nm, dtype=float), (self.n_inputs,))
        return self.C @ z + self.D @ u + self.F * load_Nm


def shaft_element(plant) -> str | None:
    """Name of the element just downstream of the engine node (the clutch in Example 31.1):
    the only element joining the engine node to another node; None if there is not exactly
    one."""
    engine = plant.engine_node
    found = [el.name for el in plant.elements
             if engine in el.nodes and all(n in plant.node_names for n in el.nodes)]
    return found[0] if len(found) == 1 else None


def _real_basis(vectors: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Real columns spanning the same subspace: (Re v, Im v) for each conjugate pair."""
    cols = []
    for v, lam in zip(vectors.T, values):
        if abs(lam.imag) < 1e-12:
            cols.append(v.real / np.linalg.norm(v.real))
        elif lam.imag > 0:
            cols += [v.real, v.imag]
    return np.column_stack(cols) if cols else np.zeros((vectors.shape[0], 0))


def quasi_static_split(A: np.ndarray, B: np.ndarray, cutoff_hz: float):
    """Residualisation of the modes of ``x' = A x + B u`` above ``cutoff_hz`` (singular
    perturbation), as matrices on the full state.

    Returns
    -------
    keep : ndarray (n, n)
        ``I - T_f W_f``: the state without its fast-mode part.
    static : ndarray (n, m)
        ``-T_f A_f^-1 W_f B``: the fast modes' quasi-static response to the inputs.

    ``keep @ x + static @ u`` is ``x`` with the fast modes at their quasi-static value: equal to
    ``x`` in every steady (also uniformly accelerating) motion, without the fast modes'
    oscillation. None of the fast modes: ``keep = I``, ``static = 0``.
    """
    values, vectors = np.linalg.eig(A)
    fast = np.abs(values) > 2 * np.pi * cutoff_hz
    n = A.shape[0]
    if not fast.any():
        return np.eye(n), np.zeros((n, B.shape[1]))
    basis = np.hstack([_real_basis(vectors[:, m], values[m]) for m in (fast, ~fast)])
    k = int(fast.sum())
    Tf, Wf = basis[:, :k], np.linalg.inv(basis)[:k]
    return np.eye(n) - Tf @ Wf, -Tf @ np.linalg.solve(Wf @ A @ Tf, Wf @ B)


def reduce_model(plant, sample_time_s: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                 torque_path: TorquePath | None = None, use_fast: bool = True,
                 shaft: str | None = None) -> ControlModel:
    """Modal reduction of the control-oriented model, then ZOH discretisation through the
    torque path.

    Parameters
    ----------
    plant : Plant
    sample_time_s : float
        ECU period [s].
    cutoff_hz : float
        Modes of natural frequency above it [Hz] are residualised.
    torque_path : TorquePath or None
        The torque path to include (module docstring); None: the plant's own.
    use_fast : bool
        Model the fast path, if the torque path has one.
    shaft : str or None
        Element whose torque is the shaft-torque output; None: :func:`shaft_element`.

    Returns
    -------
    ControlModel
    """
    path = plant.torque_path if torque_path is None else torque_path
    if shaft is None:
        shaft = shaft_element(plant)
        if shaft is None:
            raise ControllerFileError(DESIGN_SOURCE, "shaft_torque_element",
                                      "no single element joins the engine node "
                                      f"{plant.engine_node!r} to the driveline; name the "
                                      "element whose torque the design watches")
    if plant.vehicle_node is None:
        # The acceleration output is the vehicle node's (role "vehicle"), whatever its name.
        raise ControllerFileError(DESIGN_SOURCE, "type",
                                  "the MPC tracks the vehicle acceleration: the plant needs a "
                                  "node with role = \"vehicle\"")
    outputs = ("vehicle_accel_mps2", f"{shaft}_torque_Nm")
    sys = plant.control_oriented
    A, B = sys.A, sys.B
    labels = list(sys.output_labels)
    for o in outputs:
        if o not in labels:
            raise ControllerFileError(DESIGN_SOURCE, "shaft_torque_element",
                                      f"the plant has no output {o!r}")
    rows = [labels.index(o) for o in outputs]
    C, D = sys.C[rows], sys.D[rows]
    values, vectors = np.linalg.eig(A)
    rigid = np.abs(values) < RIGID_TOL
    slow = (np.abs(values) <= 2 * np.pi * cutoff_hz) & ~rigid
    fast = ~slow & ~rigid
    if not slow.any():
        lowest = np.abs(values[~rigid]).min() / (2 * np.pi) if (~rigid).any() else math.nan
        raise ControllerFileError(DESIGN_SOURCE, "cutoff_hz",
                                  f"{cutoff_hz:g} Hz lies below every mode of the driveline "
                                  f"(the slowest at {lowest:.3g} Hz): the control model would "
                                  "keep nothing to damp")
    # Real bases of the three invariant subspaces; the rows of the inverse of [slow|fast|rigid]
    # are the matching left projectors (the modes are distinct, so the basis is well posed).
    basis = np.hstack([_real_basis(vectors[:, m], values[m]) for m in (slow, fast, rigid)])
    left = np.linalg.inv(basis)
    ns, nf = int(slow.sum()), int(fast.sum())
    Ts_, Ws = basis[:, :ns], left[:ns]
    Tf, Wf = basis[:, ns:ns + nf], left[ns:ns + nf]
    Tr = basis[:, ns + nf:]
    seen = np.abs(C @ Tr).max() if Tr.size else 0.0
    if seen > 1e-8 * max(1.0, np.abs(C).max()):
        raise ControllerFileError(DESIGN_SOURCE, "shaft_torque_element",
                                  f"outputs {outputs} see the rigid-body motion; they cannot be "
                                  "used in the reduced control model")
    As = Ws @ A @ Ts_
    Bs = Ws @ B
    Dres = D.copy()
    if nf:                                 # quasi-static fast modes (singular perturbation)
        Af, Bf = Wf @ A @ Tf, Wf @ B
        Dres = D - C @ Tf @ np.linalg.solve(Af, Bf)
    Cs = C @ Ts_
    pm = path_model(As, Bs[:, 0], Bs[:, 1], path, sample_time_s, use_fast)
    common = dict(output_names=outputs, sample_time_s=float(sample_time_s),
                  eigenvalues=values[slow], torque_path=path, input_names=pm.input_names)
    if pm.torque_row is None:            # ideal torque path: the plain ZOH model
        return ControlModel(A=pm.A, B=pm.B, E=pm.E, C=Cs, D=Dres[:, :1].copy(),
                            F=Dres[:, 1].copy(), projection=Ws, **common)
    nw, n_path = pm.n_states, pm.n_states - ns
    Ca = np.zeros((C.shape[0], nw))
    Ca[:, :ns] = Cs
    Ca += np.outer(Dres[:, 0], pm.torque_row)  # quasi-static response to the torque received
    projection = np.zeros((nw, Ws.shape[1] + n_path))
    projection[:ns, :Ws.shape[1]] = Ws
    projection[ns:, Ws.shape[1]:] = np.eye(n_path)
    return ControlModel(A=pm.A, B=pm.B, E=pm.E, C=Ca, D=np.zeros((C.shape[0], pm.n_inputs)),
                        F=Dres[:, 1].copy(), projection=projection, fast=pm.fast,
                        fast_row=pm.fast_row, air_row=pm.air_row,
                        fast_check_steps=pm.fast_check_steps, **common)
