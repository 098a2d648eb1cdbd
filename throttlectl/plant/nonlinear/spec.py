"""The ``[nonlinear]`` table of a plant file, read and validated into small dataclasses.

The linear part of the file (nodes, elements, ``[tire]``, ``[vehicle]``) stays the linear plant of
Eq. 31.54; ``[nonlinear]`` says which of its elements behave otherwise and how. Every value is on
the element's own shaft, in SI units with the unit in the key's name (as in the rest of the file).
The format is documented in ``plants/genta_ex31_1_nonlinear.toml``.

Every error names the file and the field (:class:`~throttlectl.errors.PlantFileError`); unknown
keys are errors with a suggestion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from throttlectl.errors import PlantFileError
from throttlectl.io.tablereader import TableReader, check_number
from throttlectl.plant.ranges import check_range, plausible
from throttlectl.plant.spec_network import GROUND

if TYPE_CHECKING:  # annotations only: plant.spec calls this module while it parses
    from throttlectl.plant.spec import PlantSpec

ROAD_LOAD_MODES = ("speed", "held", "constant", "none")
TIRE_MODELS = ("fixed", "linear", "magic_formula")
ELEMENT_KINDS = ("clutch_damper", "backlash")
DEFAULT_MAX_STEP_S = 1.25e-4
DEFAULT_LOW_SPEED_MPS = 0.5


@dataclass(frozen=True)
class ClutchDamperSpec:
    """Multi-stage clutch damper with dry-friction hysteresis (Fig. 31.12), on its own shaft.

    Attributes
    ----------
    drive_breakpoints, coast_breakpoints : tuple of float
        Twist magnitudes where the stiffness changes [rad], increasing, > 0; ``len = stages - 1``.
        Drive is positive twist (first node ahead of the second), coast negative.
    drive_stiffness, coast_stiffness : tuple of float
        Stiffness of each stage [N m/rad], > 0.
    friction_torque : float
        Sliding friction torque ``T_c`` on the drive side [N m] (half the height of the loop of
        Fig. 31.12b), >= 0.
    coast_friction_torque : float or None
        ``T_c`` on the coast side [N m]; None: the same as the drive side. Across the first stage
        (from ``-coast_breakpoints[0]`` to ``drive_breakpoints[0]``) ``T_c`` blends linearly
        from one to the other, so the friction torque stays continuous (real dampers have a
        low-hysteresis pre-damper and different hysteresis in drive and coast).
    presliding_stiffness : float
        Stiffness ``sigma_0`` of the elasto-plastic friction element before it slides [N m/rad].
    presliding_damping : float
        Damping ``sigma_1`` of the pre-sliding deflection [N m s/rad], >= 0.
    breakaway_fraction : float
        ``z_ba / z_ss`` of the elasto-plastic model, in (0, 1): below it the friction element is
        purely elastic (true stick, no drift).
    """

    drive_breakpoints: tuple[float, ...]
    drive_stiffness: tuple[float, ...]
    coast_breakpoints: tuple[float, ...]
    coast_stiffness: tuple[float, ...]
    friction_torque: float = 0.0
    presliding_stiffness: float = 0.0
    presliding_damping: float = 0.0
    breakaway_fraction: float = 0.8
    coast_friction_torque: float | None = None

    kind = "clutch_damper"

    @property
    def coast_friction(self) -> float:
        return self.friction_torque if self.coast_friction_torque is None else \
            self.coast_friction_torque

    @property
    def has_friction(self) -> bool:
        return self.friction_torque > 0 or self.coast_friction > 0

    def sliding_torque(self, twist: float) -> float:
        """``T_c`` at ``twist`` [N m] (numpy scalar version of the blend)."""
        lo, hi = -self.coast_breakpoints[0], self.drive_breakpoints[0]
        s = min(1.0, max(0.0, (twist - lo) / (hi - lo)))
        return self.coast_friction + s * (self.friction_torque - self.coast_friction)

    def spring_torque(self, twist: float) -> float:
        """Torque of the stage springs at ``twist`` [rad] -> [N m] (numpy scalar version)."""
        return (piecewise_torque(max(twist, 0.0), self.drive_breakpoints, self.drive_stiffness)
                - piecewise_torque(max(-twist, 0.0), self.coast_breakpoints,
                                   self.coast_stiffness))

    def stage_stiffness(self, twist: float) -> float:
        """Tangent stiffness of the stage the twist is in [N m/rad]."""
        side = (self.drive_breakpoints, self.drive_stiffness) if twist >= 0 else (
            self.coast_breakpoints, self.coast_stiffness)
        stage = sum(abs(twist) > b for b in side[0])
        return side[1][stage]


@dataclass(frozen=True)
class BacklashSpec:
    """A clearance in series with a spring element: a dead zone of total width ``gap``.

    Attributes
    ----------
    gap : float
        Total clearance [rad] on the element's shaft, >= 0 (the element carries no torque while
        ``|twist| < gap / 2``).
    contact_damping : float
        Viscous damping in contact [N m s/rad], added to the element's own damping; both act
        only in contact.
    damping_ramp : float
        Penetration [rad] over which the contact damping grows from 0 to its full value, so that
        the contact torque is continuous at impact (no force step to integrate).
    """

    gap: float
    contact_damping: float = 0.0
    damping_ramp: float = 1e-4

    kind = "backlash"


@dataclass(frozen=True)
class TireSpec:
    """Longitudinal tire model of the tire contacts.

    Attributes
    ----------
    model : {"fixed", "linear", "magic_formula"}
        ``fixed``: Eq. 31.38-31.41 with ``c_p`` at the operating speed (the linear plant);
        ``linear``: ``F_x = b F_z sigma`` with ``c_p`` following the actual speed;
        ``magic_formula``: ``F_x = F_z D sin(C atan(B s - E (B s - atan(B s))))`` with
        ``B = b / (C D)`` (same slope at zero slip as the linear model), speed following.
    peak_D, shape_C, curvature_E : float
        Magic-formula coefficients (peak friction, shape, curvature).
    """

    model: str = "fixed"
    peak_D: float = 1.0
    shape_C: float = 1.65
    curvature_E: float = 0.0


@dataclass(frozen=True)
class EngineDragSpec:
    """Engine friction/drag torque ``T_0 sgn(Omega) + c_1 Omega + c_2 Omega |Omega|`` [N m]."""

    constant: float = 0.0
    viscous: float = 0.0
    quadratic: float = 0.0

    @property
    def active(self) -> bool:
        return bool(self.constant or self.viscous or self.quadratic)


@dataclass(frozen=True)
class NonlinearSpec:
    """Everything ``[nonlinear]`` says, validated.

    Attributes
    ----------
    elements : dict of str -> ClutchDamperSpec or BacklashSpec
        Keyed by the name of the linear element they replace.
    tire : TireSpec
    engine_drag : EngineDragSpec
    road_load : {"speed", "held", "constant", "none"}
        ``speed``: ``A + B V^2 + C V^4`` at the actual speed, inside the integration;
        ``held``: evaluated at the start of each ECU period and held (as the linear simulator);
        ``constant``: the initial steady value; ``none``.
    max_step_s : float
        Largest internal RK4 step [s].
    low_speed_mps : float
        Regularisation speed ``V_0`` [m/s]: the tire relaxation uses ``sqrt(V^2 + V_0^2)`` and
        the road load's sign ``tanh(V / (0.1 V_0))``.
    """

    elements: dict = field(default_factory=dict)
    tire: TireSpec = TireSpec()
    engine_drag: EngineDragSpec = EngineDragSpec()
    road_load: str = "speed"
    max_step_s: float = DEFAULT_MAX_STEP_S
    low_speed_mps: float = DEFAULT_LOW_SPEED_MPS

    @classmethod
    def all_off(cls, road_load: str = "held") -> NonlinearSpec:
        """No nonlinearity: the plant of Eq. 31.54 (the road load held as the linear simulator)."""
        return cls(road_load=road_load)


# ---------------------------------------------------------------------------------------------
def piecewise_torque(magnitude: float, breakpoints, stiffness) -> float:
    """Torque of a piecewise-linear spring at a twist magnitude >= 0 (one side of Fig. 31.12a)."""
    edges = (0.0, *breakpoints, math.inf)
    return sum(k * max(0.0, min(magnitude, hi) - lo)
               for k, lo, hi in zip(stiffness, edges[:-1], edges[1:]))


def parse_nonlinear(spec: PlantSpec) -> NonlinearSpec:
    """Validate ``spec.nonlinear`` (the raw ``[nonlinear]`` table) against the plant's elements.

    Parameters
    ----------
    spec : PlantSpec
        A plant file read by :func:`throttlectl.plant.spec.load_plant_spec`.

    Returns
    -------
    NonlinearSpec
        :meth:`NonlinearSpec.all_off` with the road load at the actual speed when the file has
        no ``[nonlinear]`` table.

    Raises
    ------
    PlantFileError
        Naming the file and the field.
    """
    source = spec.path
    if spec.nonlinear is None:
        return NonlinearSpec(road_load="speed")
    top = TableReader(spec.nonlinear, "nonlinear", source, PlantFileError)
    road_load = top.string("road_load", "speed", choices=ROAD_LOAD_MODES)
    # The RK4 steps of one output step are unrolled into one CasADi function: max_step_s = 1e-12
    # asked for 8.6 GB (std::bad_alloc), hence the lower bound.
    max_step = _nl(top, "max_step_s", DEFAULT_MAX_STEP_S, positive=True)
    low_speed = _nl(top, "low_speed_mps", DEFAULT_LOW_SPEED_MPS, positive=True)

    tire = TireSpec()
    tr = top.subtable("tire", None)
    if tr is not None:
        model = tr.string("model", "magic_formula", choices=TIRE_MODELS)
        tire = TireSpec(model=model, peak_D=_nl(tr, "peak_D", 1.0, positive=True),
                        shape_C=tr.number("shape_C", 1.65, positive=True, maximum=2.0),
                        curvature_E=_nl(tr, "curvature_E", 0.0))
        tr.done()
        if model != "fixed" and not any(e.type == "tire_contact" for e in spec.elements):
            tr.fail("model", "the plant has no tire_contact element for the tire model to act on")

    drag = EngineDragSpec()
    ed = top.subtable("engine_drag", None)
    if ed is not None:
        drag = EngineDragSpec(constant=_nl(ed, "constant_Nm", 0.0, nonnegative=True),
                              viscous=_nl(ed, "viscous_Nms_per_rad", 0.0, nonnegative=True),
                              quadratic=_nl(ed, "quadratic_Nms2_per_rad2", 0.0,
                                            nonnegative=True))
        ed.done()

    elements: dict = {}
    table = top.subtable("elements", None)
    if table is not None:
        by_name = {e.name: e for e in spec.elements}
        for name in list(table.table):
            sub = table.subtable(name)
            if name not in by_name:
                import difflib

                close = difflib.get_close_matches(name, by_name, n=2, cutoff=0.5)
                hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
                table.fail(name, f"no element {name!r} in [[elements]]{hint} "
                           f"(elements: {', '.join(by_name)})")
            el = by_name[name]
            kind = sub.string("type", choices=ELEMENT_KINDS)
            if el.type not in ("spring", "spring_damper"):
                sub.fail("type", f"a {kind} replaces a spring; element {name!r} is a {el.type}")
            massless = {n.name for n in spec.nodes if n.massless}
            touching = [n for n in el.nodes if n in massless or n == GROUND]
            if touching:
                sub.fail("type", f"element {name!r} touches {touching[0]!r}: nonlinear elements "
                         "must join two nodes with inertia")
            elements[name] = (_parse_clutch(sub) if kind == "clutch_damper"
                              else _parse_backlash(sub))
            sub.done()
        table.done()
    top.done()
    return NonlinearSpec(elements=elements, tire=tire, engine_drag=drag, road_load=road_load,
                         max_step_s=max_step, low_speed_mps=low_speed)


def _nl(reader: TableReader, key: str, default=None, *, range_key: str | None = None, **signs):
    """A number of ``[nonlinear]`` held to its plausible range (:mod:`throttlectl.plant.ranges`)."""
    args = () if default is None else (default,)
    return plausible(reader, key, *args, range_key=f"nonlinear.{range_key or key}", **signs)


def _number_list(reader: TableReader, key: str, length: int | None = None, *,
                 range_key: str) -> tuple[float, ...]:
    value = reader.raw(key)
    if not isinstance(value, list) or not value:
        reader.fail(key, f"must be a non-empty array of numbers, found {value!r}")
    if length is not None and len(value) != length:
        reader.fail(key, f"must have {length} entries (one per stage), found {len(value)}")
    return tuple(check_range(check_number(v, reader.field(f"{key}[{i}]"), reader.source,
                                          PlantFileError, positive=True),
                             f"nonlinear.{range_key}", reader.field(f"{key}[{i}]"), reader.source)
                 for i, v in enumerate(value))


def _parse_clutch(r: TableReader) -> ClutchDamperSpec:
    sides = {}
    for side in ("drive", "coast"):
        brk = _number_list(r, f"{side}_breakpoints_rad", range_key="breakpoint_rad")
        if any(b2 <= b1 for b1, b2 in zip(brk, brk[1:])):
            r.fail(f"{side}_breakpoints_rad", f"breakpoints must increase strictly, found "
                   f"{list(brk)}")
        k = _number_list(r, f"{side}_stiffness_Nm_per_rad", len(brk) + 1,
                         range_key="stage_stiffness_Nm_per_rad")
        sides[side] = (brk, k)
    if r.has("friction_torque_Nm") and (r.has("drive_friction_torque_Nm")
                                         or r.has("coast_friction_torque_Nm")):
        r.fail("friction_torque_Nm", "give friction_torque_Nm (both sides) or "
               "drive_friction_torque_Nm and coast_friction_torque_Nm, not both")
    if r.has("friction_torque_Nm"):
        friction = _nl(r, "friction_torque_Nm", nonnegative=True)
        coast_friction = friction
    else:
        friction = _nl(r, "drive_friction_torque_Nm", 0.0, nonnegative=True,
                       range_key="friction_torque_Nm")
        coast_friction = _nl(r, "coast_friction_torque_Nm", 0.0, nonnegative=True,
                             range_key="friction_torque_Nm")
    k_max = max(max(sides["drive"][1]), max(sides["coast"][1]))
    sigma0 = _nl(r, "presliding_stiffness_Nm_per_rad", 20.0 * k_max, positive=True)
    sigma1 = _nl(r, "presliding_damping_Nms_per_rad", 0.0, nonnegative=True)
    beta = r.number("breakaway_fraction", 0.8, positive=True)
    if not beta < 1.0:
        r.fail("breakaway_fraction", f"must be < 1 (z_ba < z_ss), found {beta:g}")
    spec = ClutchDamperSpec(sides["drive"][0], sides["drive"][1], sides["coast"][0],
                            sides["coast"][1], friction, sigma0, sigma1, beta, coast_friction)
    # The friction sits in parallel with the springs: if it were above the torque the springs
    # carry at the last breakpoint of a side, the damper would stay locked over its whole working
    # range on that side and the stages would never be used.
    for side, value in (("drive", friction), ("coast", coast_friction)):
        brk, _ = sides[side]
        limit = piecewise_torque(brk[-1], brk, sides[side][1])
        if value >= limit:
            key = "friction_torque_Nm" if r.has("friction_torque_Nm") else f"{side}_friction_torque_Nm"
            r.fail(key, f"{value:g} N m is not below the torque the {side} "
                   f"stages transmit at their last breakpoint ({limit:.3g} N m at {brk[-1]:g} "
                   "rad): the springs would never deflect")
    if max(friction, coast_friction) > 0 and sigma0 <= k_max:
        r.fail("presliding_stiffness_Nm_per_rad", f"{sigma0:g} N m/rad must exceed the stiffest "
               f"stage ({k_max:g}) for the friction element to model sticking")
    return spec


def _parse_backlash(r: TableReader) -> BacklashSpec:
    gap = r.number("gap_rad")
    if gap < 0:
        r.fail("gap_rad", f"backlash must be >= 0, found {gap:g}")
    check_range(gap, "nonlinear.gap_rad", r.field("gap_rad"), r.source)
    return BacklashSpec(gap=gap,
                        contact_damping=_nl(r, "contact_damping_Nms_per_rad", 0.0,
                                            nonnegative=True),
                        damping_ramp=_nl(r, "damping_ramp_rad", 1e-4, positive=True))
