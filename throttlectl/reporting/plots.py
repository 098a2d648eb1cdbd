"""Plots with one consistent style: units on every axis, legends naming the strategy."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from throttlectl.reporting.style import STYLE, series_styles


class _Figures:
    """The few pyplot calls these plots make, on matplotlib's object API: no pyplot, so no
    backend selection (library code never calls ``matplotlib.use``) and no global figure
    registry to leak figures into; ``Figure.savefig`` renders with the Agg canvas."""

    @staticmethod
    def rc_context(rc):
        import matplotlib

        return matplotlib.rc_context(rc)

    @staticmethod
    def subplots(*args, figsize=None, **kwargs):
        from matplotlib.figure import Figure

        fig = Figure(figsize=figsize)
        return fig, fig.subplots(*args, **kwargs)

    @staticmethod
    def get_cmap(name):
        import matplotlib

        return matplotlib.colormaps[name]

    @staticmethod
    def close(fig):
        """Nothing to release: the figure is not registered anywhere."""


def _pyplot() -> type[_Figures]:
    return _Figures


def plot_result(result, path: str | Path) -> Path:
    """Fig. 31.10-style plot of one run: speeds reduced to the engine shaft, torques, vehicle and
    seat accelerations."""
    return plot_comparison([result], path, [result.metadata.get("strategy", "")])


def plot_comparison(results: Sequence, path: str | Path, labels: Sequence[str]) -> Path:
    """Overlay of several runs on the same manoeuvre: engine speed, engine torque and seat
    acceleration per strategy (a single run also shows wheel and vehicle speeds, the driver's
    demand, the vehicle and the seat-back accelerations)."""
    plt = _pyplot()
    path = Path(path)
    single = len(results) == 1
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(4 if single else 3, 1, figsize=(8, 9 if single else 7.5),
                                 sharex=True)
        for res, label in zip(results, labels, strict=True):
            s, t = res.signals, res.t_s
            line = axes[0].plot(t, s["engine_speed_rpm"], label="engine" if single else label)
            color = line[0].get_color()
            axes[1].plot(t, s["engine_torque_Nm"], label=label or "engine torque", color=color)
            if "seat_accel_mps2" in s:
                axes[-1].plot(t, s["seat_accel_mps2"],
                              label="seat attachment" if single else label, color=color)
        if single:
            s, t = results[0].signals, results[0].t_s
            axes[0].plot(t, s["wheel_speed_rpm"], label="wheels (reduced)", lw=0.9)
            if "vehicle_speed_rpm" in s:
                axes[0].plot(t, s["vehicle_speed_rpm"], label="vehicle (reduced)", lw=0.9, ls="--")
            axes[1].plot(t, s["torque_demand_Nm"], label="driver demand", color="0.5", ls="--")
            if "vehicle_accel_mps2" in s:
                axes[2].plot(t, s["vehicle_accel_mps2"], label="vehicle", lw=0.9)
                axes[2].set_ylabel("vehicle accel. [m/s²]")
            if "seat_back_accel_mps2" in s:
                axes[3].plot(t, s["seat_back_accel_mps2"], label="seat back", lw=0.9, color="C3")
        axes[0].set_ylabel("speed [rpm]\n(engine shaft)")
        axes[1].set_ylabel("engine torque [N m]")
        axes[-1].set_ylabel("seat accel. [m/s²]")
        axes[-1].set_xlabel("time [s]")
        meta = results[0].metadata
        fig.suptitle(f"{meta.get('plant', '')}: {meta.get('manoeuvre', '')}, gear {meta.get('gear')}, "
                     f"{meta.get('engine_speed_rpm', 0):.0f} rpm")
        for ax in axes:
            if ax.lines:
                ax.legend(loc="best", ncol=2 if len(ax.lines) > 4 else 1)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)
    return path


def plot_tradeoff(points: dict, path: str | Path, comfort_key: str,
                  fronts: dict | None = None) -> Path:
    """Comfort versus response time: one marker (or a Pareto curve) per strategy family.

    Parameters
    ----------
    points : dict of str -> list of (response_time_s, comfort)
    comfort_key : str
        Name of the comfort score on the y axis.
    fronts : dict of str -> list of (response_time_s, comfort), optional
        Pareto fronts drawn as lines.
    """
    from throttlectl.reporting.labels import label

    plt = _pyplot()
    path = Path(path)
    styles = series_styles(len(points))
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(9.5, 5.0))
        for (name, pts), st in zip(points.items(), styles):
            pts = [(x, y) for x, y in pts if x is not None and y is not None]
            xs, ys = zip(*pts) if pts else ((), ())
            # colour and marker both distinct (series_styles): 15 strategies stay apart
            line = ax.plot(xs, ys, linestyle="none", marker=st["marker"], color=st["color"],
                           markersize=7 if len(pts) == 1 else 4, label=name, alpha=0.85)
            if fronts and name in fronts and fronts[name]:
                fx, fy = zip(*sorted(fronts[name]))
                ax.plot(fx, fy, linestyle=st["linestyle"], color=line[0].get_color(), lw=1.2)
        ys = [y for pts in points.values() for _, y in pts if y is not None and y == y]
        if ys and max(ys) > 100 * max(min(y for y in ys if y > 0) if any(y > 0 for y in ys)
                                      else max(ys), 1e-12):
            # Designs span decades of comfort: a log scale (linear near zero) shows them all.
            ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_xlabel(label("response_time_s"))
        ax.set_ylabel(label(comfort_key))
        ax.set_title("Comfort versus responsiveness (lower left is better)")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)
    return path


def plot_sweep_heatmaps(rows: Sequence[dict], score: str, path: str | Path) -> Path:
    """One gear x engine-speed heat map of ``score`` per controller, on a common colour scale.

    A cell whose run is unhealthy (a row with ``healthy`` false) is hatched and its value
    prefixed with an 'x' (the colour scale is set by the healthy cells, so that a limit cycle
    does not wash out the others); a cell whose strategy was designed on another torque path
    (``torque_path_mismatch``) is marked '≠'. The legend below the maps says so.
    """
    from throttlectl.evaluation.scores import format_score

    import numpy as np
    from matplotlib.patches import Rectangle

    plt = _pyplot()
    path = Path(path)
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    gears = sorted({r["gear"] for r in rows})
    rpms = sorted({r["engine_speed_rpm"] for r in rows})
    grids, sick, odd = {}, {}, {}
    for c in controllers:
        grid = np.full((len(gears), len(rpms)), np.nan)
        bad = np.zeros(grid.shape, bool)
        mism = np.zeros(grid.shape, bool)
        for r in rows:
            if r["controller"] == c:
                ij = gears.index(r["gear"]), rpms.index(r["engine_speed_rpm"])
                v = r.get(score)
                grid[ij] = np.nan if v is None else v
                bad[ij] = not r.get("healthy", True)
                mism[ij] = bool(r.get("torque_path_mismatch", False))
        grids[c], sick[c], odd[c] = grid, bad, mism
    values = np.concatenate([g[~sick[c]].ravel() for c, g in grids.items()])
    finite = values[np.isfinite(values)]
    if not finite.size:  # every run unhealthy: scale on what there is
        values = np.concatenate([g.ravel() for g in grids.values()])
        finite = values[np.isfinite(values)]
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    any_sick = any(b.any() for b in sick.values())
    any_odd = any(m.any() for m in odd.values())
    with plt.rc_context(STYLE):
        from matplotlib.colors import LogNorm, Normalize

        # Scores spanning decades (a residual of 0.3 beside 0.0003): a log colour scale, so that
        # one bad cell does not paint every other one the same colour.
        log = vmin > 0 and vmax / vmin > 30
        norm = LogNorm(vmin, vmax) if log else Normalize(vmin, vmax)
        middle = math.sqrt(vmin * vmax) if log else (vmin + vmax) / 2
        ncol = min(3, len(controllers))  # wrap: cells wide enough for their numbers
        nrow = -(-len(controllers) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol + 1.2, 3.0 * nrow + 0.6),
                                 squeeze=False)
        fig.set_layout_engine("constrained")  # row titles clear of the row above's labels
        for ax in axes.ravel()[len(controllers):]:
            ax.set_visible(False)
        for ax, c in zip(axes.ravel(), controllers):
            # unhealthy and undefined cells: grey, off the colour scale
            cmap = plt.get_cmap("viridis").with_extremes(bad="0.88")
            im = ax.imshow(np.where(sick[c], np.nan, grids[c]), origin="lower", aspect="auto",
                           norm=norm, cmap=cmap)
            ax.set_xticks(range(len(rpms)), [f"{n:.0f}" for n in rpms])
            ax.set_yticks(range(len(gears)), [str(g) for g in gears])
            ax.set_xlabel("engine speed [rpm]")
            ax.set_ylabel("gear")
            ax.set_title(c)
            ax.grid(False)
            for i in range(len(gears)):
                for j in range(len(rpms)):
                    v = grids[c][i, j]
                    text = format_score(score, v, digits=3)
                    if sick[c][i, j]:
                        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False,
                                               hatch="xx", edgecolor="#d08080", lw=0))
                        text = "x " + text
                    if odd[c][i, j]:
                        text += " ≠"
                    dark = np.isfinite(v) and not sick[c][i, j] and v < middle
                    ax.text(j, i, text, ha="center", va="center", fontsize=10,
                            color="w" if dark else "k",
                            fontweight="bold" if sick[c][i, j] else "normal",
                            bbox=dict(boxstyle="round,pad=0.15", fc="0.88", ec="none")
                            if sick[c][i, j] else None)
        from throttlectl.reporting.labels import label

        bar = fig.colorbar(im, ax=axes.ravel().tolist(), label=label(score))
        if log:  # plain numbers (mathtext is off under STYLE: no "$10^{-2}$")
            from matplotlib.ticker import FuncFormatter, NullFormatter

            bar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
            bar.ax.yaxis.set_minor_formatter(NullFormatter())
        fig.suptitle(f"{label(score)} over gear and engine speed")
        legend = []
        if any_sick:
            legend.append("grey, hatched, 'x': unhealthy run (limit cycle, demand not delivered, "
                          "...; see the health column of sweep.csv), off the colour scale")
        if any_odd:
            legend.append("'≠': designed on another torque path than the one simulated")
        if legend:
            fig.text(0.01, -0.02, "\n".join(legend), fontsize=9, va="top", ha="left")
        fig.savefig(path, bbox_inches="tight")
        plt.close(fig)
    return path


def plot_tuning(result, family, path: str | Path) -> Path:
    """Comfort and response time against the tuned parameter: every run, the limit, the choice.

    ``result`` a :class:`~throttlectl.studies.tuning.TuningResult`, ``family`` its
    :class:`~throttlectl.studies.families.Family` (scale and unit of the axis).
    """
    plt = _pyplot()
    path = Path(path)
    pts = sorted(result.points, key=lambda p: p.parameter)
    fam = family
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(2, 1, figsize=(6.5, 6), sharex=True)
        for ax, key, label in ((axes[0], "comfort", f"{result.comfort_key} [m/s²]"),
                               (axes[1], "response_time_s", "response time [s]")):
            xs = [p.parameter for p in pts]
            ys = [getattr(p, key) for p in pts]
            ax.plot(xs, ys, ".-", lw=0.8, label="evaluated designs")
            chosen = result.comfort if key == "comfort" else result.response_time_s
            ax.plot([result.value], [chosen], "o", color="C3", label="tuned")
            limit_key = result.comfort_key if key == "comfort" else "response_time_s"
            if limit_key == result.constraint:
                ax.axhline(result.limit, color="0.4", ls="--", lw=1, label="limit")
            ax.set_ylabel(label)
            ax.legend(loc="best")
        if fam.log:
            axes[1].set_xscale("log")
        unit = "" if fam.unit == "-" else f" [{fam.unit}]"
        axes[1].set_xlabel(f"{result.family}: {result.parameter}{unit}")
        meta = result.metadata
        fig.suptitle(f"{meta.get('plant', '')} / {meta.get('manoeuvre', '')}\n"
                     f"min {result.objective} s.t. {result.constraint} <= {result.limit:.4g}")
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)
    return path


def plot_first_mode_map(fmap, path: str | Path) -> Path:
    """First-mode natural frequency and damping against engine speed, one line per gear."""
    plt = _pyplot()
    path = Path(path)
    with plt.rc_context(STYLE):
        fig, (ax_f, ax_z) = plt.subplots(2, 1, figsize=(6.5, 6), sharex=True)
        freq, zeta = fmap.array("natural_frequency_hz"), fmap.array("damping_ratio")
        for k, g in enumerate(fmap.gears):
            ax_f.plot(fmap.rpms, freq[k], "o-", label=f"gear {g}")
            ax_z.plot(fmap.rpms, zeta[k], "o-", label=f"gear {g}")
        ax_f.set_ylabel("first-mode natural frequency [Hz]")
        ax_z.set_ylabel("first-mode damping ratio [-]")
        ax_z.set_xlabel("engine speed [rpm]")
        ax_f.legend(loc="best", ncol=2)
        fig.suptitle(f"{fmap.plant}: first torsional mode vs gear and engine speed")
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)
    return path


def plot_fixed_vs_scheduled(comparison, path: str | Path) -> Path:
    """Grouped bars per gear (one panel per engine speed): none, fixed, scheduled."""
    plt = _pyplot()
    path = Path(path)
    rpms, gears = comparison.schedule.rpms, comparison.schedule.gears
    fixed = f"fixed (gear {comparison.nominal[0]})"
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, len(rpms), figsize=(3.2 * len(rpms) + 1, 4),
                                 sharey=True, squeeze=False)
        x = np.arange(len(gears))
        for ax, n in zip(axes[0], rpms):
            for off, (run, label, color) in zip((-0.27, 0.0, 0.27), (
                    ("none", "none", "0.6"), ("fixed", fixed, "C1"),
                    ("scheduled", "scheduled", "C0"))):
                ys = [getattr(comparison.case(g, n), run)[comparison.comfort_key] for g in gears]
                ax.bar(x + off, ys, width=0.27, label=label, color=color)
            ax.set_xticks(x, [str(g) for g in gears])
            ax.set_xlabel("gear")
            ax.set_title(f"{n:g} rpm")
        axes[0][0].set_ylabel(f"{comparison.comfort_key} [m/s²]")
        axes[0][0].legend(loc="best")
        fig.suptitle(f"{comparison.schedule.modes.plant}: fixed vs scheduled "
                     f"{comparison.schedule.family}, {comparison.manoeuvre}")
        fig.tight_layout()
        fig.savefig(path)
        plt.close(fig)
    return path
