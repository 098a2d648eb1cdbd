"""Side-by-side comparison of strategies on one manoeuvre: ranked table and plots.

One :class:`~throttlectl.studies.case.Case` per strategy, all on the same plant, operating point,
manoeuvre and settings, run through :func:`throttlectl.studies.pipeline.run_case`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from throttlectl.errors import SimulationError, ThrottlectlError
from throttlectl.evaluation.scores import format_score
from throttlectl.io.atomic import atomic_directory
from throttlectl.io.provenance import json_numbers
from throttlectl.io.tables import rows_to_csv
from throttlectl.studies import pipeline, ranking
from throttlectl.studies.case import Case

DEFAULT_RANK_KEY = "residual_wd_rms_mps2"
"""The residual vibration (continuous, never a floor): the comfort objective of every study
(:data:`throttlectl.studies.families.DEFAULT_COMFORT`)."""
TABLE_KEYS = ("p2p_seat_accel_mps2", "p2p_seat_accel_tip_out_mps2", "residual_wd_rms_mps2",
              "residual_wd_rms_tip_out_mps2", "iso_wd_rms_mps2",
              "vdv_mps175", "peak_jerk_mps3", "overshoot", "response_time_s")


@dataclass
class Comparison:
    """Results of several strategies on the same plant and manoeuvre.

    Attributes
    ----------
    names : list of str
        Controller names, in the order given.
    results : list of CaseResult
    rank_key : str
        Score the table is ranked by (ascending: lower is better).
    skipped : list of (str, str)
        Strategies left out because they cannot be designed on this plant, with the reason
        (only with ``compare(..., skip_unusable=True)``).
    """

    names: list[str]
    results: list
    rank_key: str = DEFAULT_RANK_KEY
    metadata: dict = field(default_factory=dict)
    skipped: list[tuple[str, str]] = field(default_factory=list)

    def ranked(self) -> list[tuple[str, object]]:
        """(name, result) pairs, best first: healthy runs before unhealthy ones (an unhealthy
        run is never ranked best), each group by :attr:`rank_key`, undefined scores last
        (:func:`throttlectl.studies.ranking.sort_key`)."""
        return sorted(zip(self.names, self.results),
                      key=lambda item: ranking.sort_key(item[1], self.rank_key))

    def best(self):
        """The best healthy ``(name, result)`` with a defined score, or None."""
        return ranking.best(zip(self.names, self.results), self.rank_key)

    def rows(self) -> list[dict]:
        """One dict per strategy, ranked: ``controller``, ``rank``, ``healthy``, every score key,
        ``health`` (``{"healthy", "problems", "checks"}``), ``torque_path_mismatch``,
        ``design_torque_path``, ``simulated_torque_path`` and the strategy's ``diagnostics`` (a
        dict of its own; nan -> None)."""
        rows = []
        for i, (name, res) in enumerate(self.ranked(), 1):
            meta = res.result.metadata
            rows.append({"controller": name, "rank": i, "healthy": res.healthy,
                         **json_numbers(res.scores),
                         "scores_below_resolution": list(getattr(res.scores, "below_resolution",
                                                                 [])),
                         "health": res.health.to_dict() if res.health is not None else None,
                         "torque_path_mismatch": res.torque_path_mismatch,
                         "design_torque_path": meta.get("design_torque_path"),
                         "simulated_torque_path": meta.get("simulated_torque_path"),
                         "diagnostics": json_numbers(res.diagnostics)})
        return rows

    def to_json(self) -> dict:
        return {"rank_key": self.rank_key, "results": self.rows(), "metadata": self.metadata}

    def table(self) -> str:
        """The ranked table as text: a mark column (:data:`~throttlectl.studies.ranking.
        UNHEALTHY_MARK` unhealthy, :data:`~throttlectl.studies.ranking.MISMATCH_MARK` designed
        on another torque path), a health column, the scores; below it one line per unhealthy
        strategy saying why and one per mismatched strategy naming both torque paths."""
        keys = [self.rank_key] + [k for k in TABLE_KEYS if k != self.rank_key]
        ranked = self.ranked()
        width = max(10, *(len(n) for n in self.names))
        labels = {n: ranking.health_label(r) for n, r in ranked}
        hwidth = max(6, *(len(v) for v in labels.values()))
        head = (f"{'#':>2}     {'controller':<{width}}  {'health':<{hwidth}}  "
                + "  ".join(f"{_short(k):>12}" for k in keys))
        lines = [head]
        for i, (name, res) in enumerate(ranked, 1):
            cells = "  ".join(f"{format_score(k, res.scores.get(k)):>12}" for k in keys)
            lines.append(f"{i:>2}  {ranking.marks(res):<2} {name:<{width}}  "
                         f"{labels[name]:<{hwidth}}  {cells}")
        legend = f"(ranked by {self.rank_key}"
        if any(not r.healthy for r in self.results):
            legend += f", unhealthy runs ({ranking.UNHEALTHY_MARK}) last"
        lines.append(f"{legend}; {UNITS_LINE})")
        lines += ranking.notes(ranked)
        return "\n".join(lines)

    def to_csv(self) -> str:
        """The ranked rows, the diagnostics as columns of their own after the scores; ``health``
        as its one-line summary, the torque paths as one line each; the header is the union of
        every row's keys (strategies report different diagnostics)."""
        flat = []
        for row in self.rows():
            out = {k: v for k, v in row.items() if k not in ("diagnostics",)}
            health = row["health"]
            out["health"] = ("ok" if health is None or health["healthy"]
                             else "; ".join(health["problems"]))
            out["design_torque_path"] = ranking.describe_torque_path(row["design_torque_path"])
            out["simulated_torque_path"] = ranking.describe_torque_path(
                row["simulated_torque_path"])
            flat.append({**out, **row["diagnostics"]})
        return rows_to_csv(flat)

    def save(self, out_dir: str | Path) -> Path:
        """``comparison.json``, ``comparison.csv``, ``overlay.png`` and ``comfort_vs_response.png``
        (plus each run's time series), written atomically."""
        from throttlectl.reporting.plots import plot_comparison, plot_tradeoff

        with atomic_directory(out_dir) as tmp:
            (tmp / "comparison.json").write_text(json.dumps(self.to_json(), indent=2,
                                                            allow_nan=False) + "\n")
            (tmp / "comparison.csv").write_text(self.to_csv())
            plot_comparison(self.results, tmp / "overlay.png", self.names)
            plot_tradeoff({n: [(r.scores.get("response_time_s", math.nan),
                                r.scores.get(self.rank_key, math.nan))]
                           for n, r in zip(self.names, self.results)},
                          tmp / "comfort_vs_response.png", self.rank_key)
            for stem, res in zip(timeseries_stems(self.names), self.results):
                (tmp / f"timeseries_{stem}.csv").write_text(res.to_csv())
        return Path(out_dir)


