"""Amplitude spectrum of a seat acceleration over one pedal event, ISO 2631-1 weighted.

The report's spectrum figure (:mod:`throttlectl.reporting.spectrum_plots`) draws, for each
strategy, where the energy of the tip-in's seat acceleration lies in frequency. Computed as:

1. the whole record weighted with ISO 2631-1 ``Wd`` (seat surface, fore-aft;
   :func:`throttlectl.evaluation.comfort.weighted_signal`): the weighting's 0.4 Hz high-pass
   needs the history before the event, so the record is weighted first and cut afterwards;
2. the event's window ``start_s <= t < stop_s`` cut out, its straight-line trend removed (the
   step to the new acceleration level is not a vibration) and a Hann window applied;
3. the single-sided amplitude spectrum, amplitude-corrected for the window::

       A(f_k) = 2 |sum_n w_n x_n exp(-j 2 pi k n / N_fft)| / sum_n w_n     [m/s²]

   so that a sine of amplitude ``a`` that fills the window reads ``a`` at its frequency. The
   window is zero-padded to ``pad`` times its length: this interpolates the curve (the peak is
   read within 1/(2 pad) of a bin) but does not sharpen it; the resolution stays 1/T [Hz].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from throttlectl.errors import SimulationError


@dataclass(frozen=True)
class Spectrum:
    """One amplitude spectrum.

    Attributes
    ----------
    frequency_hz : numpy.ndarray
        Frequencies [Hz], 0 to the Nyquist frequency.
    amplitude_mps2 : numpy.ndarray
        Window-corrected amplitude [m/s²] at each frequency.
    resolution_hz : float
        1/T of the analysed window [Hz]: peaks closer than this are not resolved.
    weighting : str or None
        The ISO 2631-1 weighting applied before the transform (``"Wd"``), or None.
    """

    frequency_hz: np.ndarray
    amplitude_mps2: np.ndarray
    resolution_hz: float
    weighting: str | None

    def peak(self, low_hz: float = 0.0, high_hz: float = np.inf) -> tuple[float, float]:
        """``(frequency [Hz], amplitude [m/s²])`` of the largest amplitude in ``[low, high]``."""
        band = (self.frequency_hz >= low_hz) & (self.frequency_hz <= high_hz)
        if not band.any():
            raise SimulationError(f"no spectral line between {low_hz:g} and {high_hz:g} Hz")
        k = np.flatnonzero(band)[np.argmax(self.amplitude_mps2[band])]
        return float(self.frequency_hz[k]), float(self.amplitude_mps2[k])


def event_spectrum(t_s, accel_mps2, start_s: float, stop_s: float | None = None,
                   weighting: str | None = "Wd", pad: int = 8) -> Spectrum:
    """Amplitude spectrum of ``accel_mps2`` over ``start_s <= t < stop_s`` (module docstring).

    Parameters
    ----------
    t_s : array_like
        Uniform time vector [s] (at least 400 Hz with a weighting, see ``weighted_signal``).
    accel_mps2 : array_like
        Acceleration [m/s²] at ``t_s``.
    start_s, stop_s : float
        The window [s]; ``stop_s`` None: to the end of the record.
    weighting : str or None
        ISO 2631-1 weighting applied to the whole record first (``"Wd"``, ``"Wc"``, ``"Wk"``),
        or None for the unweighted acceleration.
    pad : int
        Zero-padding factor (>= 1) of the transform.

    Raises
    ------
    SimulationError
        Non-uniform time or non-finite samples (``check_uniform_sampling``), a window of fewer than 16 samples, ``pad < 1``, or what
        ``weighted_signal`` rejects.
    """
    from throttlectl.evaluation.comfort import check_uniform_sampling, weighted_signal

    t = np.asarray(t_s, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    dt = check_uniform_sampling(t, acceleration=a)
    if not (isinstance(pad, int) and pad >= 1):
        raise SimulationError(f"pad must be an integer >= 1, found {pad!r}")
    x = weighted_signal(t, a, weighting) if weighting else a
    stop = t[-1] + dt if stop_s is None else stop_s
    inside = (t >= start_s - 1e-9 * dt) & (t < stop - 1e-9 * dt)
    n = int(inside.sum())
    if n < 16:
        raise SimulationError(f"the window {start_s:g} to {stop:g} s holds {n} samples; "
                              "need at least 16 for a spectrum")
    seg = scipy.signal.detrend(x[inside], type="linear")
    w = np.hanning(n)
    n_fft = int(2 ** np.ceil(np.log2(n * pad)))
    amp = 2.0 * np.abs(np.fft.rfft(seg * w, n_fft)) / w.sum()
    amp[0] /= 2.0  # the DC line is not doubled in a single-sided spectrum
    return Spectrum(np.fft.rfftfreq(n_fft, dt), amp, 1.0 / (n * dt), weighting)


def tip_in_spectrum(result, weighting: str | None = "Wd", pad: int = 8) -> Spectrum | None:
    """The seat acceleration's spectrum over a run's tip-in (to its tip-out, else to the end);
    None when the run has no tip-in event, no seat signal or a non-finite one (unhealthy)."""
    t_in = result.events.get("tip_in")
    a = result.signals.get("seat_accel_mps2")
    if t_in is None or a is None or not np.all(np.isfinite(a)):
        return None
    return event_spectrum(result.t_s, a, t_in, result.events.get("tip_out"), weighting, pad)
