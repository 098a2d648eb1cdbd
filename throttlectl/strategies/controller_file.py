"""Loading by-wire controller / filter definitions from TOML files.

Format (see ``controllers/README.md`` for every type)::

    type = "notch"
    description = "Notch on the first driveline mode"
    sample_time_s = 0.01          # optional, ECU rate [s]
    [parameters]
    frequency_hz = "auto"         # "auto" = from the plant's first mode
    damping_ratio = "auto"
    pole_damping = 0.7

Bundled files are found with :func:`throttlectl.io.bundled.bundled_dir` (``bundled_dir`` is
re-exported here): package data ``throttlectl/_bundled/controllers`` first, then the
repository's top-level ``controllers/``.

Each ``type`` names its builder in one explicit table, :data:`BUILDERS` (``"module:function"``),
resolved on first use (:func:`builder_for`): loading a filter never imports the feedback or MPC
modules, and nothing registers itself on import. A builder is called as
``builder(params, context, source) -> Strategy`` and finds the plant in
:attr:`DesignContext.plant` (:mod:`throttlectl.strategies.design_context`). A model-based design
takes the plant's torque path unless the file has a ``[design_torque_path]`` table
(:mod:`throttlectl.strategies.design_path`, :meth:`DesignContext.torque_path`); a filter file
with one is an error. Errors raise :class:`ControllerFileError` naming the file and the field
(``parameters.cutoff_hz`` ...).
"""

from __future__ import annotations

import functools
import importlib
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from throttlectl.errors import ControllerFileError, unknown_key_reason
from throttlectl.io.bundled import bundled_dir, resolve_bundled
from throttlectl.io.tablereader import read_toml
from throttlectl.strategies import design_path, filters
from throttlectl.strategies.design_context import DesignContext
from throttlectl.strategies.parameters import check_keys, design_errors
from throttlectl.strategies.ranges import in_range, range_reason

TOP_LEVEL_KEYS = ("type", "description", "sample_time_s", "parameters", "stages",
                  design_path.TABLE)
STAGE_KEYS = ("type", "description", "parameters")

BUILDERS: Mapping[str, str] = MappingProxyType({
    "none": "throttlectl.strategies.feedforward:build_none",
    "lowpass1": "throttlectl.strategies.feedforward:build_lowpass1",
    "butterworth": "throttlectl.strategies.feedforward:build_butterworth",
    "notch": "throttlectl.strategies.feedforward:build_notch",
    "zv": "throttlectl.strategies.feedforward:build_zv",
    "zvd": "throttlectl.strategies.feedforward:build_zvd",
    "ei": "throttlectl.strategies.feedforward:build_ei",
    "rate_limit": "throttlectl.strategies.feedforward:build_rate_limit",
    "active_damping": "throttlectl.strategies.active_damping_file:build_active_damping",
    "lqg": "throttlectl.strategies.feedback:build_lqg",
    "mpc": "throttlectl.strategies.mpc:build_mpc",
})
"""Every strategy ``type`` of a controller file and its builder, ``"module:function"``
(``cascade`` is handled by the loader itself)."""

Builder = Callable[[dict, DesignContext, str], Any]


@functools.cache
def _import_builder(target: str) -> Builder:
    module, _, function = target.partition(":")
    return getattr(importlib.import_module(module), function)


