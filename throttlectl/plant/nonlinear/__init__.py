"""Nonlinear "truth" plant of the driveline (Sect. 31.7, Fig. 31.12 of Genta & Morello, Ch. 31).

The linear plant of Eq. 31.54 with, element by element as the plant file's ``[nonlinear]`` table
says: a multi-stage clutch damper with dry-friction hysteresis (elasto-plastic friction model),
backlash in series with a spring, the magic-formula tire with ``c_p`` following the vehicle
speed, the road load ``A + B V^2 + C V^4`` at the actual speed and an engine friction torque.
It runs behind the same simulation interface as the linear plant::

    from throttlectl.plant.nonlinear import load_nonlinear_plant
    from throttlectl.sim.loop import simulate

    result = simulate(load_nonlinear_plant("genta_ex31_1_nonlinear"), manoeuvre="ex31_1")

:func:`linearise` gives the local linear model at a steady or loaded point; with every
nonlinearity off it is the plant of Eq. 31.54. The integration (:mod:`.rk4`) runs as C compiled
once per plant and cached on disk (:mod:`.compiled`), or in CasADi's virtual machine without a
compiler (``backend="interpreted"``), with the same results.
"""

from throttlectl.plant.nonlinear.linearise import linearise
from throttlectl.plant.nonlinear.spec import (BacklashSpec, ClutchDamperSpec, EngineDragSpec, NonlinearSpec, TireSpec,
                   parse_nonlinear)
from throttlectl.plant.nonlinear.truth_plant import (NonlinearSimPlant, OperatingPoint, build_nonlinear_plant,
                          load_nonlinear_plant)

__all__ = ["BacklashSpec", "ClutchDamperSpec", "EngineDragSpec", "NonlinearSimPlant",
           "NonlinearSpec", "OperatingPoint", "TireSpec", "build_nonlinear_plant", "linearise",
           "load_nonlinear_plant", "parse_nonlinear"]
