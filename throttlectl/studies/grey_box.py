"""Grey-box fit of named plant-file parameters to a measured log (``throttlectl fit``).

The parameters ``p`` (names of :mod:`throttlectl.plant.variation`) are varied on the plant file
(:func:`~throttlectl.plant.variation.with_parameters`); for each trial the log's pedal is
replayed through the plant, linear or nonlinear (:func:`throttlectl.studies.log_check.replay_log`,
one :func:`~throttlectl.studies.pipeline.run_case`), and ``scipy.optimize.least_squares``
(trust-region reflective, within the bounds, forward-difference Jacobian) minimises

    r = [ (y_c,log(t_k) - y_c,model(t_k; p)) / sigma_c ]  over the signals c and the log's samples k

for ``c`` in ``engine_speed_rpm``, ``wheel_speed_rpm`` (reduced to the engine shaft) and
``vehicle_accel_mps2`` where the log has them. ``sigma_c`` is the channel's noise level estimated
from the log itself (:func:`noise_level`: the median absolute second difference, which the
smooth response hardly enters), so each channel counts by how precisely it was measured and ``r``
is dimensionless.

A fitted parameter may be a **tied group**, names joined by ``+``
(``clutch.stiffness_Nm_per_rad+nonlinear.elements.clutch.drive_stiffness_Nm_per_rad[1]``): one
value written to every member (their initial values must agree). That keeps the nonlinear
clutch damper's main drive stage and the linear element (the nonlinear plant's local model, which
designs are made on) the same stiffness.

The solver works on ``theta_i = p_i / s_i`` with ``s_i`` the initial value (the bound span when
that is 0), so that every parameter moves on a scale of 1. At the solution, with the Jacobian
``J = dr/dtheta``, ``m`` residuals and ``n`` parameters,

    s^2 = |r|^2 / (m - n),   cov(theta) = s^2 (J^T J)^-1,   std_i = s_i sqrt(cov_ii),
    corr_ij = cov_ij / sqrt(cov_ii cov_jj)

(the residuals are taken as independent: a model error that is not white makes these
optimistic). A parameter is flagged as not identifiable by this log when the singular value of
``J`` along it is below :data:`MIN_SINGULAR_RATIO` times the largest, its relative standard error
is above :data:`MAX_RELATIVE_STD`, a correlation exceeds :data:`MAX_CORRELATION` in magnitude, or
it ends on a bound.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from throttlectl.errors import PlantFileError

__all__ = ["FitParameter", "FitResult", "MAX_CORRELATION", "MAX_RELATIVE_STD",
           "MIN_SINGULAR_RATIO", "fit_parameters", "members", "noise_level", "parse_bounds"]

MIN_SINGULAR_RATIO = 1e-3
MAX_RELATIVE_STD = 0.25
MAX_CORRELATION = 0.95
DEFAULT_BOUND_FACTORS = (0.2, 5.0)
"""Default bounds, times the initial value (a parameter starting at 0 needs ``--bounds``)."""


def noise_level(values) -> float:
    """Noise standard deviation of a uniformly sampled channel: for white noise of variance
    ``s^2`` the second difference has variance ``6 s^2``, and its median absolute value is
    ``0.6745`` of its standard deviation; a response slow against the sample rate adds little.
    Floored at 1e-9 times the channel's scale (a noise-free channel)."""
    y = np.asarray(values, dtype=float)
    d2 = np.diff(y, 2)
    sigma = float(np.median(np.abs(d2 - np.median(d2)))) / 0.6745 / math.sqrt(6.0)
    return max(sigma, 1e-9 * max(float(np.max(np.abs(y))), 1.0))


