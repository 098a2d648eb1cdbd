"""Controller-file builders of the feedforward strategies: filters, input shapers, rate limiter.

Types ``none``, ``lowpass1``, ``butterworth``, ``notch``, ``zv``, ``zvd``, ``ei`` (each shaper
optionally with a separate tip-out design) and ``rate_limit`` (``controllers/README.md``); each builder is called as
``builder(params, context, source)`` through the table
:data:`throttlectl.strategies.controller_file.BUILDERS`. The designs are in
:mod:`throttlectl.strategies.filters` and :mod:`throttlectl.strategies.shapers`; their errors are
re-raised naming the file and the ``parameters.<key>`` field.
"""

from __future__ import annotations

import math
from typing import Any

from throttlectl.errors import ControllerFileError, design_error
from throttlectl.strategies import filters, shapers
from throttlectl.strategies.design_context import DesignContext, mode_parameter
from throttlectl.strategies.parameters import check_keys, choice, design_errors, number


def build_none(params: dict, context: DesignContext, source: str) -> Any:
    """``type = "none"``: the pass-through."""
    check_keys(params, (), source)
    return filters.pass_through(context.sample_time_s)


def build_lowpass1(params: dict, context: DesignContext, source: str) -> Any:
    """``type = "lowpass1"``: ``cutoff_hz`` (required), ``method``."""
    check_keys(params, ("cutoff_hz", "method"), source)
    cutoff = number(params, "cutoff_hz", source, plausible="frequency_hz")
    method = choice(params, "method", ("zoh", "tustin"), source)
    with design_errors(source, {"prewarp_hz": "cutoff_hz"}):
        return filters.discretise(filters.first_order_lowpass(cutoff), context.sample_time_s,
                                  method, cutoff if method == "tustin" else None,
                                  name=f"lowpass1 {cutoff:g} Hz")


def build_butterworth(params: dict, context: DesignContext, source: str) -> Any:
    """``type = "butterworth"``: ``order``, ``cutoff_hz`` (required), ``method``."""
    check_keys(params, ("order", "cutoff_hz", "method"), source)
    order = params.get("order", 2)
    if isinstance(order, bool) or not isinstance(order, int):
        raise ControllerFileError(source, "parameters.order",
                                  f"expected an integer, got {order!r}")
    cutoff = number(params, "cutoff_hz", source, plausible="frequency_hz")
    method = choice(params, "method", ("zoh", "tustin"), source)
    with design_errors(source, {"prewarp_hz": "cutoff_hz", "frequency_hz": "cutoff_hz"}):
        return filters.discretise(filters.butterworth_lowpass(order, cutoff),
                                  context.sample_time_s, method,
                                  cutoff if method == "tustin" else None,
                                  name=f"butterworth{order} {cutoff:g} Hz")


def build_notch(params: dict, context: DesignContext, source: str) -> Any:
    """``type = "notch"``: ``frequency_hz``, ``damping_ratio`` (both ``"auto"``),
    ``pole_damping``."""
    check_keys(params, ("frequency_hz", "damping_ratio", "pole_damping"), source)
    f_n = mode_parameter(params, "frequency_hz", "natural_frequency_hz", context, source,
                         plausible="frequency_hz")
    zeta = mode_parameter(params, "damping_ratio", "damping_ratio", context, source,
                          positive=False)
    width = number(params, "pole_damping", source, 0.7, plausible="pole_damping")
    rename = {"natural_frequency_hz": "frequency_hz", "width": "pole_damping",
              "prewarp_hz": "frequency_hz"}
    with design_errors(source, rename):
        return filters.discretise(filters.notch_from_mode(f_n, zeta, width),
                                  context.sample_time_s, "tustin", f_n,
                                  name=f"notch {f_n:.3g} Hz")


TIP_OUT_KEYS = ("tip_out_frequency_hz", "tip_out_damping_ratio")
"""Parameters of a shaper's separate tip-out design (either one makes it direction-dependent)."""
TIP_OUT_MODELS = ("loaded", "coast_stage")
"""``tip_out_model``: where "auto" of ``tip_out_*`` takes its mode (see :func:`tip_out_mode`)."""


def _shaper(kind: str, params: dict, context: DesignContext, source: str) -> Any:
    keys = ("frequency_hz", "damping_ratio", "delay_mode") + (("vtol",) if kind == "ei" else ())
    check_keys(params, keys + TIP_OUT_KEYS + ("tip_out_model",), source)
    mode = choice(params, "delay_mode", shapers.DELAY_MODES, source)
    tip_in = _one_shaper(kind, params, ("frequency_hz", "damping_ratio"), context, source, mode)
    model = choice(params, "tip_out_model", TIP_OUT_MODELS, source)
    if not any(key in params for key in TIP_OUT_KEYS):
        if "tip_out_model" in params:
            raise ControllerFileError(source, "parameters.tip_out_model",
                                      "only with tip_out_frequency_hz or tip_out_damping_ratio "
                                      '(e.g. tip_out_frequency_hz = "auto")')
        return tip_in
    from dataclasses import replace

    from throttlectl.strategies.directional_shaper import DirectionalShaper

    out_context = replace(context, first_mode=tip_out_mode(context, model))
    tip_out = _one_shaper(kind, params, TIP_OUT_KEYS, out_context, source, mode)
    return DirectionalShaper(f"{kind} {tip_in.shaper.natural_frequency_hz:.3g} Hz in / "
                             f"{tip_out.shaper.natural_frequency_hz:.3g} Hz out", tip_in, tip_out)


