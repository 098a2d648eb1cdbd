"""The figure of a robustness study (:mod:`throttlectl.studies.robustness`).

Left: the comfort score of every run, per strategy (box plot with the runs on top; unhealthy runs
as black crosses). Right: the same score against the parameter that moves it most (largest
Spearman ``|rho|`` over the strategies), one colour per strategy. matplotlib's object API only
(:class:`matplotlib.figure.Figure`, the Agg canvas on save; no pyplot, no ``matplotlib.use``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from throttlectl.reporting.style import STYLE
from throttlectl.reporting.style import series_styles


def most_sensitive_parameter(results) -> str | None:
    """The parameter with the largest ``|spearman_rho|`` over every strategy's ranking."""
    best, best_rho = None, -1.0
    for entry in results:
        for s in entry["sensitivity"]:
            rho = s.get("spearman_rho")
            if rho is not None and abs(rho) > best_rho:
                best, best_rho = s["parameter"], abs(rho)
    return best


def plot_robustness(study, path: str | Path) -> Path:
    """Draw the study's figure (module docstring) to ``path``; returns the path."""
    import matplotlib
    from matplotlib.figure import Figure

    path = Path(path)
    comfort = study.metadata.get("comfort", "")
    controllers = [r["controller"] for r in study.results]
    parameter = most_sensitive_parameter(study.results)
    from throttlectl.reporting.labels import label

    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(11.0, 4.5), layout="constrained")
        ax_box, ax_sc = fig.subplots(1, 2)
        data, rng = [], np.random.default_rng(0)  # jitter of the strip only, seeded
        labelled = False
        for k, c in enumerate(controllers):
            runs = [r for r in study.runs if r["controller"] == c]
            y = np.array([_value(r["scores"].get(comfort)) for r in runs])
            ok = np.isfinite(y)
            data.append(y[ok])
            x = k + 1 + rng.uniform(-0.15, 0.15, y.size)
            healthy = np.array([r["healthy"] for r in runs], dtype=bool)
            ax_box.plot(x[ok & healthy], y[ok & healthy], ".",
                        color=series_styles(len(controllers))[k]["color"], alpha=0.6)
            bad = ok & ~healthy
            if bad.any():
                ax_box.plot(x[bad], y[bad], "x", color="black",
                            label=None if labelled else "unhealthy run")
                labelled = True
            if parameter is not None:
                px = np.array([r["parameters"][parameter] for r in runs], dtype=float)
                st = series_styles(len(controllers))[k]  # colour and marker both distinct
                ax_sc.plot(px[ok], y[ok], linestyle="none", marker=st["marker"],
                           color=st["color"], label=c, alpha=0.7, markersize=4)
        ax_box.boxplot([d if d.size else [np.nan] for d in data], showfliers=False)
        ax_box.set_xticks(range(1, len(controllers) + 1), controllers, rotation=20)
        ax_box.set_ylabel(label(comfort))
        ax_box.set_title(f"over {study.metadata.get('samples', '?')} varied plants")
        if ax_box.get_legend_handles_labels()[0]:
            ax_box.legend(loc="best")
        if parameter is not None:
            ax_sc.set_xlabel(label(parameter))
            ax_sc.set_title(f"against the most influential parameter ({parameter})")
            ax_sc.legend(loc="best")
        else:
            ax_sc.set_title("no parameter moves the score")
        ax_sc.set_ylabel(label(comfort))
        fig.savefig(path)
    return path


def _value(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")
