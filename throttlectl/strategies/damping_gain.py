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

Speed (issue 15): the candidates of one search share one resolvent. The loop's matrices are affine
in the gain (:func:`throttlectl.strategies.linear_form.active_damping_controller`: ``g = Kp +
Kd / Ts`` enters linearly), ``A(Kp) = A_0 + (Kp - Kp_0) P Q^T`` with ``P Q^T`` of low rank
``r`` (the request columns), so with ``R(z) = (z I - A_0)^-1`` evaluated once on the grid
(one batched solve with ``1 + r`` right-hand sides), every candidate's frequency response is

    L(z) = C (R B + d R P (I - d Q^T R P)^-1 Q^T R B) + D,    d = Kp - Kp_0

(Woodbury), an ``r x r`` solve per frequency. The margins then follow
:func:`throttlectl.evaluation.margins.margins` on that response: the same grid, the same
crossing detection as ``control.stability_margins`` (a sign change of ``angle(-L)`` with
``Re L <= 0``, of ``|L| - 1``), each crossing refined by ``brentq`` on the exact response (one
``n x n`` solve per evaluation) where python-control refines a spline of the grid; the disk margin
from ``S = 1 / (1 + L)`` on the grid (python-control's formula, ``skew = 0``). A candidate whose
margins lie within :data:`DECISION_BAND` of a target, or whose matrices do not follow the affine
form (or whose fast evaluation fails: a pole on the grid, a crossing the exact response does not
bracket), is decided by the reference evaluation
(:func:`~throttlectl.evaluation.margins.strategy_margins`), so the gain chosen is the reference
search's (tested on every bundled feedback plant at many operating points); the reported margins
agree with the reference ones to ~1e-6 (tested).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from throttlectl.errors import ControllerFileError

GAIN_MARGIN_MIN_DB = 6.0
PHASE_MARGIN_MIN_DEG = 45.0
PEAK_SENSITIVITY_MAX = 2.0
RATIO = 0.9
STEPS = 44
SEARCH_FREQUENCIES = 1200
"""Frequency points of each margin evaluation of the search (the analysis uses more)."""
DECISION_BAND = {"gain_margin_db": 0.05, "phase_margin_deg": 0.5, "peak_sensitivity": 1e-6}
"""How near a target [dB], [deg], [-] the fast margins hand the decision to the reference
evaluation. The two differ by python-control's spline of the grid: ~1e-6 dB / deg on smooth
loops, 9e-4 dB at a sharp aliased mode near the Nyquist frequency (tests); ``Ms`` is read off
the same grid by both (~1e-10 apart)."""
AFFINE_TOL = 1e-9
"""Relative mismatch above which a candidate's loop is taken as not affine in the gain."""


def margin_gain(build, plant, torque_path, kp_max: float, gain_margin_min_db: float,
                phase_margin_min_deg: float, peak_sensitivity_max: float, source: str,
                fast: bool = True):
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
    fast : bool
        Evaluate the candidates from one shared resolvent (module docstring); False: every
        candidate by :func:`~throttlectl.evaluation.margins.strategy_margins` (the reference
        the fast search is tested against).

    Returns
    -------
    (ActiveDamping, LoopMargins)
    """
    from throttlectl.evaluation.margins import frequency_grid, strategy_margins

    targets = (gain_margin_min_db, phase_margin_min_deg, peak_sensitivity_max)
    loop = None

    def admissible(i):
        nonlocal loop
        strategy = build(kp_max * RATIO**i)
        omega = frequency_grid(strategy.sample_time_s, SEARCH_FREQUENCIES)
        m = None
        if fast and kp_max > 0:
            if loop is None:
                loop = CandidateLoops(build, kp_max, plant, torque_path, omega, strategy)
            m = loop.decided_margins(strategy, targets)
        if m is None:
            m = strategy_margins(strategy, plant, torque_path, omega)
        ok = m.meets(*targets)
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


class CandidateLoops:
    """The loops ``L(Kp)`` of one gain search from one resolvent (module docstring).

    Parameters
    ----------
    build : callable
        ``build(kp) -> ActiveDamping``.
    kp0 : float
        The gain of the base loop ``A_0`` [N m s/rad] (the search's first candidate).
    plant, torque_path
        Design plant and torque path.
    omega : ndarray
        The search's frequency grid [rad/s].
    strategy : ActiveDamping, optional
        ``build(kp0)``, if already built.
    """

    def __init__(self, build, kp0: float, plant, torque_path, omega: np.ndarray,
                 strategy=None):
        from throttlectl.evaluation.margins import RIGID_TOL, plant_loop_model

        base = build(kp0) if strategy is None else strategy
        self.kp0 = float(kp0)
        self.G = plant_loop_model(plant, base.sample_time_s, torque_path,
                                  getattr(base, "uses_fast_path", False))
        self.rigid = int(np.sum(np.abs(np.linalg.eigvals(self.G.A) - 1.0) < RIGID_TOL))
        self.omega = np.asarray(omega, dtype=float)
        self.dt = float(self.G.dt)
        self.z = np.exp(1j * self.omega * self.dt)
        A0, B, C0, D0 = self._matrices(base)
        probe = self._matrices(build(0.5 * kp0))
        self.A0, self.B, self.C0, self.D0 = A0, B, C0, D0
        self.A1 = (probe[0] - A0) / (-0.5 * kp0)         # dA / dKp
        self.C1 = (probe[2] - C0) / (-0.5 * kp0)
        self.D1 = (probe[3] - D0) / (-0.5 * kp0)
        u, s, vt = np.linalg.svd(self.A1)
        r = int(np.sum(s > 1e-12 * max(s[0], 1e-300))) if s.size else 0
        self.P, self.Q = u[:, :r] * s[:r], vt[:r].T        # A1 = P Q^T
        rhs = np.concatenate([B, self.P], axis=1)
        # R(z) [B P] in the coordinates of the complex Schur form A_0 = U T U^H: one
        # triangular system per frequency, solved for the whole grid at once by back
        # substitution (O(n^2) per frequency where a dense solve is O(n^3)).
        T, U = scipy.linalg.schur(A0, output="complex")
        self.U = U
        Y = _triangular_resolvent(T, U.conj().T @ rhs, self.z)
        self.RB, self.RP = Y[:, :, 0], Y[:, :, 1:]          # (F, n), (F, n, r), Schur coords
        QtU = self.Q.T @ U                                    # (r, n)
        self.QtRB = self.RB @ QtU.T                           # (F, r)
        self.QtRP = np.matmul(QtU, self.RP)                   # (F, r, r)

    def _matrices(self, strategy):
        from throttlectl.evaluation.margins import loop_transfer

        L = loop_transfer(self.G, strategy.linear_controller())
        return (np.asarray(L.A, dtype=float), np.asarray(L.B, dtype=float),
                np.asarray(L.C, dtype=float), np.asarray(L.D, dtype=float))

    def response(self, strategy):
        """``(L(z) on the grid, (A, B, C, D))`` of a candidate, or None if its loop does not
        follow the affine form (then the caller uses the reference evaluation)."""
        A, B, C, D = self._matrices(strategy)
        d = float(strategy.kp) - self.kp0
        scale = 1.0 + np.max(np.abs(self.A0))
        if (A.shape != self.A0.shape or not np.array_equal(B, self.B)
                or np.max(np.abs(A - self.A0 - d * self.A1)) > AFFINE_TOL * scale
                or np.max(np.abs(C - self.C0 - d * self.C1)) > AFFINE_TOL * (
                    1.0 + np.max(np.abs(self.C0)))
                or np.max(np.abs(D - self.D0 - d * self.D1)) > AFFINE_TOL * (
                    1.0 + np.max(np.abs(self.D0)))):
            return None
        x = self.RB
        if d != 0.0 and self.P.shape[1]:
            r = self.P.shape[1]
            try:
                T = np.linalg.solve(np.eye(r) - d * self.QtRP, self.QtRB[:, :, None])
            except np.linalg.LinAlgError:   # a closed-loop pole on the grid: the reference
                return None
            x = self.RB + d * (self.RP @ T)[:, :, 0]
        resp = x @ (C[0] @ self.U) + D[0, 0]
        if not np.all(np.isfinite(resp)):
            return None
        return resp, (A, B, C, D)

    def margins(self, strategy):
        """The candidate's :class:`~throttlectl.evaluation.margins.LoopMargins` from the shared
        resolvent, or None (see :meth:`response`)."""
        from throttlectl.evaluation.margins import closed_loop_eigenvalues

        got = self.response(strategy)
        if got is None:
            return None
        resp, matrices = got
        eig = closed_loop_eigenvalues(self.G, strategy.linear_controller())
        try:
            return margins_from_response(resp, self.omega, self.dt, matrices, eig, self.rigid)
        except (ValueError, np.linalg.LinAlgError):
            return None      # a crossing the exact response does not bracket: the reference

    def decided_margins(self, strategy, targets):
        """The fast margins, or None when they lie within :data:`DECISION_BAND` of a target
        (or the loop is not affine): the reference evaluation decides then."""
        m = self.margins(strategy)
        if m is None or not m.closed_loop_stable:
            return m
        gm, pm, ms = targets
        if (abs(abs(m.gain_margin_db) - gm) < DECISION_BAND["gain_margin_db"]
                or abs(abs(m.phase_margin_deg) - pm) < DECISION_BAND["phase_margin_deg"]
                or abs(m.peak_sensitivity - ms) < DECISION_BAND["peak_sensitivity"] * ms):
            return None
        return m


def _triangular_resolvent(T: np.ndarray, rhs: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``(z I - T)^-1 rhs`` for every ``z`` of a grid, ``T`` upper triangular [n x n],
    ``rhs`` [n x c]: back substitution, row ``k`` from the rows below it,
    ``y_k = (rhs_k + sum_{j>k} T_kj y_j) / (z - T_kk)``. Returns [F x n x c]."""
    n, c = rhs.shape
    Y = np.empty((len(z), n, c), dtype=complex)
    for k in range(n - 1, -1, -1):
        acc = rhs[k][None, :] + np.matmul(T[k, k + 1:], Y[:, k + 1:, :])
        Y[:, k, :] = acc / (z - T[k, k])[:, None]
    return Y


def margins_from_response(resp, omega, dt, matrices, eigenvalues, rigid_body_modes):
    """:func:`throttlectl.evaluation.margins.margins` from a frequency response on ``omega``
    and the loop's matrices (module docstring: crossings refined on the exact response).

    Parameters
    ----------
    resp : ndarray
        ``L(e^{j w dt})`` on ``omega`` (complex).
    omega : ndarray
        [rad/s], increasing.
    dt : float
        Sample time [s].
    matrices : tuple
        ``(A, B, C, D)`` of ``L`` (SISO).
    eigenvalues : ndarray
        Closed-loop eigenvalues.
    rigid_body_modes : int
    """
    from scipy.optimize import brentq

    from throttlectl.evaluation.margins import LoopMargins, _stability

    A, B, C, D = matrices
    n = A.shape[0]
    eye = np.eye(n)

    def exact(w):
        zz = np.exp(1j * w * dt)
        return complex(C[0] @ np.linalg.solve(zz * eye - A, B[:, 0]) + D[0, 0])

    def arg(w):
        return float(np.angle(-exact(w)))

    def mod(w):
        return abs(exact(w)) - 1.0

    # Phase crossings as control.stability_margins finds them on an FRD.
    widx = np.where(np.diff(np.sign(np.angle(-resp))))[0]
    widx = widx[np.real(resp[widx]) <= 0]
    w180 = np.array([brentq(arg, omega[i], omega[i + 1]) for i in widx])
    gm = np.array([1.0 / abs(exact(w)) if exact(w) != 0 else math.inf for w in w180])
    widx = np.where(np.diff(np.sign(np.abs(resp) - 1.0)))[0]
    wc = np.array([brentq(mod, omega[i], omega[i + 1]) for i in widx])
    pm = np.array([np.remainder(np.angle(exact(w), deg=True), 360.0) - 180.0 for w in wc])
    gain_margin_db, phase_crossover = math.inf, math.nan
    if gm.size:
        with np.errstate(divide="ignore"):
            gm_db = 20 * np.log10(gm)
        i = int(np.argmin(np.abs(gm_db)))
        gain_margin_db, phase_crossover = float(gm_db[i]), float(w180[i]) / (2 * math.pi)
    phase_margin, gain_crossover, delay = math.inf, math.nan, math.inf
    if pm.size:
        i = int(np.argmin(np.abs(pm)))
        phase_margin, gain_crossover = float(pm[i]), float(wc[i]) / (2 * math.pi)
        delay = float(np.min(np.radians(np.mod(pm, 360.0)) / wc))
    S = 1.0 / (1.0 + resp)
    dm, dgm, dpm = _disk_margins(S)
    k = int(np.argmax(np.abs(S)))
    radius, stable = _stability(eigenvalues, rigid_body_modes)
    return LoopMargins(feedback=True, gain_margin_db=gain_margin_db,
                       phase_crossover_hz=phase_crossover, phase_margin_deg=phase_margin,
                       gain_crossover_hz=gain_crossover, delay_margin_s=delay,
                       disk_margin={"alpha": dm, "gain_margin_db": dgm,
                                    "phase_margin_deg": dpm},
                       peak_sensitivity=float(np.abs(S[k])),
                       peak_sensitivity_hz=float(omega[k]) / (2 * math.pi),
                       closed_loop_stable=stable, spectral_radius=radius,
                       note="" if stable else "closed loop unstable: the margins describe an "
                                              "unstable loop")


def _disk_margins(S: np.ndarray) -> tuple[float, float, float]:
    """``control.disk_margins(L, omega, skew=0)`` of a SISO loop from ``S = 1 / (1 + L)`` on
    the grid: ``alpha = min 1 / |S - 1/2|`` and the worst disk gain [dB] and phase [deg]
    margins, python-control's formulas element by element."""
    DM = 1.0 / np.abs(S - 0.5)
    with np.errstate(divide="ignore", invalid="ignore"):
        gmin = (1 - 0.5 * DM) / (1 + 0.5 * DM)
        gmax = (1 + 0.5 * DM) / (1 - 0.5 * DM)
        DGM = 20 * np.log10(np.minimum(1 / gmin, gmax))
        DGM[np.isnan(DGM)] = math.inf
        cos = (1 + gmin * gmax) / (gmin + gmax)
        DPM = np.where(np.abs(cos) >= 1.0, math.inf, np.degrees(np.arccos(np.clip(cos, -1, 1))))
    DPM[np.isinf(gmax)] = 90.0
    dgm = math.inf if not DGM.size or np.isinf(DGM).all() else float(np.min(DGM))
    return float(np.min(DM)), dgm, float(np.min(DPM))