def timeseries_stems(names: Sequence[str]) -> list[str]:
    """A file-name stem per strategy, distinct even where two names sanitise alike
    (``x/zv.toml`` and ``x_zv.toml`` both give ``x_zv_toml``: the second becomes ``x_zv_toml_2``)."""
    stems: list[str] = []
    for name in names:
        base = "".join(c if c.isalnum() or c in "-_" else "_" for c in name) or "strategy"
        stem, k = base, 2
        while stem in stems:
            stem, k = f"{base}_{k}", k + 1
        stems.append(stem)
    return stems


def compare(plant, controllers: Sequence, manoeuvre="ex31_1", settings=None,
            rank_key: str = DEFAULT_RANK_KEY, *, gear: int | None = None,
            engine_speed_rpm: float | None = None, linear: bool = False, design_plant=None,
            skip_unusable: bool = False) -> Comparison:
    """Run each controller on the same plant, operating point and manoeuvre.

    Parameters
    ----------
    plant : str, Path, PlantSpec, Plant or simulation plant
        See :attr:`throttlectl.studies.case.Case.plant` (a file with ``[nonlinear]`` runs the
        truth plant unless ``linear``).
    controllers : sequence
        Controller files or bundled names (or definitions / strategies, see
        :attr:`~throttlectl.studies.case.Case.strategy`).
    gear, engine_speed_rpm, linear, design_plant
        See :class:`~throttlectl.studies.case.Case`.
    skip_unusable : bool
        Leave out, and list in :attr:`Comparison.skipped`, the strategies that cannot be designed
        on this plant (else their error is raised, before anything runs).
    """
    from throttlectl.evaluation.scores import SCORE_KEYS

    if not controllers:
        raise SimulationError("no controllers to compare")
    names = [str(c) for c in controllers]
    if len(set(names)) != len(names):
        raise SimulationError(f"a controller is listed twice: {', '.join(names)}")
    if rank_key not in SCORE_KEYS:
        raise SimulationError(f"unknown score {rank_key!r} to rank by (scores: "
                              f"{', '.join(SCORE_KEYS)})")
    # Design every strategy before running any, so a bad name fails before work is done.
    prepared, usable, skipped = [], [], []
    for name, c in zip(names, controllers):
        case = Case(plant, gear, engine_speed_rpm, c, manoeuvre, settings, linear,
                    design_plant=design_plant, label=name)
        try:
            prepared.append(pipeline.prepare(case))
            usable.append(name)
        except ThrottlectlError as exc:
            if not skip_unusable:
                raise
            skipped.append((name, str(exc)))
    if not prepared:
        raise SimulationError("no controller can be designed on this plant: "
                              + "; ".join(f"{n}: {why}" for n, why in skipped))
    results = [pipeline.run_case(p) for p in prepared]
    meta = {k: results[0].metadata[k] for k in ("plant", "plant_file_sha256", "gear",
                                                "engine_speed_rpm", "manoeuvre", "versions")}
    return Comparison(usable, results, rank_key, meta, skipped)


SHORT = {"p2p_seat_accel_mps2": "p2p in", "p2p_seat_accel_tip_out_mps2": "p2p out",
         "residual_wd_rms_mps2": "resid in", "residual_wd_rms_tip_out_mps2": "resid out",
         "p2p_seat_back_mps2": "p2p back",
         "iso_wd_rms_mps2": "Wd rms", "iso_wc_rms_mps2": "Wc rms", "vdv_mps175": "VDV",
         "mtvv_mps2": "MTVV", "peak_jerk_mps3": "max jerk", "overshoot": "overshoot",
         "response_time_s": "t_resp [s]"}
UNITS_LINE = ("p2p, rms, resid (Wd r.m.s. of the residual vibration), MTVV in m/s^2; VDV in "
              "m/s^1.75; jerk in m/s^3; overshoot as a fraction; p2p '< 0.001': below resolution")


def _short(key: str) -> str:
    return SHORT.get(key, key)
