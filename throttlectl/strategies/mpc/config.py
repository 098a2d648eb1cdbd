"""Controller-file parameters shared by the model-based strategies (active damping, LQG, MPC).

Every error is a :class:`~throttlectl.errors.ControllerFileError` naming the file and the
``parameters.<key>`` field.
"""

from __future__ import annotations

import dataclasses
import math

from throttlectl.errors import ControllerFileError
from throttlectl.strategies.design_context import DesignContext
from throttlectl.strategies.parameters import check_keys, choice, number
from throttlectl.strategies.mpc.model import DEFAULT_CUTOFF_HZ, shaft_element
from throttlectl.strategies.mpc.reference import REFERENCE_MODELS, ReferenceModel
from throttlectl.strategies.mpc.settings import MPCSettings, SettingsError
from throttlectl.strategies.observer import NoiseModel

NOISE_KEYS = ("torque_noise_Nm", "load_rate_Nm", "speed_noise_radps")
WEIGHT_KEYS = ("accel_weight", "oscillation_weight", "move_weight")
LIMIT_KEYS = ("torque_min_Nm", "torque_max_Nm", "rate_max_Nm_per_s")
SOFT_KEYS = ("jerk_max_mps3", "shaft_torque_max_Nm", "slack_weight", "slack_linear_weight")
PATH_KEYS = ("use_fast_path",)
SHAFT_KEYS = ("shaft_torque_element",)
REFERENCE_KEYS = ("reference_model", "reference_time_constant_s", "reference_frequency_hz",
                  "reference_damping_ratio")


REMOVED_KEYS = ("actuator_time_constant_s", "actuator_delay_s")


def check_design_keys(params: dict, allowed: tuple[str, ...], source: str) -> None:
    """:func:`~throttlectl.strategies.controller_file.check_keys`, with the removed actuator
    keys explained (the design now takes the plant's torque path)."""
    for key in REMOVED_KEYS:
        if key in params:
            raise ControllerFileError(source, f"parameters.{key}",
                                      "removed: the design takes the torque path of the plant "
                                      "it is designed on; to design on another one on purpose, "
                                      "use a [design_torque_path] table (controllers/README.md)")
    check_keys(params, allowed, source)


def require_plant(context: DesignContext, source: str):
    """The design plant; a model-based strategy cannot be built without it."""
    if context.plant is None:
        raise ControllerFileError(source, "type", "a model-based strategy needs the plant "
                                                  "(load_controller(..., plant=plant))")
    return context.plant


def noise_model(params: dict, source: str) -> NoiseModel:
    """Kalman filter noise model from ``parameters.{torque_noise_Nm, load_rate_Nm,
    speed_noise_radps}`` (standard deviations, > 0)."""
    base = NoiseModel()
    values = {k: number(params, k, source, getattr(base, k), plausible=k) for k in NOISE_KEYS}
    return NoiseModel(**values)


def use_fast_path(params: dict, source: str) -> bool:
    """``parameters.use_fast_path`` (default true): use the design torque path's fast path, if
    it has one; without one the design is air-only either way."""
    value = params.get("use_fast_path", True)
    if not isinstance(value, bool):
        raise ControllerFileError(source, "parameters.use_fast_path",
                                  f"expected true or false, got {value!r}")
    return value


def shaft(params: dict, plant, source: str) -> str:
    """``parameters.shaft_torque_element``: the element whose torque the design watches
    (oscillation penalty, soft shaft-torque limit); default ``"auto"``, the element just
    downstream of the engine node (the clutch of Example 31.1)."""
    key = "parameters.shaft_torque_element"
    value = params.get("shaft_torque_element", "auto")
    names = [el.name for el in plant.elements]
    if value == "auto":
        found = shaft_element(plant)
        if found is None:
            raise ControllerFileError(source, key, "'auto' needs exactly one element joining the "
                                      f"engine node {plant.engine_node!r} to the driveline; name "
                                      f"one of: {', '.join(names)}")
        return found
    if value not in names:
        raise ControllerFileError(source, key, f"no element {value!r} in the plant (elements: "
                                               f"{', '.join(names)})")
    return value


