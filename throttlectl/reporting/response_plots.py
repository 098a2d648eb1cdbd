"""Bode plots of engine torque / pedal demand -> vehicle and seat acceleration, with and without
each filter (:func:`throttlectl.evaluation.responses.acceleration_responses`).

matplotlib is imported only when a plot is drawn, through :class:`matplotlib.figure.Figure`
(no pyplot, no global state, the Agg canvas on save; no ``matplotlib.use``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def acceleration_bode_figure(responses: dict, title: str = ""):
    """A Figure with magnitude and phase of the vehicle (left) and seat (right) responses.

    Parameters
    ----------
    responses : dict
        ``{"vehicle": [FrequencyResponse, ...], "seat": [...]}``.
    title : str
    """
    from matplotlib.figure import Figure  # no pyplot: no global state, Agg canvas on save

    from throttlectl.reporting.style import series_styles

    fig = Figure(figsize=(12.0, 7.0), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    for col, (key, label) in enumerate((("vehicle", "vehicle acceleration"),
                                        ("seat", "seat acceleration"))):
        ax_mag, ax_ph = axes[0, col], axes[1, col]
        styles = series_styles(len(responses[key]))
        for k, r in enumerate(responses[key]):
            # colour and line style both distinct; the engine torque's own response black dashed
            kw = (dict(color="k", linestyle="--") if k == 0 else
                  dict(color=styles[k - 1]["color"], linestyle=styles[k - 1]["linestyle"]))
            db = 20.0 * np.log10(np.maximum(r.magnitude, 1e-12))
            ax_mag.semilogx(r.frequency_hz, db, lw=1.3, label=r.label, **kw)
            ax_ph.semilogx(r.frequency_hz, r.phase_deg, lw=1.3, **kw)
        ax_mag.set_title(f"-> {label}")
        ax_mag.set_ylabel("magnitude [dB re 1 (m/s²)/(N m)]")
        ax_ph.set_ylabel("phase [deg]")
        ax_ph.set_xlabel("frequency [Hz]")
        for ax in (ax_mag, ax_ph):
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def save_acceleration_bode(responses: dict, path: str | Path, title: str = "") -> Path:
    """Draw :func:`acceleration_bode_figure` into ``path`` (PNG)."""
    path = Path(path)
    acceleration_bode_figure(responses, title).savefig(path, dpi=110)
    return path
