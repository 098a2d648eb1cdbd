"""The calibrated values of built strategies, as a calibration engineer reads them.

Read from the strategy objects the pipeline built (so ``"auto"`` values are shown resolved, as
designed on the plant), never re-derived: a notch's centre frequency and damping from its
prototype's zeros and its pole damping from the poles (``s^2 + 2 zeta w s + w^2``); a shaper's
impulse times and gains; an active-damping loop's gains, Smith lead and whether the gain was
chosen automatically (with the margins it was chosen by); the MPC / LQG weights and limits.
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np


def _pair(roots) -> tuple[float, float] | None:
    """Natural frequency [Hz] and damping [-] of the complex pair among ``roots``."""
    roots = [complex(r) for r in np.atleast_1d(roots) if abs(complex(r).imag) > 1e-9]
    if not roots:
        return None
    r = roots[0]
    wn = abs(r)
    return wn / (2 * math.pi), -r.real / wn


#: The MPC / LQG settings in a calibrator's words (other fields: their identifier without unit).
_SETTING_NAMES = {
    "horizon": "prediction horizon N", "accel_weight": "acceleration tracking weight q_a",
    "oscillation_weight": "shaft-torque weight q_tau", "move_weight": "move weight rho",
    "torque_min_Nm": "torque request min", "torque_max_Nm": "torque request max",
    "rate_max_Nm_per_s": "torque rate limit", "jerk_max_mps3": "jerk limit (soft)",
    "shaft_torque_max_Nm": "shaft torque limit (soft)",
    "slack_weight": "slack weight w2 (quadratic)", "slack_linear_weight": "slack weight w1 (linear)",
    "fast_move_weight": "fast-path move weight rho_f", "fast_weight": "fast-path use weight q_c",
}


def calibration(strategy) -> list[tuple[str, object, str]]:
    """``(parameter, value, unit)`` rows of one built strategy (module docstring)."""
    rows: list[tuple[str, object, str]] = []
    shaper = getattr(strategy, "shaper", None)
    if shaper is not None:
        rows.append(("shaper kind", shaper.kind.upper(), ""))
        rows.append(("design frequency", shaper.natural_frequency_hz, "Hz"))
        rows.append(("design damping", shaper.damping_ratio, "-"))
        rows.append(("impulse times", ", ".join(f"{1e3 * t:.2f}" for t in shaper.times_s), "ms"))
        rows.append(("impulse gains", ", ".join(f"{a:.4f}" for a in shaper.amplitudes), "-"))
        residual = getattr(strategy, "design_residual_pct", None)
        if residual is not None:
            rows.append(("residual at the design mode, sampled", residual, "%"))
        return rows
    proto = getattr(strategy, "prototype", None)
    if proto is not None and hasattr(strategy, "sos") and not strategy.sos:
        return [("pass-through (no filter)", "", "")]
    if proto is not None and hasattr(strategy, "sos"):
        zeros, poles = _pair(proto.zeros()), _pair(proto.poles())
        if zeros and poles and "notch" in strategy.name:
            rows += [("notch frequency", zeros[0], "Hz"), ("notch zero damping", zeros[1], "-"),
                     ("pole damping (width)", poles[1], "-"),
                     ("depth (zero / pole damping)", zeros[1] / poles[1], "-")]
        else:
            real = sorted(abs(complex(p)) / (2 * math.pi) for p in np.atleast_1d(proto.poles()))
            if real:
                rows.append(("pole frequencies", ", ".join(f"{f:.3g}" for f in real), "Hz"))
            if poles:
                rows.append(("complex pole damping", poles[1], "-"))
        rows.append(("sections (SOS)", len(strategy.sos), ""))
        return rows
    if hasattr(strategy, "kp"):  # active damping
        auto = "(auto gain)" in strategy.name
        rows += [("Kp on engine - wheel speed" + (" (auto)" if auto else ""), strategy.kp,
                  "N m s/rad"),
                 ("Kd on its rate", strategy.kd, "N m s²/rad"),
                 ("Smith lead", getattr(strategy, "prediction_steps", None), "ECU samples"),
                 ("air-path lead", getattr(strategy, "air_prediction_steps", None), "ECU samples"),
                 ("uses fast path", getattr(strategy, "uses_fast_path", None), "")]
        m = getattr(strategy, "design_margins", None)
        if m is not None:
            rows += [("design gain margin", m.gain_margin_db, "dB"),
                     ("design phase margin", m.phase_margin_deg, "deg"),
                     ("design peak sensitivity", m.peak_sensitivity, "-")]
        return rows
    settings = getattr(strategy, "settings", None)
    if settings is not None:  # MPC and LQG
        backend = getattr(strategy, "backend", None)
        if backend is not None:
            rows.append(("QP backend", type(backend).__name__.replace("Backend", ""), ""))
        units = {"horizon": "ECU samples", "accel_weight": "1/(m/s²)²",
                 "oscillation_weight": "1/(N m)²", "move_weight": "1/(N m)²",
                 "fast_move_weight": "1/(N m)²", "fast_weight": "1/(N m)²",
                 "slack_weight": "-", "slack_linear_weight": "-"}
        from throttlectl.reporting.labels import name_of, unit_of

        for f in fields(settings):
            value = getattr(settings, f.name)
            unit = units.get(f.name) or unit_of(f.name)
            name = _SETTING_NAMES.get(f.name) or name_of(f.name).lower()
            rows.append((name, value, unit))
        rows.append(("uses fast path", getattr(strategy, "uses_fast_path", None), ""))
        return rows
    for attr, unit in (("rising_rate_Nm_per_s", "N m/s"), ("falling_rate_Nm_per_s", "N m/s")):
        if hasattr(strategy, attr):
            rows.append((attr.rsplit("_Nm", 1)[0].replace("_", " "), getattr(strategy, attr),
                         unit))
    return rows
