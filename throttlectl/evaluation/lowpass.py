"""The measurement low-pass of Genta & Morello Fig. 31.1, and the peak jerk read through it.

The shape scores (:mod:`throttlectl.evaluation.shape`) and the response time are computed on the
seat acceleration low-passed at 25 Hz, the filtering Genta & Morello apply to the measurements of
Fig. 31.1. The low-pass also removes the ~55 Hz ringing of the driveline models, which is not what
the occupant perceives as shuffle.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.signal

from throttlectl.errors import SimulationError
from throttlectl.evaluation.comfort import check_uniform_sampling

__all__ = ["FIG31_CUTOFF_HZ", "LOOKAHEAD_GUARD_S", "lowpass_fig31", "peak_jerk"]

#: Cut-off of the measurement low-pass of Genta & Morello Fig. 31.1 [Hz].
FIG31_CUTOFF_HZ = 25.0
#: Butterworth order per pass; filtfilt doubles the effective order.
_LOWPASS_ORDER = 4
#: Part of a phase, before the next event, left out of the extremum search [s]. The
#: zero-phase low-pass answers the next event up to this much ahead of it (pre-ringing of
#: a few mm/s^2, seen as a spurious extremum); its slowest pole pair decays as
#: exp(-2 pi fc sin(pi/8) t), i.e. to < 1 % within 2/fc.
LOOKAHEAD_GUARD_S = 2.0 / FIG31_CUTOFF_HZ


@functools.lru_cache(maxsize=16)
def _butter_sos(cutoff_hz: float, fs: float) -> np.ndarray:
    return scipy.signal.butter(_LOWPASS_ORDER, cutoff_hz, btype="low", fs=fs, output="sos")


def lowpass_fig31(t_s, accel_mps2, cutoff_hz: float = FIG31_CUTOFF_HZ) -> np.ndarray:
    """Acceleration low-passed as in Genta & Morello Fig. 31.1 [m/s^2].

    4th-order Butterworth at ``cutoff_hz`` applied forwards and backwards
    (``scipy.signal.sosfiltfilt``, odd extension of 4/fc at each end). Zero phase, so peak
    times and the response time are not shifted by filter delay; the magnitude response is the
    Butterworth's squared, ``1 / (1 + (f/fc)^8)``: -6 dB at ``fc``, -55 dB at 55 Hz for
    fc = 25 Hz, and at most 1.1e-4 relative below 8 Hz where shuffle lies.

    Raises
    ------
    SimulationError
        Bad record, cut-off not below the Nyquist frequency, or record too short to pad.
    """
    dt = check_uniform_sampling(t_s, acceleration=accel_mps2)
    fs = 1.0 / dt
    if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < 0.5 * fs):
        raise SimulationError(
            f"low-pass cut-off {cutoff_hz!r} Hz must lie between 0 and the Nyquist frequency "
            f"{0.5 * fs:.6g} Hz"
        )
    sos = _butter_sos(cutoff_hz, fs)
    a = np.asarray(accel_mps2, dtype=float)
    # scipy's default pad (15 samples) leaves the start-up transient of the initial
    # condition (which matches level, not slope) inside the record; 4/fc of odd extension
    # lets it decay to < 1e-4 (slowest pole pair: exp(-2 pi fc sin(pi/8) t)).
    padlen = int(math.ceil(4.0 / cutoff_hz * fs))
    if a.size <= padlen:
        raise SimulationError(
            f"record of {a.size} samples is too short to low-pass (need > {padlen})"
        )
    return scipy.signal.sosfiltfilt(sos, a, padlen=padlen)


def peak_jerk(t_s, accel_mps2) -> float:
    """Peak jerk max |da/dt| [m/s^3] of the 25 Hz low-passed acceleration.

    Derivative by second-order central differences (``numpy.gradient``) of
    :func:`lowpass_fig31`; differentiating the unfiltered signal would score the driveline's
    55 Hz ringing and numerical noise rather than the perceived jerk.
    """
    dt = check_uniform_sampling(t_s, acceleration=accel_mps2)
    return float(np.max(np.abs(np.gradient(lowpass_fig31(t_s, accel_mps2), dt))))
