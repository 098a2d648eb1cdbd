"""A general linear MPC on a discrete ``control.StateSpace`` with named signals.

:class:`LinearMPC` states the problem: the system (python-control's ``input_labels`` and
``output_labels`` name the signals), the planned inputs (the system's other inputs ``w`` are
measured disturbances, held over the horizon), cost terms and constraints
(:mod:`.terms`), the horizon ``N`` and the terminal cost. Over the planned inputs
``u_0..u_{N-1}`` it minimises::

    J = sum_{k=1}^{N'} l(xi_k) + sum_{k=0}^{N-1} v_k' R v_k + [xi_N - xi_T]' P [xi_N - xi_T]
        + sum_soft (w2 eps^2 + w1 eps)

with ``xi_k = (x_k, u_{k-1})``, the moves ``v_k = u_k - u_{k-1}``, ``l`` the output and input
terms (outputs at sample ``k`` with the input held from ``k - 1``, :mod:`.terms`) and
``x+ = A x + B u + B_w w``. ``terminal = "none"``: ``N' = N``, no terminal term.
``terminal = "riccati"``: ``N' = N - 1`` and ``P`` solves the discrete algebraic Riccati equation
of the same stage cost on ``xi`` (input the moves): the unconstrained MPC is then the
infinite-horizon LQR around the target ``xi_T = (x_T, u_T)``, the steady state of a target input
``u_T`` (``x_T = (I - A)^-1 (B u_T + B_w w)``), when the references are the target's outputs.

The parameter, of which the QP's vectors are affine functions (:meth:`LinearMPC.parameter`)::

    p = (x_0, u_{-1}, w, r_1, ..., r_T, u_T)

``x_0`` the state, ``u_{-1}`` the input applied last, ``w`` the held inputs, one reference
block per :class:`~.terms.TrackOutput` (1 value, or ``N`` with ``preview``), and ``u_T`` with the
Riccati terminal cost only. :meth:`LinearMPC.qp` compiles it once (:mod:`.linear_qp`) into the
:class:`~.qp.ParametricQP` every backend solves; a backend's ``Solution.moves`` are then the
planned inputs ``u_0..u_{N-1}`` (sample-major).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import control
import numpy as np
import scipy.linalg

from throttlectl.errors import design_error
from throttlectl.strategies.mpc.qp import ParametricQP, RawQP
from throttlectl.strategies.mpc.terms import (COST_TERMS, CONSTRAINTS, InputLimit,
                                              InputMoveLimit, PenaliseInput, PenaliseMove,
                                              PenaliseOutput, TrackOutput)
from throttlectl.strategies.ranges import in_range, range_reason

TERMINAL_COSTS = ("riccati", "none")
FORMULATIONS = ("condensed", "sparse")

__all__ = ["FORMULATIONS", "LinearMPC", "ParameterLayout", "TERMINAL_COSTS"]


@dataclass(frozen=True)
class ParameterLayout:
    """Where each block of the parameter ``p`` lies (module docstring)."""

    state: slice
    previous_input: slice
    held: slice
    references: tuple[slice, ...]
    target: slice | None
    size: int


@dataclass(frozen=True, eq=False)
class LinearMPC:
    """A linear MPC problem (module docstring).

    Parameters
    ----------
    system : control.StateSpace
        Discrete (``dt > 0``), named signals.
    inputs : sequence of str
        The planned inputs (names among ``system.input_labels``); the others are held.
    terms : sequence
        Cost terms (:data:`~.terms.COST_TERMS`); each planned input needs a
        :class:`~.terms.PenaliseMove`.
    constraints : sequence
        :data:`~.terms.CONSTRAINTS`, hard or soft; at most one :class:`~.terms.InputLimit` per
        input.
    horizon : int
        ``N`` [samples], 1 to 100.
    terminal : {"none", "riccati"}

    Raises
    ------
    ControllerFileError
        (from :func:`~throttlectl.errors.design_error`) an unknown signal name, a missing move
        penalty, a continuous system, a bad horizon, a Riccati equation without a stabilising
        solution, or a Riccati terminal cost on a system with a pole at 1 (no steady target).
    """

    system: control.StateSpace
    inputs: tuple[str, ...]
    terms: tuple = ()
    constraints: tuple = ()
    horizon: int = 30
    terminal: str = "none"

    def __post_init__(self):
        for name in ("inputs", "terms", "constraints"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        dt = self.system.dt
        if dt is None or dt is True or not (isinstance(dt, (int, float)) and dt > 0):
            raise design_error("system", f"needs a discrete system with a sample time, got "
                                         f"dt = {dt!r}")
        h = self.horizon
        if isinstance(h, bool) or not isinstance(h, int) or h < 1:
            raise design_error("horizon", f"must be an integer >= 1, got {h!r}")
        if not in_range(h, "horizon"):
            raise design_error("horizon", range_reason(h, "horizon"))
        if self.terminal not in TERMINAL_COSTS:
            raise design_error("terminal", f"expected one of {', '.join(TERMINAL_COSTS)}, got "
                                           f"{self.terminal!r}")
        labels = list(self.system.input_labels)
        for u in self.inputs:
            if u not in labels:
                raise design_error("inputs", f"no input {u!r} (inputs: {', '.join(labels)})")
        if not self.inputs or len(set(self.inputs)) != len(self.inputs):
            raise design_error("inputs", f"expected distinct planned inputs, got {self.inputs}")
        for t in self.terms:
            if not isinstance(t, COST_TERMS):
                raise design_error("terms", f"not a cost term: {t!r}")
            self._signal(t)
        for c in self.constraints:
            if not isinstance(c, CONSTRAINTS):
                raise design_error("constraints", f"not a constraint: {c!r}")
            self._signal(c)
        moved = [t.input for t in self.terms if isinstance(t, PenaliseMove)]
        for u in self.inputs:
            if moved.count(u) != 1:
                raise design_error("terms", f"input {u!r} needs exactly one PenaliseMove "
                                            f"(it has {moved.count(u)})")
        limited = [c.input for c in self.constraints if isinstance(c, InputLimit)]
        if len(set(limited)) != len(limited):
            raise design_error("constraints", "at most one InputLimit per input")
        if self.terminal == "riccati":
            gap = np.abs(np.linalg.eigvals(self.matrices["A"]) - 1.0).min()
            if gap < 1e-9:
                raise design_error("terminal", "\"riccati\" needs a steady target state, and "
                                               "the system has a pole at 1 (an integrator): "
                                               "use terminal = \"none\"")
            self.riccati  # noqa: B018 - raise a design error now, not at the first solve

    # ---- signals --------------------------------------------------------------------------
    @property
    def sample_time_s(self) -> float:
        return float(self.system.dt)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(self.system.output_labels)

    @property
    def held_inputs(self) -> tuple[str, ...]:
        return tuple(u for u in self.system.input_labels if u not in self.inputs)

    @property
    def n_states(self) -> int:
        return self.system.nstates

    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    def input_index(self, name: str) -> int:
        return self.inputs.index(name)

    def output_row(self, name: str) -> int:
        return self.output_names.index(name)

    def _signal(self, item) -> None:
        """Check the signal an item names; a ControllerFileError naming the item otherwise."""
        if hasattr(item, "output"):
            if item.output not in self.output_names:
                raise design_error(type(item).__name__, f"no output {item.output!r} (outputs: "
                                                        f"{', '.join(self.output_names)})")
        elif item.input not in self.inputs:
            raise design_error(type(item).__name__, f"{item.input!r} is not a planned input "
                                                    f"(planned: {', '.join(self.inputs)})")

    @cached_property
    def matrices(self) -> dict[str, np.ndarray]:
        """``A, B, B_w, C, D_u, D_w`` (planned inputs ``B``/``D_u``, held ``B_w``/``D_w``)."""
        s = self.system
        labels = list(s.input_labels)
        iu = [labels.index(u) for u in self.inputs]
        iw = [labels.index(u) for u in self.held_inputs]
        A, B, C, D = (np.asarray(M, dtype=float) for M in (s.A, s.B, s.C, s.D))
        return {"A": A, "B": B[:, iu], "B_w": B[:, iw], "C": C, "D_u": D[:, iu],
                "D_w": D[:, iw]}

    # ---- parameter ------------------------------------------------------------------------
    @cached_property
    def layout(self) -> ParameterLayout:
        n, m, nw, N = self.n_states, self.n_inputs, len(self.held_inputs), self.horizon
        at = n + m + nw
        refs = []
        for t in self.terms:
            if isinstance(t, TrackOutput):
                size = N if t.preview else 1
                refs.append(slice(at, at + size))
                at += size
        target = None
        if self.terminal == "riccati":
            target = slice(at, at + m)
            at += m
        return ParameterLayout(slice(0, n), slice(n, n + m), slice(n + m, n + m + nw),
                               tuple(refs), target, at)

    @property
    def n_parameters(self) -> int:
        return self.layout.size

    def parameter(self, state, previous_input, held=(), references=(),
                  target=None) -> np.ndarray:
        """The parameter ``p`` (module docstring) from its blocks: ``references`` one value or
        array per :class:`~.terms.TrackOutput`, in the order of ``terms``; ``target`` the
        Riccati terminal cost's ``u_T`` (default: ``previous_input``)."""
        lay = self.layout
        blocks = [(state, lay.state, "state"), (previous_input, lay.previous_input,
                                                "previous_input"), (held, lay.held, "held")]
        if len(references) != len(lay.references):
            raise design_error("references", f"expected {len(lay.references)} reference "
                                             f"blocks, got {len(references)}")
        blocks += [(r, s, "references") for r, s in zip(references, lay.references)]
        if lay.target is not None:
            blocks.append((previous_input if target is None else target, lay.target, "target"))
        p = np.zeros(lay.size)
        for value, where, field in blocks:
            size = where.stop - where.start
            v = np.asarray(value, dtype=float).ravel()
            if v.size == 1 and size > 1 and field == "references":
                v = np.full(size, v[0])
            if v.size != size:
                raise design_error(field, f"expected {size} values, got {v.size}")
            p[where] = v
        return p

    def steady_state(self, u, w=()) -> np.ndarray:
        """``x = (I - A)^-1 (B u + B_w w)``: the steady state of constant inputs."""
        M = self.matrices
        rhs = M["B"] @ np.atleast_1d(np.asarray(u, dtype=float))
        if M["B_w"].shape[1]:
            rhs = rhs + M["B_w"] @ np.atleast_1d(np.asarray(w, dtype=float))
        return np.linalg.solve(np.eye(self.n_states) - M["A"], rhs)

    # ---- LQ data --------------------------------------------------------------------------
    def stage_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows on ``xi = (x, u_prev)`` of the stage cost's outputs and inputs, and their
        weights: ``l(xi) = sum_i w_i (row_i xi - ref_i)^2`` (refs 0 but for tracking)."""
        M, n, m = self.matrices, self.n_states, self.n_inputs
        rows, weights = [], []
        for t in self.terms:
            if isinstance(t, (TrackOutput, PenaliseOutput)):
                i = self.output_row(t.output)
                rows.append(np.concatenate([M["C"][i], M["D_u"][i]]))
            elif isinstance(t, PenaliseInput):
                rows.append(np.eye(n + m)[n + self.input_index(t.input)])
            else:
                continue
            weights.append(float(t.weight))
        if not rows:
            return np.zeros((0, n + m)), np.zeros(0)
        return np.array(rows), np.array(weights)

    @property
    def stage_weight(self) -> np.ndarray:
        """``Q = G' W G`` on ``xi`` (:meth:`stage_rows`)."""
        G, w = self.stage_rows()
        return G.T @ (w[:, None] * G)

    @property
    def move_weight(self) -> np.ndarray:
        """``(m,)``: ``R = diag`` of the move penalties, in the order of ``inputs``."""
        r = np.zeros(self.n_inputs)
        for t in self.terms:
            if isinstance(t, PenaliseMove):
                r[self.input_index(t.input)] = t.weight
        return r

    def augmented_dynamics(self) -> tuple[np.ndarray, np.ndarray]:
        """``xi+ = Phi xi + Gamma v`` (input the moves ``v = u_k - u_{k-1}``)."""
        M, n, m = self.matrices, self.n_states, self.n_inputs
        Phi = np.zeros((n + m, n + m))
        Phi[:n, :n], Phi[:n, n:], Phi[n:, n:] = M["A"], M["B"], np.eye(m)
        return Phi, np.vstack([M["B"], np.eye(m)])

    @cached_property
    def riccati(self) -> tuple[np.ndarray, np.ndarray]:
        """``(P, K)``: the Riccati solution on ``xi`` and the LQR gain ``v = -K (xi - xi_T)``."""
        Q, R = self.stage_weight, np.diag(self.move_weight)
        Phi, Gamma = self.augmented_dynamics()
        # A tiny regularisation makes (Phi, Q^1/2) detectable when a direction of a stable
        # model is unweighted; 1e-9 of the weight scale does not change the gain visibly.
        Qreg = Q + 1e-9 * max(np.abs(Q).max(initial=0.0), 1e-12) * np.eye(Q.shape[0])
        try:
            P = scipy.linalg.solve_discrete_are(Phi, Gamma, Qreg, R)
            K = np.linalg.solve(R + Gamma.T @ P @ Gamma, Gamma.T @ P @ Phi)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise design_error("move_weight", f"the weights give an LQ problem without a finite "
                                              f"stabilising solution ({exc}); bring the move and "
                                              "tracking weights closer together") from None
        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(K))):
            raise design_error("move_weight", "the weights give a non-finite LQ gain; bring the "
                                              "move and tracking weights closer together")
        return P, K

    def target_map(self) -> np.ndarray:
        """``(n + m, n_parameters)``: ``xi_T`` of the parameter (Riccati terminal cost)."""
        lay, M, n, m = self.layout, self.matrices, self.n_states, self.n_inputs
        T = np.zeros((n + m, lay.size))
        inv = np.linalg.inv(np.eye(n) - M["A"])
        T[:n, lay.target] = inv @ M["B"]
        T[:n, lay.held] = inv @ M["B_w"]
        T[n:, lay.target] = np.eye(m)
        return T

    def lqr_inputs(self, p: np.ndarray) -> np.ndarray:
        """First inputs ``u_0`` [their units] of the unconstrained infinite-horizon LQR at
        ``p`` (Riccati terminal cost): ``u_0 = u_{-1} - K (xi_0 - xi_T)``."""
        lay = self.layout
        xi0 = np.concatenate([p[lay.state], p[lay.previous_input]])
        return p[lay.previous_input] - self.riccati[1] @ (xi0 - self.target_map() @ p)

    # ---- QP -------------------------------------------------------------------------------
    def raw_qp(self, formulation: str = "condensed") -> RawQP:
        """The QP in physical units (:mod:`.linear_qp`), for instances that re-parametrise it."""
        if formulation not in FORMULATIONS:
            raise design_error("formulation", f"expected one of {', '.join(FORMULATIONS)}, got "
                                              f"{formulation!r}")
        from throttlectl.strategies.mpc.linear_qp import build_raw

        return build_raw(self, formulation)

    def qp(self, formulation: str = "condensed") -> ParametricQP:
        """The solvers' QP in the ``"condensed"`` or ``"sparse"`` formulation, compiled once.

        Sparse: the state variables are the forced response, centred and scaled
        (:func:`~.linear_qp.sparse_conditioning`); the planned inputs are the physical ones in
        both formulations."""
        cache = self.__dict__.setdefault("_qps", {})
        if formulation not in cache:
            raw = self.raw_qp(formulation)
            if formulation == "sparse":
                from throttlectl.strategies.mpc.linear_qp import sparse_conditioning

                S, d = sparse_conditioning(self)
                cache[formulation] = raw.substituted(np.eye(self.n_parameters), S).scaled(d)
            else:
                cache[formulation] = raw.scaled()
        return cache[formulation]

    def plan(self, moves: np.ndarray) -> np.ndarray:
        """``(N, m)`` planned inputs from a backend's ``Solution.moves``."""
        return np.asarray(moves, dtype=float).reshape(self.horizon, self.n_inputs)

    @property
    def soft_constraints(self) -> tuple:
        """The soft constraints, in the order of their slacks (after the ``n_dec`` variables)."""
        return tuple(c for c in self.constraints if c.soft is not None)

    def hard_bounds(self) -> np.ndarray:
        """``(m, 2)`` hard range of each planned input (``+-inf``: none)."""
        b = np.tile([-math.inf, math.inf], (self.n_inputs, 1))
        for c in self.constraints:
            if isinstance(c, InputLimit) and c.soft is None:
                b[self.input_index(c.input)] = (c.lower, c.upper)
        return b

    def hard_rates(self) -> np.ndarray:
        """``(m,)`` hard move limit of each planned input [unit/s] (``inf``: none)."""
        r = np.full(self.n_inputs, math.inf)
        for c in self.constraints:
            if isinstance(c, InputMoveLimit) and c.soft is None:
                r[self.input_index(c.input)] = min(r[self.input_index(c.input)], c.max_rate)
        return r
