"""The linear plant of Eq. 31.54 on one stage of each clutch damper (Fig. 31.12a).

A multi-stage clutch damper is piecewise linear: while the twist stays within one stage the
driveline oscillates as the linear plant whose clutch stiffness is that stage's. The drive and
coast stages differ ("the damper springs of the clutch disk perform more stiffly when heavily
loaded in torsion", Sect. 31.1), so a tip-in rings at one frequency and a tip-out at another
(genta_ex31_1_nonlinear: 5.66 Hz on the drive stage at 975 N m/rad, 4.30 Hz on the coast stage at
150 N m/rad). Dry friction is left out: while the damper slides its friction torque is constant
and adds no stiffness (the pre-sliding spring only acts while it sticks, Sect. 31.7).

:func:`stage_plant` builds the plant from the plant file's own spec with the clutch stiffness
replaced; :func:`coast_plant` picks, for every clutch damper, the coast stage that carries the
engine braking torque ``M_f``, where a tip-out settles.

Whether the damper slides depends on the swing: one smaller than its friction torque leaves it
stuck, and the driveline then rings on the pre-sliding stiffness (the clutch all but locked).
:func:`coast_linearisation` is that case: the exact Jacobian of the truth plant at the loaded
point of the engine braking torque (:func:`throttlectl.plant.nonlinear.linearise`), friction in
stick. On genta_ex31_1_nonlinear it gives 6.03 Hz, and a tip-out through the SI air path rings
at 6.3 Hz (the swing stays within the 2 N m friction torque), not at the coast stage's 4.30 Hz.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

from throttlectl.errors import PlantFileError
from throttlectl.plant.nonlinear.spec import ClutchDamperSpec, parse_nonlinear, piecewise_torque


def stage_index(damper: ClutchDamperSpec, torque_Nm: float) -> tuple[str, int]:
    """The side (``"drive"`` for ``torque_Nm >= 0``, else ``"coast"``) and the 0-based stage
    whose twist range carries a steady ``torque_Nm`` [N m] on the damper's own shaft.

    The stage ``i`` spans twist magnitudes ``breakpoints[i-1] .. breakpoints[i]`` and torques
    ``piecewise_torque`` at those ends (Fig. 31.12a)."""
    side = "drive" if torque_Nm >= 0 else "coast"
    breakpoints = damper.drive_breakpoints if side == "drive" else damper.coast_breakpoints
    stiffness = damper.drive_stiffness if side == "drive" else damper.coast_stiffness
    magnitude = abs(float(torque_Nm))
    for i, edge in enumerate(breakpoints):
        if magnitude <= piecewise_torque(edge, breakpoints, stiffness):
            return side, i
    return side, len(breakpoints)


def stage_plant(spec, stiffness_Nm_per_rad: Mapping[str, float], gear: int | None = None,
                engine_speed_rpm: float | None = None, label: str = "stage"):
    """The linear plant of ``spec`` with the named elements' stiffness replaced.

    Parameters
    ----------
    spec : PlantSpec
    stiffness_Nm_per_rad : dict of element name -> float
        New stiffness of each element [N m/rad], on its own shaft (as in the plant file).
    gear, engine_speed_rpm : optional
        Operating point (default: the file's).
    label : str
        Appended to the plant's name (``"<name> (<label>)"``).

    Returns
    -------
    Plant
    """
    from throttlectl.plant.driveline import build_plant

    names = {e.name for e in spec.elements}
    for name, k in stiffness_Nm_per_rad.items():
        if name not in names:
            raise PlantFileError(spec.path, f"elements.{name}", "no such element")
        if not (math.isfinite(k) and k > 0):
            raise PlantFileError(spec.path, f"elements.{name}",
                                 f"stage stiffness must be > 0, got {k!r}")
    elements = tuple(replace(e, stiffness=float(stiffness_Nm_per_rad[e.name]))
                     if e.name in stiffness_Nm_per_rad else e for e in spec.elements)
    staged = replace(spec, elements=elements, name=f"{spec.name} ({label})")
    return build_plant(staged, gear=gear, engine_speed_rpm=engine_speed_rpm)


def coast_plant(spec, gear: int | None = None, engine_speed_rpm: float | None = None):
    """The linear plant on the coast stage of every clutch damper of ``spec``'s ``[nonlinear]``
    table: the stage that carries the engine braking torque ``M_f`` (reduced to the damper's
    shaft, ``M_f / ratio``; the engine's own inertia torque is neglected). None if the spec has
    no clutch damper.
    """
    from throttlectl.plant.driveline import build_plant
    from throttlectl.sim.loop import torque_limits

    if not spec.nonlinear:
        return None
    dampers = {name: el for name, el in parse_nonlinear(spec).elements.items()
               if isinstance(el, ClutchDamperSpec)}
    if not dampers:
        return None
    base = build_plant(spec, gear=gear, engine_speed_rpm=engine_speed_rpm)
    braking = torque_limits(base).braking
    ratio = {e.name: e.ratio for e in base.elements}
    stiffness = {}
    for name, damper in dampers.items():
        side, i = stage_index(damper, braking / ratio[name])
        stiffness[name] = (damper.coast_stiffness if side == "coast" else
                           damper.drive_stiffness)[i]
    return stage_plant(spec, stiffness, gear, engine_speed_rpm, label="coast stage")


def coast_linearisation(spec, gear: int | None = None, engine_speed_rpm: float | None = None):
    """The truth plant of ``spec`` linearised at the loaded point of the engine braking torque
    ``M_f`` (:meth:`~throttlectl.plant.nonlinear.NonlinearSimPlant.accelerating_point`: every
    node decelerating together, friction states at zero, i.e. in stick), in the book's
    coordinates (a ``control.StateSpace`` labelled as ``Plant.state_space()``). None if the spec
    has no ``[nonlinear]`` table."""
    from throttlectl.plant.nonlinear.linearise import linearise
    from throttlectl.plant.nonlinear.truth_plant import build_nonlinear_plant
    from throttlectl.sim.loop import torque_limits

    if not spec.nonlinear:
        return None
    truth = build_nonlinear_plant(spec, gear=gear, engine_speed_rpm=engine_speed_rpm)
    braking = torque_limits(truth.plant).braking
    omega = truth.plant.engine_speed_radps
    return linearise(truth, truth.accelerating_point(braking, omega))


__all__ = ["coast_linearisation", "coast_plant", "stage_index", "stage_plant"]
