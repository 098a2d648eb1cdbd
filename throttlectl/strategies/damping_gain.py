"""Active damping's gain from loop margins: ``kp_Nms_per_rad = "auto"``.

The largest gain up to ``kp_max_Nms_per_rad`` whose loop, on the design plant with the design
torque path (the one the strategy's Smith predictor models, the plant's own by default), is
closed-loop stable with ``|GM| >= gain_margin_min_db``, ``|PM| >= phase_margin_min_deg`` and
peak sensitivity ``Ms <= peak_sensitivity_max`` (loop broken at the engine-torque input,
:mod:`throttlectl.evaluation.margins`). Defaults 6 dB, 45 deg and 2, the usual single-loop
targets; the ``Ms`` bound matters: on ``genta_ex31_1_hev`` the gain 9 N m s/rad keeps
GM = 10.6 dB and PM = 75 deg at the crossovers but passes within 0.09 of -1 between them
(``Ms`` = 10.9). The gains tried are ``kp_max * r^i``,
``r = 0.9``, ``i = 0 .. 43`` (down to 1 % of ``kp_max``): ``kp_max`` itself if it meets the
targets, else the boundary between admissible and inadmissible gains by bisection on the grid
(a small gain always meets them: ``L -> 0``; the bisection assumes the admissible gains form one
interval from 0, and the gain returned always meets the targets).

Why: the speed difference an ECU samples at 100 Hz contains the driveline's modes above the
Nyquist frequency, aliased (Example 31.1: the 57 Hz mode at 43 Hz); a fixed gain of 10 N m s/rad
makes that aliased loop unstable on ``genta_ex31_1`` and ``genta_ex31_1_si`` (spectral radius
1.036, bounded in the simulation only by the torque limits) and, through the e-machine's fast path
without a lead, on ``genta_ex31_1_hev`` (a 20 Hz limit cycle).
"""

from __future__ import annotations

from throttlectl.errors import ControllerFileError

GAIN_MARGIN_MIN_DB = 6.0
PHASE_MARGIN_MIN_DEG = 45.0
PEAK_SENSITIVITY_MAX = 2.0
RATIO = 0.9
STEPS = 44
SEARCH_FREQUENCIES = 1200
"""Frequency points of each margin evaluation of the search (the analysis uses more)."""


def margin_gain(build, plant, torque_path, kp_max: float, gain_margin_min_db: float,
                phase_margin_min_deg: float, peak_sensitivity_max: float, source: str):
    """The active damping of the largest admissible gain (module docstring).

    Parameters
    ----------
    build : callable
        ``build(kp) -> ActiveDamping``.
    plant : Plant
        Design plant.
    torque_path : TorquePath
        The design torque path.
    kp_max : float
        Largest gain considered [N m s/rad].
    gain_margin_min_db, phase_margin_min_deg, peak_sensitivity_max : float
        Targets [dB], [deg], [-].
    source : str
        Controller file, for the error.

    Returns
    -------
    (ActiveDamping, LoopMargins)
    """
    from throttlectl.evaluation.margins import frequency_grid, strategy_margins

    def admissible(i):
        strategy = build(kp_max * RATIO**i)
        omega = frequency_grid(strategy.sample_time_s, SEARCH_FREQUENCIES)
        m = strategy_margins(strategy, plant, torque_path, omega)
        ok = m.meets(gain_margin_min_db, phase_margin_min_deg, peak_sensitivity_max)
        return (strategy, m) if ok else None

    found = admissible(0)
    if found is not None:
        return found
    lo, low = STEPS - 1, admissible(STEPS - 1)     # lo: admissible, hi: not
    hi = 0
    while low is not None and lo - hi > 1:
        mid = (lo + hi) // 2
        got = admissible(mid)
        if got is None:
            hi = mid
        else:
            lo, low = mid, got
    if low is not None:
        return low
    raise ControllerFileError(source, "parameters.kp_Nms_per_rad",
                              f"\"auto\": no gain in [{kp_max * RATIO**(STEPS - 1):.3g}, "
                              f"{kp_max:g}] N m s/rad gives a stable loop with |GM| >= "
                              f"{gain_margin_min_db:g} dB, |PM| >= {phase_margin_min_deg:g} "
                              f"deg and Ms <= {peak_sensitivity_max:g} on {getattr(plant, 'name', 'the plant')}; lower the targets "
                              "or give the gain")
