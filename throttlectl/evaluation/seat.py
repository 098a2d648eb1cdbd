"""Occupant seat accelerations from the vehicle's longitudinal acceleration.

Fig. 31.1 of Genta & Morello (*The Automotive Chassis*, Vol. 2, Ch. 31) shows the
longitudinal acceleration measured at two points during tip-in: the seat attachment and the
seat back. The driveline models of the chapter only give the acceleration of the vehicle
mass, so each measuring point is reached through a transfer function from vehicle
acceleration to point acceleration, ``a_point(s) = G_point(s) a_vehicle(s)``.

Every transfer function must have unit DC gain: in a steady acceleration every point of a
rigidly attached seat moves with the car, so only the dynamics, not the level, may differ.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np
import scipy.signal

from throttlectl.evaluation.comfort import check_uniform_sampling
from throttlectl.errors import InputFileError, SimulationError, unknown_key_reason

__all__ = ["SeatModel", "second_order_lowpass", "seat_accelerations"]

#: Assumed fore-aft backrest resonance [Hz] and damping ratio [-] of the default model.
#: Not from the chapter (which gives no seat data): an order of magnitude for a car seat
#: backrest loaded by an occupant, to be replaced by a measured transmissibility.
DEFAULT_BACK_FREQUENCY_HZ = 7.0
DEFAULT_BACK_DAMPING_RATIO = 0.3

_DC_GAIN_RTOL = 1e-9
_POINTS = ("attachment", "back")
_TYPE_KEYS = {"unity": set(), "second_order": {"frequency_hz", "damping_ratio"}}


def second_order_lowpass(frequency_hz: float, damping_ratio: float) -> control.TransferFunction:
    """Unit-DC-gain second-order low-pass ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``.

    Parameters
    ----------
    frequency_hz : float
        Undamped natural frequency f_n [Hz], ``wn = 2 pi f_n``; positive.
    damping_ratio : float
        Damping ratio zeta [-]; positive.

    Raises
    ------
    SimulationError
        If either parameter is not a positive finite number.
    """
    for label, value in (("frequency_hz", frequency_hz), ("damping_ratio", damping_ratio)):
        if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                and math.isfinite(value) and value > 0):
            raise SimulationError(f"{label} must be a positive finite number, got {value!r}")
    wn = 2.0 * math.pi * frequency_hz
    return control.tf([wn**2], [1.0, 2.0 * damping_ratio * wn, wn**2])


def _check_point_tf(label: str, tf) -> None:
    """Raise SimulationError unless ``tf`` is a continuous, SISO, proper, stable TF with
    unit DC gain."""
    if not isinstance(tf, control.TransferFunction):
        raise SimulationError(
            f"{label}: expected a control.TransferFunction, got {type(tf).__name__}"
        )
    if tf.ninputs != 1 or tf.noutputs != 1:
        raise SimulationError(f"{label}: transfer function must be SISO")
    # Non-strict: python-control gives static gains dt=None ("either timebase").
    if not control.isctime(tf):
        raise SimulationError(f"{label}: transfer function must be continuous-time (dt = 0)")
    num, den = np.trim_zeros(tf.num[0][0], "f"), np.trim_zeros(tf.den[0][0], "f")
    if num.size > den.size:
        raise SimulationError(f"{label}: transfer function must be proper (deg num <= deg den)")
    poles = np.roots(den)
    if poles.size and np.max(poles.real) >= 0.0:
        raise SimulationError(
            f"{label}: transfer function must be asymptotically stable (poles {poles})"
        )
    dc = num[-1] / den[-1]
    if not math.isclose(dc, 1.0, rel_tol=_DC_GAIN_RTOL, abs_tol=0.0):
        raise SimulationError(
            f"{label}: DC gain must be 1 (a steady acceleration reaches every seat point "
            f"unchanged), got {dc:.9g}"
        )


@dataclass(frozen=True)
class SeatModel:
    """Transfer functions from vehicle to seat-point longitudinal acceleration.

    Attributes
    ----------
    attachment : control.TransferFunction
        Vehicle acceleration -> seat attachment (seat rails) acceleration [-].
    back : control.TransferFunction
        Vehicle acceleration -> seat back acceleration [-].

    Both must be continuous, SISO, proper, stable and of unit DC gain (checked on creation).
    """

    attachment: control.TransferFunction
    back: control.TransferFunction

    def __post_init__(self):
        for label in _POINTS:
            _check_point_tf(f"SeatModel.{label}", getattr(self, label))

    @classmethod
    def unity(cls) -> SeatModel:
        """Both points move exactly with the vehicle mass (rigid seat)."""
        return cls(attachment=control.tf([1.0], [1.0]), back=control.tf([1.0], [1.0]))

    @classmethod
    def default(cls) -> SeatModel:
        """Rigid attachment, backrest as a second-order low-pass at 7 Hz, zeta = 0.3.

        The attachment is unity: the floor under the seat rails is taken as rigid with the
        body, and the chapter's model gives the acceleration of the vehicle mass.

        The backrest's fore-aft resonance (occupant's torso on the backrest frame and foam)
        is an **assumption**: Genta & Morello give no seat data. 6-8 Hz with a damping ratio
        near 0.3 is a common order of magnitude for a car seat backrest loaded by an
        occupant; replace it with a measured seat transmissibility when one is available.
        """
        return cls(
            attachment=control.tf([1.0], [1.0]),
            back=second_order_lowpass(DEFAULT_BACK_FREQUENCY_HZ, DEFAULT_BACK_DAMPING_RATIO),
        )

    @classmethod
    def from_mapping(cls, d: Mapping, source: str | Path | None,
                     field_prefix: str = "") -> SeatModel:
        """Build a seat model from a TOML-style table.

        ``{attachment = {type = "unity"}, back = {type = "second_order", frequency_hz = 7.0,
        damping_ratio = 0.3}}``. A point that is left out takes its value from
        :meth:`default`. Types: ``"unity"`` (no other keys) and ``"second_order"``
        (``frequency_hz`` [Hz] > 0 and ``damping_ratio`` [-] > 0, both required).

        Parameters
        ----------
        d : Mapping
            The table.
        source : str or Path or None
            File the table came from, for error messages.
        field_prefix : str
            Dotted path of the table in its file (e.g. ``"seat"``), prefixed to field names
            in error messages.

        Raises
        ------
        InputFileError
            Unknown key or type, missing or invalid parameter.
        """
        def field(*parts: str) -> str:
            return ".".join(p for p in (field_prefix, *parts) if p)

        if not isinstance(d, Mapping):
            raise InputFileError(source, field(), f"expected a table, got {type(d).__name__}")
        for key in d:
            if key not in _POINTS:
                raise InputFileError(source, field(str(key)), unknown_key_reason(str(key), _POINTS))
        defaults = cls.default()
        tfs = {}
        for point in _POINTS:
            if point not in d:
                tfs[point] = getattr(defaults, point)
                continue
            tfs[point] = _point_from_mapping(d[point], source, field(point))
        return cls(**tfs)


def _point_from_mapping(d, source, where: str) -> control.TransferFunction:
    if not isinstance(d, Mapping):
        raise InputFileError(source, where, f"expected a table, got {type(d).__name__}")
    if "type" not in d:
        raise InputFileError(source, f"{where}.type",
                             f"missing; expected one of {', '.join(sorted(_TYPE_KEYS))}")
    kind = d["type"]
    if kind not in _TYPE_KEYS:
        raise InputFileError(source, f"{where}.type",
                             f"unknown type {kind!r} (allowed: {', '.join(sorted(_TYPE_KEYS))})")
    allowed = _TYPE_KEYS[kind] | {"type"}
    for key in d:
        if key not in allowed:
            raise InputFileError(source, f"{where}.{key}", unknown_key_reason(str(key), allowed))
    if kind == "unity":
        return control.tf([1.0], [1.0])
    values = {}
    for key in sorted(_TYPE_KEYS[kind]):
        if key not in d:
            raise InputFileError(source, f"{where}.{key}", f"missing (required for type {kind!r})")
        value = d[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or value <= 0:
            raise InputFileError(source, f"{where}.{key}",
                                 f"must be a positive finite number, got {value!r}")
        values[key] = float(value)
    return second_order_lowpass(values["frequency_hz"], values["damping_ratio"])


def _filter_from_rest(tf: control.TransferFunction, t: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Response of ``tf`` to ``u`` starting in the steady state of the constant input u[0].

    The state equation is discretised exactly for an input that is linear between samples
    (first-order hold, the matrix exponential of the augmented system: what
    ``scipy.signal.lsim(..., interp=True)`` integrates, at a fraction of its cost), so the
    only approximation is that interpolation of the input. With unit DC gain the steady state
    for u[0] gives the output u[0].
    """
    gain, b, a, zi = _foh_filter(tf, float(t[1] - t[0]))
    if b is None:
        return gain * u
    y, _ = scipy.signal.lfilter(b, a, u, zi=zi * u[0])
    return np.asarray(y, dtype=float)


