"""Model-predictive control: a general linear MPC, and the anti-jerk MPC as its instance.

Modules, one concept each:

* :mod:`.terms` — cost terms and constraints on named signals (hard or soft);
* :mod:`.linear_mpc` — :class:`LinearMPC`: a discrete ``control.StateSpace``, terms,
  constraints, horizon, terminal cost; its parameter;
* :mod:`.linear_qp` — its compilation to the QP (condensed and sparse formulations);
* :mod:`.qp` — the :class:`~.qp.ParametricQP` every backend solves;
* :mod:`.model` — reduced control model (modal residualisation, ZOH);
* :mod:`.settings` — tuning and limits of the anti-jerk MPC;
* :mod:`.reference` — reference models of the desired acceleration;
* :mod:`.problem` — the anti-jerk instance (its terms, parameter, parameter map);
* :mod:`.osqp_backend`, :mod:`.casadi_backend`, :mod:`.daqp_backend` — solvers;
* :mod:`.controller` — the strategy (observer, fallback, diagnostics);
* :mod:`.config` — controller-file parameters.

:func:`build_mpc` is the builder of ``type = "mpc"`` in controller files
(:data:`throttlectl.strategies.controller_file.BUILDERS`).
"""

from __future__ import annotations

import importlib.util

from throttlectl.strategies.design_context import DesignContext
from throttlectl.strategies.parameters import choice, design_errors
from throttlectl.errors import ControllerFileError
from throttlectl.strategies.mpc.config import (MODEL_KEYS, REFERENCE_KEYS, SETTINGS_KEYS,
                                               check_design_keys, cutoff, mpc_settings,
                                               noise_model, reference_model, require_plant,
                                               shaft, use_fast_path)
from throttlectl.strategies.mpc.controller import BACKENDS, MPCController, make_backend
from throttlectl.strategies.mpc.linear_mpc import LinearMPC
from throttlectl.strategies.mpc.osqp_backend import OSQPOptions
from throttlectl.strategies.mpc.problem import FORMULATIONS, MPCProblem, MPCSettings, make_problem
from throttlectl.strategies.mpc.casadi_backend import QP_PLUGINS
from throttlectl.strategies.mpc.reference import ReferenceModel
from throttlectl.strategies.mpc.terms import (InputLimit, InputMoveLimit, OutputLimit,
                                              OutputMoveLimit, PenaliseInput, PenaliseMove,
                                              PenaliseOutput, Soft, TrackOutput)

__all__ = ["BACKENDS", "InputLimit", "InputMoveLimit", "LinearMPC", "MPCController",
           "MPCProblem", "MPCSettings", "OSQPOptions", "OutputLimit", "OutputMoveLimit",
           "PenaliseInput", "PenaliseMove", "PenaliseOutput", "ReferenceModel", "Soft",
           "TrackOutput", "build_mpc", "make_backend", "make_problem"]

MPC_KEYS = SETTINGS_KEYS + MODEL_KEYS + REFERENCE_KEYS + ("backend", "formulation", "qp_plugin")
_BACKEND_PACKAGE = {"osqp": "osqp", "casadi": "casadi", "daqp": "daqp"}


def build_mpc(params: dict, context: DesignContext, source: str) -> MPCController:
    """``type = "mpc"``: see ``controllers/mpc.toml`` for every parameter."""
    check_design_keys(params, MPC_KEYS, source)
    plant = require_plant(context, source)
    if plant.vehicle_node is None:  # outputs are resolved by role (strategies/mpc/model.py)
        raise ControllerFileError(source, "type", "the MPC tracks the vehicle acceleration: the "
                                                  "plant needs a node with role = \"vehicle\"")
    backend = choice(params, "backend", BACKENDS, source)
    if importlib.util.find_spec(_BACKEND_PACKAGE[backend]) is None:
        raise ControllerFileError(source, "parameters.backend",
                                  f"backend {backend!r} needs the {_BACKEND_PACKAGE[backend]!r} "
                                  "package, which is not installed")
    formulation = choice(params, "formulation", FORMULATIONS, source)
    if backend != "osqp" and formulation != "condensed":
        raise ControllerFileError(source, "parameters.formulation",
                                  f"backend {backend!r} solves the condensed formulation only")
    plugin = choice(params, "qp_plugin", QP_PLUGINS, source)
    if backend == "casadi":
        import casadi

        if not casadi.has_conic(plugin):
            raise ControllerFileError(source, "parameters.qp_plugin",
                                      f"this casadi build has no {plugin!r} QP plugin")
    settings = mpc_settings(params, plant, source)
    path = context.torque_path(source)
    fast = use_fast_path(params, source) and path.fast is not None
    noise, cut, element = noise_model(params, source), cutoff(params, source), \
        shaft(params, plant, source)
    reference = reference_model(params, source)
    with design_errors(source):
        return MPCController(plant, settings, context.sample_time_s, backend=backend,
                             formulation=formulation, qp_plugin=plugin, noise=noise,
                             cutoff_hz=cut, name=f"mpc ({backend}, N={settings.horizon}"
                                                 f"{', fast path' if fast else ''})",
                             torque_path=path, use_fast=fast, shaft=element,
                             fallback_mode=context.first_mode,  # zv_auto's mode
                             reference_model=reference)

