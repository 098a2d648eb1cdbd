"""Filter families with one tuned parameter, and the evaluation of one design of a family.

A :class:`Family` turns a value of its parameter (and the plant's first mode) into a controller
definition; :class:`DesignEvaluator` runs that definition as a
:class:`~throttlectl.studies.case.Case` through :func:`throttlectl.studies.pipeline.run_case`
and keeps every evaluated :class:`TuningPoint`. Used by :mod:`throttlectl.studies.tuning` (a
constrained optimum) and :mod:`throttlectl.studies.pareto` (fronts).

The default search interval of each family is derived from the plant's design mode
(:meth:`Family.bounds`; ``f_n``, ``zeta`` its natural frequency and damping ratio, ``f_N`` the
Nyquist frequency of the ECU sample time):

* ``lowpass1`` - ``cutoff_hz`` [Hz], first-order low-pass cutoff; ``min(0.2, f_n / 10)`` ..
  ``max(20, 3 f_n)`` Hz, at most ``0.9 f_N``; log scan.
* ``butterworth`` - ``cutoff_hz`` [Hz]; ``order`` fixed (option, default 2); bounds as lowpass1.
* ``notch`` - ``pole_damping`` [-], the width zeta_p; centre and zero damping from the mode
  (zeros on the mode's poles); ``max(0.05, zeta / 0.95)`` .. 3, log. The notch's depth at its
  centre is ``zeta / zeta_p``: its poles must be more damped than its zeros, and a notch less
  than 5 % deep is no filter at all.
* ``zv``, ``zvd``, ``ei`` - ``frequency_scale`` [-], design frequency / the mode's natural
  frequency, damping from the mode (``ei``: option ``vtol``, default 0.05); 0.7 .. 1.3, the top
  at most ``0.9 f_N / f_n`` (the design frequency below the Nyquist frequency); linear.
* ``ei_vtol`` - ``vtol`` [-], the EI shaper's tolerable residual vibration, designed on the
  mode; 0.01 .. 0.2, log.

On Example 31.1 (5.67 Hz, zeta 0.047, 10 ms ECU) these are 0.2 .. 20 Hz, 0.05 .. 3 and 0.7 ..
1.3. Bounds given by the user are kept, and checked against the plant the same way
(:func:`check_bounds`): a notch width at or below the mode's damping, or a shaper frequency
above the Nyquist frequency, is an error naming the family, the bound and the mode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from throttlectl.errors import SimulationError
from throttlectl.io.provenance import json_number
from throttlectl.studies import pipeline
from throttlectl.studies.case import Case

RESPONSE_KEY = "response_time_s"
COMFORT_KEYS = ("residual_wd_rms_mps2", "residual_vdv_mps175", "residual_wd_rms_tip_out_mps2",
                "residual_vdv_tip_out_mps175", "residual_wc_rms_mps2",
                "residual_wc_rms_tip_out_mps2", "p2p_seat_accel_mps2", "iso_wd_rms_mps2",
                "p2p_seat_accel_tip_out_mps2", "p2p_seat_back_mps2", "vdv_mps175", "mtvv_mps2")
"""Score keys accepted as the comfort measure (lower is better)."""
DEFAULT_COMFORT = "residual_wd_rms_mps2"
"""The default objective of ``tune``, ``pareto`` and ``schedule``: the Wd r.m.s. of the seat's
deviation from the rigid-car reference after the tip-in (:mod:`throttlectl.evaluation.residual`),
continuous in every design parameter and penalising shuffle and lag alike."""

NOTCH_MAX_DEPTH = 0.95
"""Shallowest notch searched: centre gain ``zeta / zeta_p`` at most this (pole damping at least
``zeta / 0.95``)."""
NYQUIST_FRACTION = 0.9
"""Highest design or cutoff frequency searched, as a fraction of the Nyquist frequency."""


@dataclass(frozen=True)
class Family:
    """A filter family with one tuned parameter.

    Attributes
    ----------
    name : str
        Family name (``lowpass1``, ``notch``, ...).
    type : str
        Controller ``type`` it builds (see ``controllers/README.md``).
    parameter : str
        Name of the tuned parameter.
    unit : str
    base_bounds : (float, float)
        Search interval before the plant is known (:meth:`bounds` derives the default from the
        design mode).
    log : bool
        Scan and refine in the logarithm of the parameter.
    options : dict
        Fixed, user-settable options and their defaults (``order``, ``vtol``).
    needs_mode : bool
        Designed from the plant's first mode.
    """

    name: str
    type: str
    parameter: str
    unit: str
    base_bounds: tuple[float, float]
    log: bool
    options: Mapping[str, Any] = field(default_factory=dict)
    needs_mode: bool = True
    description: str = ""

    def bounds(self, mode: Any = None, options: Mapping[str, Any] | None = None
               ) -> tuple[float, float]:
        """The default search interval on a plant whose design mode is ``mode`` (see the module
        docstring); :attr:`base_bounds` if ``mode`` is None.

        Parameters
        ----------
        mode : Mode or None
            The design mode (``natural_frequency_hz`` [Hz], ``damping_ratio`` [-]).
        options : dict, optional
            The family's options; ``sample_time_s`` [s] sets the Nyquist frequency (default
            :data:`throttlectl.strategies.filters.DEFAULT_SAMPLE_TIME_S`).
        """
        lo, hi = self.base_bounds
        if mode is None:
            return lo, hi
        f_n, zeta = float(mode.natural_frequency_hz), float(mode.damping_ratio)
        f_top = NYQUIST_FRACTION * _nyquist_hz(options)
        if self.type in ("lowpass1", "butterworth"):
            lo, hi = min(lo, f_n / 10.0), max(hi, 3.0 * f_n)
            hi = min(hi, f_top)
            lo = min(lo, hi / 100.0)
        elif self.type == "notch":
            lo = max(lo, zeta / NOTCH_MAX_DEPTH)
            hi = max(hi, 2.0 * lo)
        elif self.parameter == "frequency_scale":
            hi = min(hi, f_top / f_n)
            if hi <= lo:
                raise SimulationError(
                    f"family {self.name!r}: the design mode ({f_n:.4g} Hz) lies within "
                    f"{lo:g}x of the Nyquist frequency {f_top / NYQUIST_FRACTION:.4g} Hz of the "
                    "ECU sample time; choose a shorter sample_time_s")
        return lo, hi

    def check_bounds(self, bounds: tuple[float, float], mode: Any,
                     options: Mapping[str, Any] | None = None) -> None:
        """Raise a :class:`SimulationError` if user-given ``bounds`` contradict the plant: a
        notch width at or below the design mode's damping ratio (the notch would amplify), a
        shaper design frequency at or above the Nyquist frequency."""
        if mode is None:
            return
        lo, hi = bounds
        f_n, zeta = float(mode.natural_frequency_hz), float(mode.damping_ratio)
        where = f"the {f_n:.4g} Hz design mode"
        if self.type == "notch" and lo <= zeta:
            raise SimulationError(
                f"family {self.name!r}: pole_damping bounds ({lo:g}, {hi:g}) must lie above "
                f"the damping ratio {zeta:.6g} of {where} (the notch's zeros sit on its poles; "
                f"a pole damping at or below it is no notch); the default here is "
                f"({self.bounds(mode, options)[0]:.4g}, {self.bounds(mode, options)[1]:.4g})")
        if self.parameter == "frequency_scale":
            f_nyq = _nyquist_hz(options)
            if hi * f_n >= f_nyq:
                raise SimulationError(
                    f"family {self.name!r}: frequency_scale bound {hi:g} puts the design "
                    f"frequency {hi * f_n:.4g} Hz of {where} at or above the Nyquist frequency "
                    f"{f_nyq:.4g} Hz of the ECU sample time")

    def table(self, value: float, first_mode: Any, options: Mapping[str, Any]) -> dict:
        """The controller definition (for :func:`~throttlectl.strategies.controller_file.load_controller_dict`)
        with the tuned parameter at ``value`` and every "auto" resolved to a number."""
        opts = {**self.options, **options}
        x = float(value)
        if self.type in ("lowpass1", "butterworth"):
            params: dict[str, Any] = {"cutoff_hz": x}
            if self.type == "butterworth":
                params["order"] = opts["order"]
        else:
            f_n = float(first_mode.natural_frequency_hz)
            zeta = float(first_mode.damping_ratio)
            if self.type == "notch":
                params = {"frequency_hz": f_n, "damping_ratio": zeta, "pole_damping": x}
            elif self.parameter == "vtol":
                params = {"frequency_hz": f_n, "damping_ratio": zeta, "vtol": x}
            else:
                params = {"frequency_hz": x * f_n, "damping_ratio": zeta}
                if self.type == "ei":
                    params["vtol"] = opts["vtol"]
        table = {"type": self.type, "parameters": params}
        if opts.get("sample_time_s") is not None:
            table["sample_time_s"] = opts["sample_time_s"]
        return table


FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("lowpass1", "lowpass1", "cutoff_hz", "Hz", (0.2, 20.0), True, {}, False,
           "first-order low-pass, cutoff tuned"),
    Family("butterworth", "butterworth", "cutoff_hz", "Hz", (0.2, 20.0), True, {"order": 2},
           False, "Butterworth low-pass of fixed order (option order, default 2), cutoff tuned"),
    Family("notch", "notch", "pole_damping", "-", (0.05, 3.0), True, {}, True,
           "notch centred on the first mode, zeros on its poles; width (pole damping) tuned"),
    Family("zv", "zv", "frequency_scale", "-", (0.7, 1.3), False, {}, True,
           "ZV shaper; design frequency = scale x mode natural frequency"),
    Family("zvd", "zvd", "frequency_scale", "-", (0.7, 1.3), False, {}, True,
           "ZVD shaper; design frequency = scale x mode natural frequency"),
    Family("ei", "ei", "frequency_scale", "-", (0.7, 1.3), False, {"vtol": 0.05}, True,
           "EI shaper (option vtol, default 0.05); design frequency = scale x mode frequency"),
    Family("ei_vtol", "ei", "vtol", "-", (0.01, 0.2), True, {}, True,
           "EI shaper on the mode; tolerable residual vibration vtol tuned"),
)}
COMMON_OPTIONS = ("sample_time_s",)


def _nyquist_hz(options: Mapping[str, Any] | None) -> float:
    from throttlectl.strategies.filters import DEFAULT_SAMPLE_TIME_S

    ts = (options or {}).get("sample_time_s")
    return 0.5 / float(DEFAULT_SAMPLE_TIME_S if ts is None else ts)


def get_family(name: str) -> Family:
    """A family by name, or a :class:`SimulationError` listing the known ones."""
    if isinstance(name, Family):
        return name
    if name not in FAMILIES:
        import difflib

        close = difflib.get_close_matches(str(name), FAMILIES, n=2)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise SimulationError(f"unknown filter family {name!r}{hint} "
                              f"(known: {', '.join(FAMILIES)})")
    return FAMILIES[name]


def check_options(family: Family, options: Mapping[str, Any] | None) -> dict:
    options = dict(options or {})
    allowed = (*family.options, *COMMON_OPTIONS)
    for key in options:
        if key not in allowed:
            raise SimulationError(f"family {family.name!r}: unknown option {key!r} "
                                  f"(allowed: {', '.join(allowed) or 'none'})")
    return options


def check_bounds(family: Family, bounds, mode: Any = None,
                 options: Mapping[str, Any] | None = None) -> tuple[float, float]:
    """The search interval: the family's default on the plant whose design mode is ``mode``
    (:meth:`Family.bounds`) if ``bounds`` is None, else ``bounds`` checked (two numbers,
    ``0 < low < high``, and consistent with the plant: :meth:`Family.check_bounds`)."""
    if bounds is None:
        return family.bounds(mode, options)
    lo, hi = bounds
    try:
        lo, hi = float(lo), float(hi)
    except (TypeError, ValueError):
        raise SimulationError(f"family {family.name!r}: bounds must be two numbers, "
                              f"got {bounds!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
        raise SimulationError(f"family {family.name!r}: {family.parameter} bounds must satisfy "
                              f"0 < low < high, got ({lo:g}, {hi:g})")
    family.check_bounds((lo, hi), mode, options)
    return lo, hi


def check_comfort(comfort: str) -> str:
    if comfort not in COMFORT_KEYS:
        raise SimulationError(f"unknown comfort score {comfort!r} "
                              f"(choose from: {', '.join(COMFORT_KEYS)})")
    return comfort


@dataclass(frozen=True)
class TuningPoint:
    """One evaluated design.

    Attributes
    ----------
    parameter : float
        Value of the tuned parameter.
    comfort, response_time_s : float
        The comfort score and the 90 % response time [s] of the run (NaN if undefined).
    stage : str
        ``scan``, ``boundary`` (root find on the constraint), ``refine`` (bounded minimiser)
        or ``constraint-min`` (search for the constraint's minimum when the scan is infeasible).
    scores : dict
        Every score of the run.
    """

    parameter: float
    comfort: float
    response_time_s: float
    stage: str
    scores: Mapping[str, float] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        return {"parameter": self.parameter, "comfort": json_number(self.comfort),
                "response_time_s": json_number(self.response_time_s), "stage": self.stage}


class DesignEvaluator:
    """Runs designs of one family on one plant, operating point and manoeuvre, with a cache.

    Each design is a :class:`~throttlectl.studies.case.Case` whose strategy is the family's
    definition at the parameter value, run through :func:`throttlectl.studies.pipeline.run_case`.

    Parameters
    ----------
    plant : str, Path, PlantSpec, Plant or simulation plant
        See :attr:`~throttlectl.studies.case.Case.plant`; designs use its linear plant.
    family : Family
    manoeuvre, settings
        See :class:`~throttlectl.studies.case.Case`.
    comfort : str
        The comfort score key.
    options : dict
        The family's fixed options.
    gear, engine_speed_rpm, linear
        See :class:`~throttlectl.studies.case.Case`.
    """

    def __init__(self, plant, family: Family, manoeuvre, settings, comfort: str,
                 options: Mapping[str, Any], *, gear: int | None = None,
                 engine_speed_rpm: float | None = None, linear: bool = False):
        from throttlectl.sim.manoeuvres import get_manoeuvre

        self.point = pipeline.plant_point(plant, gear, engine_speed_rpm, linear)
        self.case = Case(plant, gear, engine_speed_rpm, None, get_manoeuvre(manoeuvre), settings,
                         linear, label=f"<tuning {family.name}>")
        self.family = family
        self.manoeuvre = self.case.manoeuvre
        self.comfort = comfort
        self.options = dict(options)
        self.first_mode = self.point.first_mode
        if family.needs_mode and self.first_mode is None:
            raise SimulationError(f"{getattr(self.point.design, 'name', 'plant')}: no oscillatory "
                                  f"first mode, which the {family.name!r} family is designed on")
        self.cache: dict[float, TuningPoint] = {}
        self.points: list[TuningPoint] = []

    def table(self, x: float) -> dict:
        return self.family.table(x, self.first_mode, self.options)

    def __call__(self, x: float, stage: str) -> TuningPoint:
        x = float(x)
        if x in self.cache:
            return self.cache[x]
        scores = pipeline.run_case(replace(self.case, strategy=self.table(x))).scores
        for key in (self.comfort, RESPONSE_KEY):
            if key not in scores:
                raise SimulationError(f"manoeuvre {self.manoeuvre.name!r} gives no {key!r} score "
                                      "(a tip-in is needed)")
        pt = TuningPoint(x, float(scores[self.comfort]), float(scores[RESPONSE_KEY]), stage,
                         dict(scores))
        self.cache[x] = pt
        self.points.append(pt)
        return pt

    # coordinates: u = log(x) for log families
    def to_u(self, x: float) -> float:
        return math.log(x) if self.family.log else x

    def to_x(self, u: float) -> float:
        return math.exp(u) if self.family.log else u

    def grid(self, bounds: tuple[float, float], n: int) -> np.ndarray:
        lo, hi = bounds
        if self.family.log:
            return np.geomspace(lo, hi, n)
        return np.linspace(lo, hi, n)

    def metadata(self) -> dict:
        from throttlectl.io.provenance import package_versions

        design, simulated = self.point.design, self.point.simulated
        spec = self.point.spec
        omega = getattr(design, "engine_speed_radps", None)
        return {
            "plant": getattr(design, "name", ""),
            "plant_file": getattr(spec, "path", None),
            "plant_file_sha256": getattr(simulated, "file_hash", getattr(spec, "file_hash", "")),
            "plant_model": type(simulated).__name__,
            "gear": getattr(design, "gear", None),
            "engine_speed_rpm": None if omega is None else omega * 30.0 / math.pi,
            "first_mode": None if self.first_mode is None else {
                "natural_frequency_hz": self.first_mode.natural_frequency_hz,
                "damped_frequency_hz": self.first_mode.damped_frequency_hz,
                "damping_ratio": self.first_mode.damping_ratio,
                **{k: self.first_mode.to_dict()[k] for k in (
                    "residue", "step_amplitude_mps2_per_Nm") if hasattr(self.first_mode,
                                                                        "to_dict")}},
            "manoeuvre": self.manoeuvre.name,
            "manoeuvre_parameters": dict(self.manoeuvre.parameters),
            "versions": package_versions(),
        }


def bad(v: float) -> float:
    """A score as a cost: non-finite (a response that never reaches 90 %) is infinitely bad."""
    return math.inf if not math.isfinite(v) else v