def _foh_filter(tf: control.TransferFunction, dt: float):
    """``(gain, b, a, zi)`` of ``tf`` discretised (first-order hold) at ``dt`` [s], with the
    steady state ``zi`` of ``lfilter`` for a unit input; ``(D, None, None, None)`` for a static
    gain. Cached per transfer function and step: a study scores thousands of runs with the same
    seat model, and building the state space (python-control) cost 1.4 ms a run."""
    key = (tuple(np.ravel(tf.num[0][0])), tuple(np.ravel(tf.den[0][0])), dt)
    cached = _FOH_CACHE.get(key)
    if cached is None:
        ss = control.ss(tf)
        if ss.nstates == 0:
            cached = (np.asarray(ss.D, dtype=float).item(), None, None, None)
        else:
            a, b, c, d = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
            ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, c, d), dt, method="foh")
            num, den = scipy.signal.ss2tf(ad, bd, cd, dd)
            num, den = np.asarray(num[0], dtype=float), np.asarray(den, dtype=float)
            cached = (None, num, den, scipy.signal.lfilter_zi(num, den))
        _FOH_CACHE[key] = cached
    return cached


_FOH_CACHE: dict = {}


def seat_accelerations(t_s, vehicle_accel_mps2, model: SeatModel) -> tuple[np.ndarray, np.ndarray]:
    """Seat attachment and seat back accelerations [m/s^2] (Genta & Morello Fig. 31.1).

    ``a_attachment = G_attachment(s) a_vehicle``, ``a_back = G_back(s) a_vehicle``, each
    filtered from the steady state of the initial vehicle acceleration (output equals input
    at ``t_s[0]``), input linearly interpolated between samples.

    Parameters
    ----------
    t_s : array_like
        Uniform time vector [s].
    vehicle_accel_mps2 : array_like
        Longitudinal acceleration of the vehicle mass [m/s^2] at ``t_s``.
    model : SeatModel
        Transfer functions to the two seat points.

    Returns
    -------
    attachment, back : numpy.ndarray
        Accelerations [m/s^2] at ``t_s``.

    Raises
    ------
    SimulationError
        Non-uniform or mismatched record, or ``model`` not a SeatModel.
    """
    if not isinstance(model, SeatModel):
        raise SimulationError(f"model must be a SeatModel, got {type(model).__name__}")
    check_uniform_sampling(t_s, vehicle_acceleration=vehicle_accel_mps2)
    t = np.asarray(t_s, dtype=float)
    u = np.asarray(vehicle_accel_mps2, dtype=float)
    return _filter_from_rest(model.attachment, t, u), _filter_from_rest(model.back, t, u)
