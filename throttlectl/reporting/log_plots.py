"""Measured against modelled: the overlay figure of ``throttlectl check`` and ``throttlectl fit``.

Three panels on the log's time base: engine and wheel speed (wheel reduced to the engine shaft)
[rpm], vehicle acceleration [m/s^2], and the acceleration error (model - log) [m/s^2]; the log in
black, each model in its own colour, the pedal events as vertical lines. Drawn on
:class:`matplotlib.figure.Figure` (no pyplot, no ``matplotlib.use``).
"""

from __future__ import annotations

from pathlib import Path

from throttlectl.reporting.style import STYLE


def log_overlay_figure(log, models: dict, events: dict | None = None, title: str = ""):
    """The overlay as a Figure.

    Parameters
    ----------
    log : VehicleLog
    models : dict of label -> dict of signal -> ndarray
        Each model's signals on the log's time base
        (:func:`throttlectl.studies.log_check.on_log_base`).
    events : dict of str -> float, optional
        Pedal events [s], drawn as vertical lines.
    """
    import matplotlib
    from matplotlib.figure import Figure

    t = log.t_s
    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(8.0, 7.0), layout="constrained")
        speed, accel, error = fig.subplots(3, 1, sharex=True)
        colours = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
        for name, style in (("engine_speed_rpm", "-"), ("wheel_speed_rpm", ":")):
            if name in log.channels:
                label = name.replace("_speed_rpm", "")
                speed.plot(t, log.channels[name], "k" + style, lw=0.8, label=f"log {label}")
                for i, (model, signals) in enumerate(models.items()):
                    if name in signals:
                        speed.plot(t, signals[name], style, color=colours[i % 4], lw=1.0,
                                   label=f"{model} {label}")
        accel.plot(t, log.channels["vehicle_accel_mps2"], "k", lw=0.6, label="log")
        for i, (model, signals) in enumerate(models.items()):
            accel.plot(t, signals["vehicle_accel_mps2"], color=colours[i % 4], lw=1.0,
                       label=model)
            error.plot(t, signals["vehicle_accel_mps2"] - log.channels["vehicle_accel_mps2"],
                       color=colours[i % 4], lw=0.7, label=f"{model} - log")
        for ax in (speed, accel, error):
            for t_event in (events or {}).values():
                ax.axvline(t_event, color="grey", lw=0.6, ls="--")
            ax.legend(loc="best")
        speed.set_ylabel("speed [rpm]")
        accel.set_ylabel("vehicle accel. [m/s²]")
        error.set_ylabel("error [m/s²]")
        error.set_xlabel("time [s]")
        speed.set_title(title)
    return fig


def plot_log_overlay(log, models: dict, path: str | Path, events: dict | None = None,
                     title: str = "") -> Path:
    """:func:`log_overlay_figure` saved as PNG (into the command's atomic output folder);
    returns the path written."""
    path = Path(path)
    log_overlay_figure(log, models, events, title).savefig(path, format="png")
    return path
