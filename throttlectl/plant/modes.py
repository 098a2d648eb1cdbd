"""Modal analysis of the driveline: eigenvalues of the dynamic matrix Eq. 31.54.

"Natural frequencies are immediately obtained from the eigenvalues of the dynamic matrix"
(Example 31.1). Zero eigenvalues belong to rigid-body motions: the free rotation of the whole
driveline, its constant speed, and the creep of the vehicle against the driveline through the
slip damper.

Which oscillatory mode a notch or an input shaper is designed on (:attr:`ModalAnalysis.shuffle_mode`)
is chosen by its participation in the transfer from the engine torque to the vehicle
acceleration, not by its rank in frequency: the partial-fraction expansion of that transfer,

    G(s) = C (sI - A)^-1 B + D = D + sum_k r_k / (s - p_k),
    r_k = (C v_k)(w_k^H B) / (w_k^H v_k)

(``v_k``, ``w_k`` the right and left eigenvectors of ``A`` in Eq. 31.54 for the eigenvalue
``p_k``; a pole at zero of the rigid-body motion adds its own terms), gives each mode its residue
``r_k``. The mode chosen is the one with the largest step amplitude ``2 |r_k / p_k|``
[m/s^2 per N m]: a step of engine torque (a tip-in) makes the pair of terms ring in the vehicle
acceleration as ``2 |r_k / p_k| e^(Re p_k t) cos(Im p_k t + phase)``. Two other measures were
rejected: the residue alone over-weights high modes (the output is an acceleration, one
derivative above the speeds, so ``|r_k|`` grows with the frequency), and the resonant peak
``|r_k| / |Re p_k|`` over-weights nearly undamped modes (a light absorber on the crank with
residue 1e-5 and damping ratio 1e-5 gets a peak of 15 % of the shuffle mode's; with less
damping it would win although a tip-in hardly excites it). Both are recorded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

PARTICIPATION_INPUT = "engine_torque_Nm"
PARTICIPATION_OUTPUT = "vehicle_accel_mps2"
"""Input and output of the transfer whose residues rank the modes (labels of
:meth:`throttlectl.plant.driveline.Plant.state_space`)."""

RIGID_BODY_TOLERANCE = 100.0
"""Eigenvalues with ``|s| <= tol * sqrt(eps * max(1, max |s|))`` are rigid-body (zero) modes.

