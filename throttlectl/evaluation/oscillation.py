"""Frequency and damping of a logged or modelled shuffle: a damped-sinusoid least-squares fit.

After a tip-in or tip-out the vehicle acceleration settles towards its new level while the
driveline's first mode rings down. Over a window ``t0 <= t < t1`` the fit is

    a(t) = c0 + c1 tau + exp(-sigma tau) (A cos(omega_d tau) + B sin(omega_d tau)),  tau = t - t0

with ``c0, c1`` (level and a slow drift: the road load, the air path's tail), ``A, B`` linear and
``sigma`` [1/s], ``omega_d`` [rad/s] nonlinear. The linear coefficients are eliminated (variable
projection: for given ``sigma, omega_d`` they are the linear least-squares solution), and
``scipy.optimize.least_squares`` minimises the remaining residual over ``(sigma, omega_d)`` from
the largest peak of the window's zero-padded spectrum and a few damping ratios. Then

    f_d = omega_d / (2 pi),   omega_n = sqrt(sigma^2 + omega_d^2),   zeta = sigma / omega_n.

The window (:func:`shuffle_window`) starts at the first extremum of the acceleration in the
event's direction (the torque rise is then mostly over: before it the response is the air path's
ramp, not the free ring-down) and lasts :data:`WINDOW_S` or to the next event. The same window
applied to a log and to the model's replay of it makes the two estimates comparable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

__all__ = ["DampedSinusoid", "WINDOW_S", "fit_damped_sinusoid", "shuffle_window"]

WINDOW_S = 1.2
"""Longest fit window after an event [s]: about six periods of the 4-6 Hz shuffle."""
PEAK_SEARCH_S = 0.6
"""The first extremum after the event is searched this long [s]."""


@dataclass(frozen=True)
class DampedSinusoid:
    """A fitted ring-down (module docstring).

    Attributes
    ----------
    frequency_hz : float
        Damped frequency f_d [Hz].
    damping_ratio : float
        zeta = sigma / omega_n [-].
    natural_frequency_hz : float
        omega_n / (2 pi) [Hz].
    amplitude : float
        sqrt(A^2 + B^2) at the window's start [unit of the signal].
    residual_rms : float
        r.m.s. of the fit's residual [unit of the signal].
    window_s : (float, float)
        The fitted window [s].
    """

    frequency_hz: float
    damping_ratio: float
    natural_frequency_hz: float
    amplitude: float
    residual_rms: float
    window_s: tuple

    def to_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio,
                "natural_frequency_hz": self.natural_frequency_hz, "amplitude": self.amplitude,
                "residual_rms": self.residual_rms, "window_s": list(self.window_s)}


def _basis(tau: np.ndarray, sigma: float, omega: float) -> np.ndarray:
    decay = np.exp(-sigma * tau)
    return np.column_stack([np.ones_like(tau), tau, decay * np.cos(omega * tau),
                            decay * np.sin(omega * tau)])


def _projected_residual(theta, tau, y):
    basis = _basis(tau, theta[0], theta[1])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return basis @ coef - y


def fit_damped_sinusoid(t_s, y, window_s: tuple | None = None,
                        band_hz: tuple = (0.5, 30.0)) -> DampedSinusoid:
    """Fit ``c0 + c1 tau + exp(-sigma tau)(A cos + B sin)(omega_d tau)`` to ``y`` (module docstring).

    Parameters
    ----------
    t_s, y : array_like
        Uniform time [s] and the signal (an acceleration [m/s^2]).
    window_s : (t0, t1), optional
        The samples fitted, ``t0 <= t < t1`` [s]; default all.
    band_hz : (low, high)
        Where the spectral start value of ``f_d`` is searched [Hz].

    Returns
    -------
    DampedSinusoid

    Raises
    ------
    ValueError
        Fewer than 8 samples in the window.
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    if window_s is not None:
        keep = (t >= window_s[0] - 1e-12) & (t < window_s[1] - 1e-12)
        t, y = t[keep], y[keep]
    if t.size < 8:
        raise ValueError(f"a damped-sinusoid fit needs at least 8 samples, found {t.size}")
    tau = t - t[0]
    step = float(t[1] - t[0])
    detrended = y - np.polyval(np.polyfit(tau, y, 1), tau)
    n_fft = 16 * int(2 ** math.ceil(math.log2(t.size)))
    spectrum = np.abs(np.fft.rfft(detrended * np.hanning(t.size), n_fft))
    freqs = np.fft.rfftfreq(n_fft, step)
    band = (freqs >= band_hz[0]) & (freqs <= min(band_hz[1], 0.45 / step))
    omega0 = 2 * math.pi * float(freqs[band][np.argmax(spectrum[band])])
    best = None
    for zeta in (0.02, 0.1, 0.3):  # a few starts: the cost has local minima in sigma
        sigma0 = zeta * omega0
        sol = scipy.optimize.least_squares(
            _projected_residual, [sigma0, omega0], args=(tau, y),
            bounds=([-0.5 * omega0, 0.3 * omega0], [5.0 * omega0, 3.0 * omega0]),
            x_scale=[omega0, omega0], xtol=1e-12, ftol=1e-12, gtol=1e-12)
        if best is None or sol.cost < best.cost:
            best = sol
    sigma, omega = (float(v) for v in best.x)
    basis = _basis(tau, sigma, omega)
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    omega_n = math.hypot(sigma, omega)
    return DampedSinusoid(frequency_hz=omega / (2 * math.pi), damping_ratio=sigma / omega_n,
                          natural_frequency_hz=omega_n / (2 * math.pi),
                          amplitude=float(math.hypot(coef[2], coef[3])),
                          residual_rms=float(np.sqrt(np.mean((basis @ coef - y) ** 2))),
                          window_s=(float(t[0]), float(t[-1] + step)))


def shuffle_window(t_s, accel_mps2, t_event_s: float, direction: float,
                   t_stop_s: float | None = None) -> tuple[float, float]:
    """The fit window after an event: from the first extremum of ``direction * a`` within
    :data:`PEAK_SEARCH_S` of the event, for :data:`WINDOW_S` or to ``t_stop_s`` [s].

    ``direction``: +1 after a tip-in (the first maximum), -1 after a tip-out.
    """
    t = np.asarray(t_s, dtype=float)
    a = direction * np.asarray(accel_mps2, dtype=float)
    end = t[-1] + (t[1] - t[0])
    stop = min(end, t_stop_s if t_stop_s is not None else end)
    search = (t >= t_event_s) & (t < min(t_event_s + PEAK_SEARCH_S, stop))
    if not search.any():
        raise ValueError(f"no samples after the event at {t_event_s:g} s")
    start = float(t[search][np.argmax(a[search])])
    return start, min(start + WINDOW_S, stop)
