"""The report's own figures: mode shapes, time histories as small multiples, filter Bode groups.

Every series has a distinct colour AND line style (:func:`series_styles`), and no panel holds
more than :data:`MAX_SERIES` series, so that a figure stays readable printed in grey and for a
reader who does not tell colours apart. Axis labels come from :mod:`throttlectl.reporting.labels`.
matplotlib's object API only (:class:`matplotlib.figure.Figure`; no pyplot, no ``matplotlib.use``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from throttlectl.reporting.labels import label
from throttlectl.reporting.style import LINESTYLES, MAX_SERIES, STYLE, series_styles

def groups(names: Sequence[str], reference: str | None = "none",
           size: int = MAX_SERIES) -> list[list[str]]:
    """Split ``names`` into groups of at most ``size``, the ``reference`` (if present) first in
    every group so that each panel can be read against it."""
    names = list(names)
    ref = [reference] if reference in names else []
    rest = [n for n in names if n not in ref]
    per = size - len(ref)
    if not rest:
        return [ref]
    return [ref + rest[i:i + per] for i in range(0, len(rest), per)]


def _figure(figsize):
    import matplotlib
    from matplotlib.figure import Figure

    ctx = matplotlib.rc_context(STYLE)
    ctx.__enter__()
    return Figure(figsize=figsize, layout="constrained"), ctx


def plot_time_histories(results: Sequence, names: Sequence[str], path: str | Path,
                        title: str = "") -> Path:
    """Small multiples: one row per group of strategies (:func:`groups`), columns engine torque
    and seat acceleration, at most :data:`MAX_SERIES` series per panel; ``none`` (in every
    row) grey and densely dotted, the others colours and line styles 0-4 of
    :func:`series_styles`."""
    path = Path(path)
    by_name = dict(zip(names, results))
    rows = groups(names)
    fig, ctx = _figure((11.0, 2.6 * len(rows) + 0.6))
    try:
        axes = np.atleast_2d(fig.subplots(len(rows), 2, sharex=True, squeeze=False))
        for r, group in enumerate(rows):
            others = iter(series_styles(MAX_SERIES - 1))
            for name in group:
                res = by_name[name]
                s, t = res.signals, res.t_s
                if name == "none":  # the reference: grey, the one line style no other uses
                    kw = dict(color="0.45", linestyle=LINESTYLES[MAX_SERIES - 1], lw=1.4)
                else:
                    style = next(others)
                    kw = dict(color=style["color"], linestyle=style["linestyle"], lw=1.3)
                axes[r, 0].plot(t, s["engine_torque_Nm"], label=name, **kw)
                if "seat_accel_mps2" in s:
                    axes[r, 1].plot(t, s["seat_accel_mps2"], label=name, **kw)
            axes[r, 0].set_ylabel(label("engine_torque_Nm"))
            axes[r, 1].set_ylabel(label("seat_accel_mps2"))
            axes[r, 1].legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel(label("time_s"))
        end = settled_time_s(results)
        if end is not None:
            axes[0, 0].set_xlim(results[0].t_s[0], end)
        if title:
            fig.suptitle(title)
        fig.savefig(path)
    finally:
        ctx.__exit__(None, None, None)
    return path


def settled_time_s(results, fraction: float = 0.01, margin_s: float = 0.5) -> float | None:
    """The time after which every run's seat acceleration stays within ``fraction`` of its
    range from its final value, plus ``margin_s`` [s] (None without seat signals): the window
    a time history is drawn over, so that the events fill the panel."""
    ends = []
    for res in results:
        a = res.signals.get("seat_accel_mps2")
        if a is None or len(a) < 2:
            continue
        a = np.asarray(a, dtype=float)
        span = float(np.nanmax(a) - np.nanmin(a)) or 1.0
        away = np.flatnonzero(np.abs(a - a[-1]) > fraction * span)
        ends.append(res.t_s[away[-1]] if away.size else res.t_s[0])
    if not ends:
        return None
    return min(float(max(ends)) + margin_s, float(results[0].t_s[-1]))


def plot_mode_shapes(analysis, path: str | Path, max_modes: int = 4) -> Path:
    """Mode shapes of the oscillatory modes (lowest first, at most ``max_modes``): the modulus of
    each node's angle amplitude (largest 1) with the sign of its phase relative to the largest
    (in phase +, in opposition -), node by node along the driveline. The design (shuffle) mode
    is drawn bold and marked in the legend."""
    path = Path(path)
    design = analysis.shuffle_mode
    modes = [m for m in analysis.modes if m.oscillatory and not m.rigid_body and m.shape]
    modes = sorted(modes, key=lambda m: m.damped_frequency_hz)[:max_modes]
    fig, ctx = _figure((9.0, 4.0))
    try:
        ax = fig.subplots()
        nodes = list(modes[0].shape) if modes else []
        x = np.arange(len(nodes))
        for m, style in zip(modes, series_styles(len(modes))):
            ref = max(m.shape.values(), key=abs)
            y = [abs(v) * (1.0 if math.cos(np.angle(v) - np.angle(ref)) >= 0 else -1.0)
                 for v in (m.shape[n] for n in nodes)]
            mark = " (design mode)" if m is design else ""
            ax.plot(x, y, color=style["color"], linestyle=style["linestyle"],
                    marker=style["marker"], lw=2.6 if m is design else 1.2,
                    label=f"{m.damped_frequency_hz:.2f} Hz, ζ = {m.damping_ratio:.3f}{mark}")
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_xticks(x, [n.replace("_", " ") for n in nodes], rotation=25, ha="right")
        ax.set_ylabel("angle amplitude (largest = 1) [-]")
        ax.set_title("Mode shapes: node angles along the driveline (sign: phase vs the largest)")
        ax.legend(loc="best", fontsize=8)
        fig.savefig(path)
    finally:
        ctx.__exit__(None, None, None)
    return path
