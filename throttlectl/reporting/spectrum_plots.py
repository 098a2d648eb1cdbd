"""The report's seat-acceleration spectrum: each strategy's tip-in, ISO 2631-1 Wd weighted.

Small multiples as the time histories (:func:`throttlectl.reporting.report_figures.groups`): one
row per group of at most :data:`~throttlectl.reporting.report_figures.MAX_SERIES` strategies,
``none`` grey and densely dotted in every row, the others colours and line styles of
:func:`~throttlectl.reporting.report_figures.series_styles`; the first mode marked by a vertical
line in every row. The top row draws the weighting factor |Wd(j 2 pi f)| that every spectrum
below has been multiplied by (:mod:`throttlectl.reporting.spectrum`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from throttlectl.reporting.labels import label, name_of
from throttlectl.reporting.report_figures import (LINESTYLES, MAX_SERIES, _figure, groups,
                                                  series_styles)

F_MAX_HZ = 12.5
"""Upper end of the frequency axis [Hz]: twice the shuffle mode of Example 31.1 (5.7 Hz); above
~10 Hz the tip-in's seat spectrum is more than :data:`DECADES` below its peak on the bundled
plants (the seat model and Wd both fall there)."""
DECADES = 3.0
"""Amplitude axis: from the largest amplitude down this many decades."""


def weighting_factor(name: str, frequency_hz: np.ndarray) -> np.ndarray:
    """|W(j 2 pi f)| of the ISO 2631-1 weighting ``name`` (the analogue W(s), Annex A)."""
    from throttlectl.evaluation.comfort import weighting

    w = weighting(name)
    return np.abs(np.asarray(w(2j * np.pi * np.asarray(frequency_hz))).ravel())


def plot_seat_spectra(spectra: dict, names: Sequence[str], first_mode_hz: float | None,
                      path: str | Path, weighting: str = "Wd") -> Path:
    """Draw the spectra (``{name: Spectrum}``, a missing name skipped) into ``path`` (PNG).

    Parameters
    ----------
    spectra : dict
        :class:`~throttlectl.reporting.spectrum.Spectrum` per strategy name.
    names : sequence of str
        Order of the strategies (``none`` is the reference of every row).
    first_mode_hz : float or None
        Damped frequency of the design (first) mode [Hz], marked in every panel.
    weighting : str
        The weighting the spectra were computed with (drawn in the top row).
    """
    from matplotlib.ticker import FuncFormatter, NullFormatter

    path = Path(path)
    present = [n for n in names if spectra.get(n) is not None]
    rows = groups(present)
    fig, ctx = _figure((11.0, 1.9 + 2.5 * len(rows)))
    try:
        axes = fig.subplots(len(rows) + 1, 1, sharex=True, squeeze=False,
                            height_ratios=[0.55] + [1.0] * len(rows))[:, 0]
        f = np.linspace(0.05, F_MAX_HZ, 500)
        axes[0].plot(f, weighting_factor(weighting, f), color="0.2", lw=1.4,
                     label=f"ISO 2631-1 {weighting}")
        axes[0].set_ylabel(f"|{weighting}| [-]")
        axes[0].set_title(f"Weighting applied to every spectrum below (ISO 2631-1 {weighting}, "
                          "seat surface, fore-aft)")
        axes[0].legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
        top = max(float(np.max(spectra[n].amplitude_mps2)) for n in present) if present else 1.0
        for ax, group in zip(axes[1:], rows):
            others = iter(series_styles(MAX_SERIES - 1))
            for name in group:
                s = spectra[name]
                keep = s.frequency_hz <= F_MAX_HZ
                if name == "none":  # the reference: grey, the one line style no other uses
                    kw = dict(color="0.45", linestyle=LINESTYLES[MAX_SERIES - 1], lw=1.4)
                else:
                    style = next(others)
                    kw = dict(color=style["color"], linestyle=style["linestyle"], lw=1.3)
                ax.semilogy(s.frequency_hz[keep], s.amplitude_mps2[keep], label=name, **kw)
            ax.set_ylim(top * 10.0 ** -DECADES, top * 2.0)
            # plain numbers: the style turns mathtext off, so matplotlib's 10^k labels would
            # print as TeX source
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
            ax.yaxis.set_minor_formatter(NullFormatter())
            ax.set_ylabel(f"{weighting}-weighted amplitude [m/s²]")
            ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
        if first_mode_hz is not None:
            for k, ax in enumerate(axes):
                ax.axvline(first_mode_hz, color="k", lw=0.8, alpha=0.7)
                if k == 0:
                    ax.annotate(f"first mode {first_mode_hz:.2f} Hz", (first_mode_hz, 1.0),
                                xycoords=("data", "axes fraction"), xytext=(4, -10),
                                textcoords="offset points", fontsize=8, va="top")
        axes[-1].set_xlabel(label("frequency_hz"))
        axes[-1].set_xlim(0.0, F_MAX_HZ)
        fig.suptitle(f"{name_of('seat_accel_mps2')}, tip-in: {weighting}-weighted amplitude "
                     "spectrum", fontsize=10)
        fig.savefig(path)
    finally:
        ctx.__exit__(None, None, None)
    return path