Zero eigenvalues of Eq. 31.54 form a Jordan block (angle and speed of the rigid motion), which
eigensolvers return only to about ``sqrt(eps |A|)``; the factor 100 is the margin. A tolerance
proportional to ``|A|`` itself would swallow genuinely slow modes of stiff networks."""


@dataclass(frozen=True)
class Mode:
    """One mode: a complex-conjugate pair (listed once, ``imag > 0``) or a real eigenvalue.

    Attributes
    ----------
    eigenvalue : complex
        ``s`` [1/s].
    natural_frequency_hz : float
        ``|s| / 2 pi`` [Hz].
    damped_frequency_hz : float
        ``Im(s) / 2 pi`` [Hz] (the frequency of the damped free oscillation, as the chapter quotes).
    damping_ratio : float
        ``-Re(s) / |s|`` [-] (1 for a real eigenvalue, nan for a rigid-body mode).
    rigid_body : bool
        Zero eigenvalue (within :data:`RIGID_BODY_TOLERANCE`).
    shape : dict
        Node angle amplitudes (complex), normalised so the largest has modulus 1.
    residue : complex or None
        ``r_k`` of the transfer engine torque -> vehicle acceleration at this eigenvalue (the one
        with ``imag > 0``; its conjugate has the conjugate residue) [m/s^2 per N m per s]; None for
        a rigid-body mode or a plant without those signals.
    """

    eigenvalue: complex
    natural_frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float
    rigid_body: bool
    shape: dict[str, complex] = field(default_factory=dict, repr=False)
    residue: complex | None = None

    @property
    def step_amplitude_mps2_per_Nm(self) -> float:
        """Participation of the mode: ``2 |r / s|`` [m/s^2 per N m], the initial amplitude of its
        ringing in the vehicle acceleration after a 1 N m step of engine torque (``|r / s|`` for
        a real eigenvalue); nan without a residue."""
        if self.residue is None or self.rigid_body:
            return math.nan
        pair = 2.0 if self.eigenvalue.imag > 0 else 1.0
        return pair * abs(self.residue) / abs(self.eigenvalue)

    @property
    def resonant_peak_mps2_per_Nm(self) -> float:
        """``|r| / |Re s|`` = ``|r| / (zeta omega_n)`` [m/s^2 per N m], about the mode's share of
        ``|G(j omega)|`` at its damped frequency (nan without a residue; inf if undamped)."""
        if self.residue is None or self.rigid_body:
            return math.nan
        sigma = abs(self.eigenvalue.real)
        return math.inf if sigma == 0.0 else abs(self.residue) / sigma

    @property
    def natural_frequency_radps(self) -> float:
        return 2.0 * math.pi * self.natural_frequency_hz

    @property
    def oscillatory(self) -> bool:
        return not self.rigid_body and self.eigenvalue.imag > 0

    def to_dict(self) -> dict:
        """JSON-ready record (``real``, ``imag``, ``frequency_hz`` = damped frequency, ...,
        ``residue`` as ``[modulus, angle in degrees]``, ``step_amplitude_mps2_per_Nm`` and
        ``resonant_peak_mps2_per_Nm``; None where undefined)."""
        peak, step = self.resonant_peak_mps2_per_Nm, self.step_amplitude_mps2_per_Nm
        return {
            "real": float(self.eigenvalue.real),
            "imag": float(self.eigenvalue.imag),
            "frequency_hz": float(self.damped_frequency_hz),
            "natural_frequency_hz": float(self.natural_frequency_hz),
            "damping_ratio": None if math.isnan(self.damping_ratio) else float(self.damping_ratio),
            "rigid_body": bool(self.rigid_body),
            "shape": {k: [float(abs(v)), float(np.angle(v, deg=True))]
                      for k, v in self.shape.items()},
            "residue": None if self.residue is None else [float(abs(self.residue)),
                                                          float(np.angle(self.residue, deg=True))],
            "step_amplitude_mps2_per_Nm": float(step) if math.isfinite(step) else None,
            "resonant_peak_mps2_per_Nm": float(peak) if math.isfinite(peak) else None,
        }


@dataclass(frozen=True)
class ModalAnalysis:
    """All modes of a plant, sorted rigid-body first, then by frequency.

    Attributes
    ----------
    eigenvalues : ndarray
        Every eigenvalue of the dynamic matrix (conjugates included) [1/s].
    modes : tuple of Mode
    """

    eigenvalues: np.ndarray
    modes: tuple[Mode, ...]

    @property
    def rigid_body_count(self) -> int:
        """Number of zero eigenvalues (the chapter finds three for Example 31.1)."""
        return sum(1 for m in self.modes if m.rigid_body)

    @property
    def oscillatory(self) -> tuple[Mode, ...]:
        return tuple(m for m in self.modes if m.oscillatory)

    @property
    def first_mode(self) -> Mode | None:
        """Lowest-frequency oscillatory mode (the chapter's "first mode")."""
        osc = self.oscillatory
        return osc[0] if osc else None

    @property
    def shuffle_mode(self) -> Mode | None:
        """The oscillatory mode with the largest step amplitude in engine torque -> vehicle
        acceleration (:attr:`Mode.step_amplitude_mps2_per_Nm`): the mode a notch or a shaper is
        designed on. The lowest oscillatory mode if no residue is known (a plant without those
        signals)."""
        ranked = [m for m in self.oscillatory if not math.isnan(m.step_amplitude_mps2_per_Nm)]
        if not ranked:
            return self.first_mode
        # max keeps the first of equal amplitudes: the lower frequency.
        return max(ranked, key=lambda m: m.step_amplitude_mps2_per_Nm)


def modal_analysis(plant) -> ModalAnalysis:
    """Eigenvalues, frequencies, damping ratios, mode shapes and residues of ``plant`` (Eq. 31.54).

    The residue of each non-rigid eigenvalue ``p_k`` in the transfer engine torque -> vehicle
    acceleration is ``r_k = (C v_k)(w_k^H B) / (w_k^H v_k)`` (right and left eigenvectors of the
    dynamic matrix, see the module docstring).

    Parameters
    ----------
    plant : Plant or control.StateSpace
        A plant (its :meth:`~throttlectl.plant.driveline.Plant.state_space`), or a state space
        labelled as one, e.g. a linearisation of the truth plant
        (:func:`throttlectl.plant.nonlinear.linearise`): the shapes are read from the states
        named ``<node>_angle_rad``, the residues from the input ``engine_torque_Nm`` and the
        output ``vehicle_accel_mps2``.
    """
    sys = plant.state_space() if callable(getattr(plant, "state_space", None)) else plant
    A = np.asarray(sys.A)
    values, left, vectors = scipy.linalg.eig(A, left=True, right=True)
    b, c = _participation_signals(sys)
    scale = max(1.0, float(np.abs(values).max()))
    rigid = np.abs(values) <= RIGID_BODY_TOLERANCE * math.sqrt(np.finfo(float).eps * scale)
    suffix = "_angle_rad"
    rows = [i for i, label in enumerate(sys.state_labels) if label.endswith(suffix)]
    names = [sys.state_labels[i][:-len(suffix)] for i in rows]
    modes = []
    for k, s in enumerate(values):
        if rigid[k]:
            modes.append(Mode(0j, 0.0, 0.0, math.nan, True))
            continue
        if s.imag < 0:
            continue  # its conjugate stands for the pair
        s = complex(s)
        if abs(s.imag) <= 1e-12 * scale:
            s = complex(s.real, 0.0)
        angles = vectors[rows, k]
        peak = angles[np.argmax(np.abs(angles))] if rows else 0.0
        shape = {name: complex(v / peak) for name, v in zip(names, angles)} if abs(
            peak) > 0 else {}
        wn = abs(s)
        residue = None
        if b is not None:
            w, v = left[:, k], vectors[:, k]
            residue = complex((c @ v) * (w.conj() @ b) / (w.conj() @ v))
        modes.append(Mode(s, wn / (2 * math.pi), s.imag / (2 * math.pi), -s.real / wn, False,
                          shape, residue))
    modes.sort(key=lambda md: (not md.rigid_body, md.eigenvalue.imag == 0 and not md.rigid_body,
                               md.damped_frequency_hz, md.natural_frequency_hz))
    return ModalAnalysis(eigenvalues=values, modes=tuple(modes))


def _participation_signals(sys) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Column of ``B`` for the engine torque and row of ``C`` for the vehicle acceleration, or
    ``(None, None)`` if the state space lacks either signal."""
    inputs, outputs = list(sys.input_labels), list(sys.output_labels)
    if PARTICIPATION_INPUT not in inputs or PARTICIPATION_OUTPUT not in outputs:
        return None, None
    b = np.asarray(sys.B)[:, inputs.index(PARTICIPATION_INPUT)]
    c = np.asarray(sys.C)[outputs.index(PARTICIPATION_OUTPUT), :]
    return b, c