def builder_for(type_name: str) -> Builder:
    """The builder of ``type = "type_name"`` (imported on first use); ``KeyError`` if unknown."""
    return _import_builder(BUILDERS[type_name])


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def _build(table: Mapping[str, Any], context: DesignContext, source: str, where: str) -> Any:
    """Build one (possibly cascaded) definition; ``where`` prefixes field names of stages."""
    kind = table.get("type")
    if kind is None:
        raise ControllerFileError(source, f"{where}type", "missing key")
    if kind == "cascade":
        stages = table.get("stages")
        if not isinstance(stages, list) or not stages:
            raise ControllerFileError(source, f"{where}stages",
                                      "a cascade needs a non-empty [[stages]] array")
        built = []
        for i, stage in enumerate(stages):
            if not isinstance(stage, dict):
                raise ControllerFileError(source, f"{where}stages[{i}]", "expected a table")
            check_keys(stage, STAGE_KEYS, source, prefix=f"{where}stages[{i}]")
            built.append(_build(stage, context, source, f"{where}stages[{i}]."))
        with design_errors(source):
            return filters.cascade(*built)
    if context.design_torque_path is not None and kind not in design_path.MODEL_BASED:
        raise ControllerFileError(source, design_path.TABLE,
                                  f"only a model-based strategy ({', '.join(design_path.MODEL_BASED)}) "
                                  f"has a design torque path; type {kind!r} acts on the air path "
                                  "as it is")
    if not isinstance(kind, str) or kind not in BUILDERS:
        raise ControllerFileError(source, f"{where}type", unknown_key_reason(
            str(kind), [*BUILDERS, "cascade"]).replace("unknown key", "unknown type", 1))
    builder = builder_for(kind)
    params = table.get("parameters", {})
    if not isinstance(params, dict):
        raise ControllerFileError(source, f"{where}parameters", "expected a table")
    try:
        return builder(dict(params), context, source)
    except ControllerFileError as exc:
        if where and exc.source == source and not exc.field.startswith(where):
            raise ControllerFileError(source, where + exc.field, exc.reason) from None
        raise


def _resolve(path_or_name: str | Path) -> Path | None:
    """The file to read, or None for the built-in pass-through "none"."""
    if str(path_or_name) == "none" and not (bundled_dir("controllers") / "none.toml").is_file():
        return None
    return resolve_bundled(path_or_name, "controllers", ControllerFileError)


def load_controller_dict(table: Mapping[str, Any], first_mode: Any = None, *,
                         plant: Any = None, source: str = "<dict>") -> Any:
    """Build a strategy from an already parsed definition (same schema as the TOML file)."""
    check_keys(table, TOP_LEVEL_KEYS, source, prefix="")
    if "stages" in table and table.get("type") != "cascade":
        raise ControllerFileError(source, "stages", "only allowed with type = \"cascade\"")
    if "description" in table and not isinstance(table["description"], str):
        raise ControllerFileError(source, "description", "expected a string")
    ts = table.get("sample_time_s", filters.DEFAULT_SAMPLE_TIME_S)
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not math.isfinite(ts) \
            or ts <= 0.0:
        raise ControllerFileError(source, "sample_time_s", f"must be a number > 0, got {ts!r}")
    if not in_range(ts, "sample_time_s"):
        raise ControllerFileError(source, "sample_time_s", range_reason(ts, "sample_time_s"))
    dtp = table.get(design_path.TABLE)
    if dtp is not None and not isinstance(dtp, Mapping):
        raise ControllerFileError(source, design_path.TABLE, "expected a table")
    context = DesignContext(first_mode=first_mode, sample_time_s=float(ts), plant=plant,
                            design_torque_path=dtp)
    return _build(table, context, source, "")


def load_controller(path_or_name: str | Path, first_mode: Any = None, *,
                    plant: Any = None) -> Any:
    """Load a controller/filter definition and build its strategy.

    Parameters
    ----------
    path_or_name : str or Path
        A ``.toml`` file, or the name of a bundled file ``controllers/NAME.toml``
        (``"none"`` is the pass-through even without the file).
    first_mode : object, optional
        The plant's first mode (``natural_frequency_hz``, ``damped_frequency_hz``,
        ``damping_ratio``), required by ``"auto"`` parameters.
    plant : Any, optional
        Passed to builders in :class:`DesignContext` (feedback designs).

    Returns
    -------
    Strategy
        LinearFilter, InputShaper, RateLimiter or StrategyChain.
    """
    path = _resolve(path_or_name)
    if path is None:
        return filters.pass_through()
    table = read_toml(path, ControllerFileError)
    return load_controller_dict(table, first_mode, plant=plant, source=str(path))


__all__ = ["BUILDERS", "DesignContext", "bundled_dir", "builder_for", "load_controller",
           "load_controller_dict"]