def _one_shaper(kind: str, params: dict, keys: tuple[str, str], context: DesignContext,
                source: str, delay_mode: str) -> Any:
    """The shaper designed on ``params[keys[0]]`` [Hz] and ``params[keys[1]]`` [-] ("auto": the
    context's mode)."""
    f_key, z_key = keys
    f_n = mode_parameter(params, f_key, "natural_frequency_hz", context, source,
                         plausible="frequency_hz")
    zeta = mode_parameter(params, z_key, "damping_ratio", context, source, positive=False)
    with design_errors(source, {"frequency_hz": f_key, "damping_ratio": z_key}):
        design = (shapers.ei(f_n, zeta, number(params, "vtol", source, 0.05))
                  if kind == "ei" else getattr(shapers, kind)(f_n, zeta))
        nyquist_hz = 0.5 / context.sample_time_s
        if f_n >= nyquist_hz:
            raise design_error("frequency_hz", f"{f_n:.4g} Hz lies at or above the Nyquist "
                                               f"frequency {nyquist_hz:.4g} Hz")
        return shapers.InputShaper.from_shaper(design, context.sample_time_s, delay_mode,
                                               name=f"{kind} {f_n:.3g} Hz")


def tip_out_mode(context: DesignContext, model: str = "loaded") -> Any:
    """The mode a tip-out is designed on ("auto" of ``tip_out_*``).

    If the design plant's file has a ``[nonlinear]`` table: ``model = "loaded"``, the shuffle
    mode of the truth plant linearised at the engine braking torque with its friction in stick
    (:func:`throttlectl.plant.nonlinear.stages.coast_linearisation`: the swing of a tip-out
    through an air path stays within the damper's friction torque); ``"coast_stage"``, that of
    the linear plant on the clutch damper's coast stage, sliding
    (:func:`~throttlectl.plant.nonlinear.stages.coast_plant`: a swing large enough to slide the
    damper). Otherwise the design mode itself."""
    plant = context.plant
    spec = getattr(plant, "spec", None)
    if spec is None or not getattr(spec, "nonlinear", None):
        return context.first_mode
    from throttlectl.plant.modes import modal_analysis
    from throttlectl.plant.nonlinear import stages

    omega = getattr(plant, "engine_speed_radps", None)
    rpm = None if omega is None else omega * 30.0 / math.pi
    if model == "coast_stage":
        coast = stages.coast_plant(spec, plant.gear, rpm)
        return context.first_mode if coast is None else coast.modes().shuffle_mode
    return modal_analysis(stages.coast_linearisation(spec, plant.gear, rpm)).shuffle_mode


def build_zv(params: dict, context: DesignContext, source: str) -> Any:
    """``type = "zv"``: ``frequency_hz``, ``damping_ratio`` (both ``"auto"``), ``delay_mode``;
    with ``tip_out_frequency_hz`` and/or ``tip_out_damping_ratio`` (``"auto"``:
    :func:`tip_out_mode`, chosen by ``tip_out_model``) a
    :class:`~throttlectl.strategies.directional_shaper.DirectionalShaper` with its own tip-out
    design."""
    return _shaper("zv", params, context, source)


def build_zvd(params: dict, context: DesignContext, source: str) -> Any:
    """``type = "zvd"``: as ``zv``."""
    return _shaper("zvd", params, context, source)


def build_ei(params: dict, context: DesignContext, source: str) -> Any:
    """``type = "ei"``: as ``zv``, plus ``vtol``."""
    return _shaper("ei", params, context, source)


def build_rate_limit(params: dict, context: DesignContext, source: str) -> Any:
    """``type = "rate_limit"``: ``rising_rate_Nm_per_s``, ``falling_rate_Nm_per_s`` (required,
    > 0, ``inf`` for none)."""
    check_keys(params, ("rising_rate_Nm_per_s", "falling_rate_Nm_per_s"), source)
    # No lower bound: a limiter too slow to deliver the demand is a legal file whose run the
    # health check marks unhealthy (throttlectl.evaluation.health); "inf" leaves a side free.
    up = number(params, "rising_rate_Nm_per_s", source, allow_inf=True)
    down = number(params, "falling_rate_Nm_per_s", source, allow_inf=True)
    with design_errors(source):
        return shapers.RateLimiter(f"rate limit +{up:g}/-{down:g} N m/s",
                                   context.sample_time_s, up, down)


__all__ = ["build_butterworth", "build_ei", "build_lowpass1", "build_none", "build_notch",
           "build_rate_limit", "build_zv", "build_zvd"]
