"""Human labels of score keys and quantities: the ONE table that report tables and figure axes use.

``LABELS[key] = (name, unit)``; :func:`label` gives ``"name [unit]"``, e.g.
``label("residual_wd_rms_mps2") == "Residual vibration, tip-in (Wd r.m.s.) [m/s²]"``. A key not in
the table falls back to a label derived from its unit suffix (``_mps2`` -> m/s², ...), so a new
score is never shown as a bare identifier with a wrong unit.
"""

from __future__ import annotations

LABELS: dict[str, tuple[str, str]] = {
    # comfort, ISO 2631-1 on the seat (evaluation.comfort, evaluation.seat)
    "iso_wd_rms_mps2": ("Seat vibration (Wd r.m.s.)", "m/s²"),
    "iso_wc_rms_mps2": ("Seat-back vibration (Wc r.m.s.)", "m/s²"),
    "vdv_mps175": ("Vibration dose value (Wd)", "m/s^1.75"),
    "mtvv_mps2": ("Max. transient vibration value (Wd)", "m/s²"),
    # residual vibration against the rigid-car reference (evaluation.residual)
    "residual_wd_rms_mps2": ("Residual vibration, tip-in (Wd r.m.s.)", "m/s²"),
    "residual_vdv_mps175": ("Residual vibration dose, tip-in (Wd VDV)", "m/s^1.75"),
    "residual_wc_rms_mps2": ("Residual seat-back vibration, tip-in (Wc r.m.s.)", "m/s²"),
    "residual_wd_rms_tip_out_mps2": ("Residual vibration, tip-out (Wd r.m.s.)", "m/s²"),
    "residual_vdv_tip_out_mps175": ("Residual vibration dose, tip-out (Wd VDV)", "m/s^1.75"),
    "residual_wc_rms_tip_out_mps2": ("Residual seat-back vibration, tip-out (Wc r.m.s.)", "m/s²"),
    # the book's measure (evaluation.shape)
    "p2p_seat_accel_mps2": ("Peak-to-peak seat acceleration, tip-in", "m/s²"),
    "p2p_seat_back_mps2": ("Peak-to-peak seat-back acceleration, tip-in", "m/s²"),
    "p2p_seat_accel_tip_out_mps2": ("Peak-to-peak seat acceleration, tip-out", "m/s²"),
    "p2p_seat_back_tip_out_mps2": ("Peak-to-peak seat-back acceleration, tip-out", "m/s²"),
    "peak_jerk_mps3": ("Peak jerk", "m/s³"),
    "overshoot": ("Overshoot", "-"),
    "decay_ratio": ("Decay ratio", "-"),
    "tip_in_frequency_hz": ("Oscillation frequency, tip-in", "Hz"),
    "tip_out_frequency_hz": ("Oscillation frequency, tip-out", "Hz"),
    "response_time_s": ("Response time (90 % of the demanded change)", "s"),
    # loop margins (studies.loop_analysis)
    "gain_margin_db": ("Gain margin", "dB"),
    "phase_crossover_hz": ("Phase crossover", "Hz"),
    "phase_margin_deg": ("Phase margin", "deg"),
    "gain_crossover_hz": ("Gain crossover", "Hz"),
    "delay_margin_s": ("Delay margin", "s"),
    "peak_sensitivity": ("Peak sensitivity Ms", "-"),
    "peak_sensitivity_hz": ("Frequency of Ms", "Hz"),
    "spectral_radius": ("Closed-loop spectral radius", "-"),
    "disk_margin.alpha": ("Disk margin alpha", "-"),
    "disk_margin.gain_margin_db": ("Disk gain margin", "dB"),
    "disk_margin.phase_margin_deg": ("Disk phase margin", "deg"),
    # robustness (studies.robustness)
    "unhealthy_fraction": ("Unhealthy runs", "%"),
    # signals and axes
    "engine_speed_rpm": ("Engine speed", "rpm"),
    "engine_torque_Nm": ("Engine torque", "N m"),
    "seat_accel_mps2": ("Seat acceleration", "m/s²"),
    "vehicle_accel_mps2": ("Vehicle acceleration", "m/s²"),
    "time_s": ("Time", "s"),
    "frequency_hz": ("Frequency", "Hz"),
}

#: Unit suffixes of identifiers (the project's one spelling) -> printed unit, longest first.
SUFFIX_UNITS = (("_Nm_per_rad", "N m/rad"), ("_Nms_per_rad", "N m s/rad"),
                ("_Nms2_per_rad", "N m s²/rad"), ("_Nm_per_s", "N m/s"), ("_kgpm3", "kg/m³"),
                ("_K_s2pm2", "s²/m²"), ("_kgm2", "kg m²"), ("_mps175", "m/s^1.75"),
                ("_mps2", "m/s²"), ("_mps3", "m/s³"), ("_mps", "m/s"), ("_Nm", "N m"),
                ("_N", "N"), ("_kg", "kg"), ("_m2", "m²"), ("_m", "m"), ("_rpm", "rpm"),
                ("_radps", "rad/s"), ("_rad", "rad"), ("_hz", "Hz"), ("_Hz", "Hz"),
                ("_deg", "deg"), ("_db", "dB"), ("_s", "s"), ("_Cx", "-"), ("_f0", "-"))


def unit_of(key: str) -> str:
    """The unit of ``key``: from :data:`LABELS`, else from its suffix (``""`` if none)."""
    if key in LABELS:
        return LABELS[key][1]
    leaf = key.rsplit(".", 1)[-1]
    for suffix, unit in SUFFIX_UNITS:
        if leaf.endswith(suffix):
            return unit
    return ""


def name_of(key: str) -> str:
    """The human name of ``key`` without its unit."""
    if key in LABELS:
        return LABELS[key][0]
    leaf = key.rsplit(".", 1)[-1]
    for suffix, _unit in SUFFIX_UNITS:
        if leaf.endswith(suffix) and len(leaf) > len(suffix):
            leaf = leaf[: -len(suffix)]
            break
    text = leaf.replace("_", " ")
    return text[:1].upper() + text[1:]


def label(key: str) -> str:
    """``"name [unit]"`` (no brackets for a unitless key outside the table)."""
    unit = unit_of(key)
    return f"{name_of(key)} [{unit}]" if unit else name_of(key)