@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter, in its own unit."""

    name: str
    initial: float
    fitted: float
    std_error: float
    low: float
    high: float
    identifiable: bool = True

    def to_dict(self) -> dict:
        return {"name": self.name, "initial": self.initial, "fitted": self.fitted,
                "std_error": self.std_error, "bounds": [self.low, self.high],
                "identifiable": self.identifiable}


@dataclass(eq=False)
class FitResult:
    """A finished fit (module docstring).

    Attributes
    ----------
    parameters : list of FitParameter
    correlation : ndarray
        Correlation matrix of the fitted parameters.
    singular_values : ndarray
        Of the Jacobian dr/dtheta, largest first.
    residual_rms : float
        r.m.s. of the normalised residual at the solution [-] (about 1 when the model explains
        the log down to its noise).
    residual_rms_initial : float
        The same at the initial values.
    noise : dict of str -> float
        ``sigma_c`` per fitted signal [its unit].
    warnings : list of str
    spec : PlantSpec
        The plant with the fitted values.
    nfev : int
        Replays made by the solver (the Jacobian's included).
    elapsed_s : float
    message : str
        The solver's.
    """

    parameters: list
    correlation: np.ndarray
    singular_values: np.ndarray
    residual_rms: float
    residual_rms_initial: float
    noise: dict
    warnings: list
    spec: object
    nfev: int
    elapsed_s: float
    message: str = ""
    linear: bool = False
    signals: tuple = field(default=())
    window_s: tuple | None = None

    def to_dict(self) -> dict:
        return {"parameters": [p.to_dict() for p in self.parameters],
                "correlation": self.correlation.tolist(),
                "singular_values": self.singular_values.tolist(),
                "residual_rms": self.residual_rms,
                "residual_rms_initial": self.residual_rms_initial,
                "noise": self.noise, "fitted_signals": list(self.signals),
                "linear": self.linear,
                "window_s": list(self.window_s) if self.window_s else None, "warnings": list(self.warnings), "nfev": self.nfev,
                "elapsed_s": self.elapsed_s, "solver": self.message}


def members(name: str) -> list[str]:
    """The names of a tied group ``a+b`` (one name: itself)."""
    return [m.strip() for m in name.split("+")]


def parse_bounds(spec, text: str):
    """``--bounds NAME=LO:HI`` (:func:`throttlectl.plant.variation.parse_range`; a tied group's
    bounds are read on its first member and checked on every member) -> ParameterRange."""
    import dataclasses

    from throttlectl.plant.variation import parse_range, with_parameters

    name, sep, rest = str(text).partition("=")
    group = members(name)
    first = parse_range(spec, f"{group[0]}={rest}" if sep else str(text))
    for bound in (first.low, first.high):
        with_parameters(spec, {m: bound for m in group})
    return dataclasses.replace(first, name="+".join(group))


def _bounds(spec, names, ranges) -> list[tuple[float, float]]:
    from throttlectl.plant.variation import parameter_value, with_parameters

    out = []
    for name in names:
        if name in ranges:
            out.append((ranges[name].low, ranges[name].high))
            continue
        group = members(name)
        initial = float(parameter_value(spec, group[0]))
        if initial == 0:
            raise PlantFileError(spec.path, name, "starts at 0: give its bounds "
                                 f"(--bounds {name}=LOW:HIGH)")
        lo, hi = sorted(f * initial for f in DEFAULT_BOUND_FACTORS)
        for bound in (lo, hi):  # a default bound the file rejects: fall back to the initial
            try:
                with_parameters(spec, {m: bound for m in group})
            except PlantFileError as exc:
                raise PlantFileError(spec.path, name, f"the default bound {bound:g} "
                                     f"({DEFAULT_BOUND_FACTORS} x {initial:g}) is rejected "
                                     f"({exc.reason}); give --bounds {name}=LOW:HIGH") from None
        out.append((lo, hi))
    return out


def fit_parameters(spec, manoeuvre, log, names, ranges=None, linear: bool = False,
                   max_nfev: int = 60, window_s: tuple | None = None) -> FitResult:
    """Fit the named parameters of ``spec`` to ``log`` (module docstring).

    Parameters
    ----------
    spec : PlantSpec
    manoeuvre : Manoeuvre
        The log's replay (:func:`throttlectl.sim.log_manoeuvre.log_manoeuvre`), built once.
    log : VehicleLog
        Read with the plant (wheel speed reduced to the engine shaft).
    names : sequence of str
    ranges : dict of str -> ParameterRange, optional
        Bounds (:func:`throttlectl.plant.variation.parse_range`); default
        :data:`DEFAULT_BOUND_FACTORS` times the initial value.
    linear : bool
        Fit the linear plant even if the file has a ``[nonlinear]`` table.
    max_nfev : int
        Most evaluations the solver may make (its Jacobian's not counted: ``n`` more each).
    window_s : (start, stop), optional
        Fit only the log's samples with ``start <= t < stop`` [s] (the replay still runs from
        the log's start): e.g. the tip-in only, where a linear plant is a fair local model.
    """
    from throttlectl.plant.variation import parameter_value, resolve, with_parameters
    from throttlectl.studies.log_check import COMPARED, on_log_base, replay_log

    started = time.perf_counter()
    names = list(names)
    if not names:
        raise PlantFileError(spec.path, "--params", "name at least one parameter to fit")
    if len(set(names)) != len(names):
        raise PlantFileError(spec.path, "--params", f"a parameter is named twice: {names}")
    groups = {name: members(name) for name in names}
    for name, group in groups.items():
        for member in group:
            resolve(spec, member, 1.0)
        values = {m: float(parameter_value(spec, m)) for m in group}
        if len(set(values.values())) > 1:
            raise PlantFileError(spec.path, name, "a tied group's members must start at the "
                                 f"same value, found {values}")
    ranges = dict(ranges or {})
    for name in ranges:
        if name not in names:
            raise PlantFileError(spec.path, name, f"has --bounds but is not in --params {names}")
    initial = np.array([float(parameter_value(spec, groups[n][0])) for n in names])
    bounds = _bounds(spec, names, ranges)
    scale = np.array([abs(p) if p != 0 else hi - lo for p, (lo, hi) in zip(initial, bounds)])
    signals = tuple(n for n in COMPARED if n in log.channels)
    noise = {n: noise_level(log.channels[n]) for n in signals}
    keep = np.ones(log.t_s.size, dtype=bool)
    if window_s is not None:
        keep = (log.t_s >= window_s[0]) & (log.t_s < window_s[1])
        if keep.sum() < 10 * len(names):
            raise PlantFileError(spec.path, "--window", f"{window_s[0]:g}:{window_s[1]:g} s "
                                 f"holds {int(keep.sum())} of the log's samples (0 .. "
                                 f"{log.duration_s:g} s); too few to fit {len(names)} "
                                 "parameter(s)")
    measured = np.concatenate([log.channels[n][keep] / noise[n] for n in signals])

    def plant_at(theta):
        return with_parameters(spec, {m: float(v) for n, v in zip(names, theta * scale)
                                      for m in groups[n]})

    def residual(theta):
        result = replay_log(plant_at(theta), manoeuvre, log, linear=linear, score=False).result
        model = on_log_base(result, log, signals)
        return measured - np.concatenate([model[n][keep] / noise[n] for n in signals])

    theta0 = initial / scale
    lo = np.array([b[0] for b in bounds]) / scale
    hi = np.array([b[1] for b in bounds]) / scale
    r0 = residual(theta0)
    sol = scipy.optimize.least_squares(residual, np.clip(theta0, lo, hi), bounds=(lo, hi),
                                       method="trf", diff_step=1e-4, x_scale=1.0,
                                       xtol=1e-6, ftol=1e-6, max_nfev=max_nfev)
    m, n = sol.fun.size, len(names)
    jac = np.atleast_2d(sol.jac)
    s2 = float(sol.fun @ sol.fun) / max(m - n, 1)
    singular = np.linalg.svd(jac, compute_uv=False)
    jtj = jac.T @ jac
    cov = s2 * np.linalg.pinv(jtj, rcond=1e-12)
    std_theta = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std_theta, std_theta)
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    fitted = sol.x * scale
    std = std_theta * scale
    warnings, flagged = _identifiability(names, jac, singular, corr, fitted, std, sol.x, lo, hi)
    params = [FitParameter(name, float(initial[i]), float(fitted[i]), float(std[i]),
                           float(bounds[i][0]), float(bounds[i][1]), name not in flagged)
              for i, name in enumerate(names)]
    return FitResult(params, corr, singular, float(np.sqrt(np.mean(sol.fun ** 2))),
                     float(np.sqrt(np.mean(r0 ** 2))), noise, warnings, plant_at(sol.x),
                     int(sol.nfev + n * max(sol.njev or 0, 0) + 1),
                     time.perf_counter() - started, str(sol.message), linear, signals,
                     tuple(window_s) if window_s else None)


def _identifiability(names, jac, singular, corr, fitted, std, theta, lo, hi):
    """Warnings (module docstring) and the names they flag."""
    warnings, flagged = [], set()
    if singular.size and singular[0] > 0:
        _, s, vt = np.linalg.svd(jac, full_matrices=False)
        for k in np.flatnonzero(s < MIN_SINGULAR_RATIO * s[0]):
            i = int(np.argmax(np.abs(vt[k])))
            flagged.add(names[i])
            warnings.append(f"{names[i]}: the log hardly responds to it (singular value "
                            f"{s[k] / s[0]:.1e} of the largest); not identifiable from this log")
    for i, name in enumerate(names):
        if fitted[i] != 0 and std[i] > MAX_RELATIVE_STD * abs(fitted[i]):
            flagged.add(name)
            warnings.append(f"{name}: standard error {std[i]:.3g} is "
                            f"{100 * std[i] / abs(fitted[i]):.0f} % of the value; poorly "
                            "identified by this log")
        if np.isclose(theta[i], lo[i], rtol=1e-6) or np.isclose(theta[i], hi[i], rtol=1e-6):
            flagged.add(name)
            warnings.append(f"{name}: ended on a bound ({fitted[i]:.6g}); widen --bounds or "
                            "check the model")
        for j in range(i + 1, len(names)):
            if abs(corr[i, j]) > MAX_CORRELATION:
                flagged.update((name, names[j]))
                warnings.append(f"{name} and {names[j]}: correlation {corr[i, j]:+.3f}; the log "
                                "cannot tell them apart")
    return warnings, flagged