def reference_model(params: dict, source: str, default: str = "step") -> ReferenceModel:
    """``parameters.reference_model`` (``"step"``, ``"first_order"``, ``"second_order"``) and its
    parameters ``reference_time_constant_s`` [s], ``reference_frequency_hz`` [Hz],
    ``reference_damping_ratio`` [-] (:mod:`~throttlectl.strategies.mpc.reference`); a parameter
    the chosen model does not use is an error, so that a file never tunes nothing."""
    kind = choice(dict(params, reference_model=params.get("reference_model", default)),
                  "reference_model", REFERENCE_MODELS, source)
    uses = {"step": (), "first_order": ("reference_time_constant_s",),
            "second_order": ("reference_frequency_hz", "reference_damping_ratio")}[kind]
    base = ReferenceModel()
    attrs = {"reference_time_constant_s": "time_constant_s",
             "reference_frequency_hz": "natural_frequency_hz",
             "reference_damping_ratio": "damping_ratio"}
    values = {}
    for key, attr in attrs.items():
        if key not in params:
            continue
        if key not in uses:
            raise ControllerFileError(source, f"parameters.{key}",
                                      f"not used by reference_model = \"{kind}\" (it uses: "
                                      f"{', '.join(uses) or 'no parameter'})")
        values[attr] = number(params, key, source, getattr(base, attr), plausible=key)
    return ReferenceModel(kind, **values)


def cutoff(params: dict, source: str) -> float:
    """``parameters.cutoff_hz`` [Hz] of the model reduction (modes above are residualised);
    whether it keeps a mode is checked by :func:`~throttlectl.strategies.mpc.model.reduce_model`."""
    return number(params, "cutoff_hz", source, DEFAULT_CUTOFF_HZ, plausible="cutoff_hz")


def _limit(params, key, default, source):
    """A number that may be ``"inf"`` (no limit); validity is checked by MPCSettings."""
    value = params.get(key, default)
    if value == "inf":
        return math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ControllerFileError(source, f"parameters.{key}",
                                  f"expected a number or \"inf\", got {value!r}")
    return float(value)


def engine_range(plant) -> tuple[float | None, float | None]:
    """The plant's ``[engine]`` braking and maximum torque [N m] (None where not given)."""
    engine = getattr(getattr(plant, "spec", None), "engine", None)
    return getattr(engine, "braking_torque", None), getattr(engine, "max_torque", None)


def mpc_settings(params: dict, plant, source: str, horizon_default: int = 30) -> MPCSettings:
    """:class:`MPCSettings` from the file; torque limits default to the plant's [engine]."""
    defaults = MPCSettings()
    t_min, t_max = engine_range(plant)
    kw = {}
    horizon = params.get("horizon", horizon_default)
    kw["horizon"] = horizon
    for key in WEIGHT_KEYS + ("slack_weight", "slack_linear_weight", "rate_max_Nm_per_s",
                              "fast_move_weight", "fast_weight"):
        kw[key] = _limit(params, key, getattr(defaults, key), source)
    kw["torque_min_Nm"] = _limit(params, "torque_min_Nm",
                                 defaults.torque_min_Nm if t_min is None else t_min, source)
    kw["torque_max_Nm"] = _limit(params, "torque_max_Nm",
                                 defaults.torque_max_Nm if t_max is None else t_max, source)
    for key in ("jerk_max_mps3", "shaft_torque_max_Nm"):
        kw[key] = _limit(params, key, "inf", source)
    try:
        return MPCSettings(**kw)
    except SettingsError as exc:
        raise ControllerFileError(source, f"parameters.{exc.field}", exc.reason) from None


SETTINGS_KEYS = tuple(f.name for f in dataclasses.fields(MPCSettings))
MODEL_KEYS = NOISE_KEYS + PATH_KEYS + SHAFT_KEYS + ("cutoff_hz",)
