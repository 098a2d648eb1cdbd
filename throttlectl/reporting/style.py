"""The look of every figure: matplotlib settings, and the colours, line styles and markers that
keep the series of one panel apart (shared by :mod:`.plots` and the report's figures)."""

from __future__ import annotations

STYLE = {
    "figure.dpi": 100,
    "savefig.dpi": 110,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.fontsize": 8,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    # Plant, controller and manoeuvre names are the user's text, never TeX: "$\frac{a$" in a
    # plant name reached matplotlib's mathtext parser and ended the run in a ParseSyntaxException.
    # No label of ours uses mathtext (units are Unicode: m/s²), so it is off for every plot
    # drawn under this style (this module's, the studies' schedule and tuning plots).
    "text.parse_math": False,
}


MAX_SERIES = 6
"""Most series in one panel."""
COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")
"""Okabe-Ito colours (distinguishable with the common colour-vision deficiencies)."""
LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 1)))
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def series_styles(n: int) -> list[dict]:
    """``n`` matplotlib style dicts, colour and line style both distinct within each group of
    :data:`MAX_SERIES` (the i-th series: colour i, line style i, marker i)."""
    return [{"color": COLOURS[i % len(COLOURS)], "linestyle": LINESTYLES[i % len(LINESTYLES)],
             "marker": MARKERS[i % len(MARKERS)]} for i in range(n)]


__all__ = ["COLOURS", "LINESTYLES", "MARKERS", "MAX_SERIES", "STYLE", "series_styles"]
