"""Classical RK4 over one ECU period of the nonlinear plant, and the calls that evaluate it.

One RK4 step of ``h = output_step / N``::

    k1 = f(x, u),  k2 = f(x + h/2 k1, u),  k3 = f(x + h/2 k2, u),  k4 = f(x + h k3, u),
    x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4),  then the friction states projected onto [-z_ss, z_ss]

is one SX function (:func:`rk4_step`); ``N`` of them make an output step, ``substeps`` output
steps an ECU period, the engine torque held over each output step. Two forms evaluate exactly the
same arithmetic (the same SX step, in the same order):

- :func:`interpreted_period`: the output step inlined into one SX graph, mapped over the period
  with ``mapaccum``, run in CasADi's virtual machine (no compiler needed);
- :func:`period_function`: the SX step kept as one function and looped (``fold`` inside
  ``mapaccum``), the form that is generated as C (:mod:`.compiled`): small code, quick to compile.

:class:`BufferedCall` evaluates either through a CasADi ``FunctionBuffer`` bound to preallocated
arrays: one call per ECU period costs ~1 us of Python instead of the ~60 us of converting
arguments and results to and from ``DM``.
"""

from __future__ import annotations

import threading

import casadi as ca
import numpy as np

from throttlectl.plant.nonlinear.compiled import Library, compile_functions

#: Names of the generated functions (the symbols of the compiled library).
PERIOD_NAME = "throttlectl_rk4_period"
OUTPUTS_NAME = "throttlectl_outputs"
#: Samples per call of the output map (the last chunk is padded).
OUTPUT_CHUNK = 500


def rk4_step(rhs: ca.Function, n: int, h: float, limits: ca.Function | None = None
             ) -> ca.Function:
    """One RK4 step ``(x, engine_torque, drag, p) -> x+`` of ``h`` [s] (SX, see the module
    docstring); ``limits(x)`` bounds the last states (the friction states) after the step
    (:func:`.elements.elastoplastic_rate`)."""
    n_lim = limits.size1_out(0) if limits is not None else 0
    x = ca.SX.sym("x", n)
    ue = ca.SX.sym("ue")
    ud = ca.SX.sym("ud")
    p = ca.SX.sym("p")
    u = ca.vertcat(ue, ud)
    k1 = rhs(x, u, p)
    k2 = rhs(x + 0.5 * h * k1, u, p)
    k3 = rhs(x + 0.5 * h * k2, u, p)
    k4 = rhs(x + h * k3, u, p)
    xk = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    if n_lim:
        b = limits(xk)
        xk = ca.vertcat(xk[:n - n_lim], ca.fmin(ca.fmax(xk[n - n_lim:], -b), b))
    return ca.Function("rk4_step", [x, ue, ud, p], [xk])


def _period(step_function: ca.Function, n: int, substeps: int) -> ca.Function:
    """``(x0[n], engine_torque[1 x substeps], drag, p) -> X[n x substeps]`` from the function of
    one output step; drag and ``p`` are held over the period."""
    per = step_function.mapaccum("block", substeps)
    x = ca.MX.sym("x", n)
    ue = ca.MX.sym("ue", 1, substeps)
    ud = ca.MX.sym("ud")
    p = ca.MX.sym("p")
    return ca.Function(PERIOD_NAME, [x, ue, ud, p],
                       [per(x, ue, ca.repmat(ud, 1, substeps), ca.repmat(p, 1, substeps))])


def _output_step(step: ca.Function, n: int, internal: int, sym) -> ca.Function:
    """One output step, ``internal`` RK4 steps folded, on symbols of type ``sym`` (SX or MX)."""
    x, ue, ud, p = sym.sym("x", n), sym.sym("ue"), sym.sym("ud"), sym.sym("p")
    fold = step.fold(internal)
    return ca.Function("output_step", [x, ue, ud, p],
                       [fold(x, ca.repmat(ue, 1, internal), ca.repmat(ud, 1, internal),
                             ca.repmat(p, 1, internal))])


def interpreted_period(step: ca.Function, n: int, internal: int, substeps: int) -> ca.Function:
    """The ECU period for CasADi's virtual machine: the ``internal`` steps of an output step
    inlined into one SX graph (measured 1.6x faster than a fold for 8 steps: the graph stays in
    cache), mapped over the period."""
    return _period(_output_step(step, n, internal, ca.SX), n, substeps)


def period_function(step: ca.Function, n: int, internal: int, substeps: int) -> ca.Function:
    """The ECU period for code generation: the SX step looped (MX ``fold``), so the C has one
    step function (~250 operations per right-hand side) instead of ``internal`` copies of it
    (1.2 s to compile instead of 0.25 s, no faster)."""
    return _period(_output_step(step, n, internal, ca.MX), n, substeps)


def outputs_chunk(outputs: ca.Function, chunk: int = OUTPUT_CHUNK) -> ca.Function:
    """The named outputs of ``chunk`` samples: ``(X[n x chunk], U[2 x chunk], p) -> Y``."""
    n = outputs.size1_in(0)
    X = ca.MX.sym("X", n, chunk)
    U = ca.MX.sym("U", 2, chunk)
    p = ca.MX.sym("p")
    return ca.Function(OUTPUTS_NAME, [X, U, p],
                       [outputs.map(chunk)(X, U, ca.repmat(p, 1, chunk))])


class BufferedCall:
    """A CasADi function evaluated into preallocated arrays (``Function.buffer``).

    ``args[i]`` / ``results[i]`` are C-contiguous float arrays laid out as CasADi's column-major
    matrices: an ``(columns, rows)`` array is a ``rows x columns`` matrix. Fill the arguments in
    place, call, read the results in place (they are overwritten by the next call).
    """

    def __init__(self, function: ca.Function, arg_shapes, result_shapes):
        self.function = function
        self.args = [np.zeros(s) for s in arg_shapes]
        self.results = [np.zeros(s) for s in result_shapes]
        self._buffer, self._eval = function.buffer()
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self.results):
            self._buffer.set_res(i, memoryview(r))

    def __call__(self) -> None:
        self._eval()

    def rebind_args(self, arrays) -> None:
        """Point the arguments at other C-contiguous arrays of the same sizes (no copy)."""
        for i, a in enumerate(arrays):
            self._buffer.set_arg(i, memoryview(a))

    def rebind_results(self, arrays) -> None:
        """Point the results at other C-contiguous arrays of the same sizes."""
        for i, r in enumerate(arrays):
            self._buffer.set_res(i, memoryview(r))


def evaluate_outputs(call: BufferedCall, states: np.ndarray, inputs: np.ndarray, p: float,
                     n_outputs: int) -> np.ndarray:
    """Outputs ``(n_outputs, samples)`` of ``states (samples, n)`` and ``inputs (samples, 2)``
    through the chunked output map ``call`` (:func:`outputs_chunk`)."""
    samples = len(states)
    chunk = call.args[0].shape[0]
    padded = -(-samples // chunk) * chunk
    X = np.empty((padded, states.shape[1]))
    U = np.empty((padded, 2))
    X[:samples] = states
    U[:samples] = inputs
    X[samples:] = states[-1]       # padding: evaluated, then dropped
    U[samples:] = inputs[-1]
    Y = np.empty((padded, n_outputs))
    call.args[2][0] = p
    try:
        for lo in range(0, padded, chunk):
            call.rebind_args([X[lo:lo + chunk], U[lo:lo + chunk], call.args[2]])
            call.rebind_results([Y[lo:lo + chunk]])
            call()
    finally:
        # Never leave the buffer pointing into these temporary arrays.
        call.rebind_args(call.args)
        call.rebind_results(call.results)
    return np.ascontiguousarray(Y[:samples].T)


def output_call(outputs: ca.Function, n: int, n_outputs: int) -> BufferedCall:
    """A buffered call of a chunked output map (:func:`outputs_chunk`)."""
    k = OUTPUT_CHUNK
    return BufferedCall(outputs, [(k, n), (k, 2), (1,)], [(k, n_outputs)])


class Stepping:
    """The prepared functions of one plant and (output step, substeps) setting, and their
    buffered calls; each thread gets its own buffers (a plant may be shared by the threads of a
    Dask worker).

    Attributes
    ----------
    period_function : casadi.Function
        ``(x0, engine torque per output step, drag, p) -> states after each output step``.
    outputs_function : casadi.Function
        The chunked output map (:func:`outputs_chunk`).
    backend : {"compiled", "interpreted"}
    library : Library or None
        The compiled library (None when interpreted).
    """

    def __init__(self, period_function: ca.Function, outputs_function: ca.Function, backend: str,
                 library: Library | None):
        self.period_function = period_function
        self.outputs_function = outputs_function
        self.backend = backend
        self.library = library
        self._local = threading.local()

    @property
    def period(self) -> BufferedCall:
        """This thread's buffered call of :attr:`period_function`."""
        call = getattr(self._local, "period", None)
        if call is None:
            f = self.period_function
            n, substeps = f.size1_in(0), f.size2_in(1)
            call = self._local.period = BufferedCall(f, [(n,), (substeps,), (1,), (1,)],
                                                     [(substeps, n)])
        return call

    @property
    def outputs(self) -> BufferedCall:
        """This thread's buffered call of :attr:`outputs_function`."""
        call = getattr(self._local, "outputs", None)
        if call is None:
            f = self.outputs_function
            call = self._local.outputs = output_call(f, f.size1_in(0), f.size1_out(0))
        return call


def build_stepping(model, output_step_s: float, internal: int, substeps: int, *,
                   compiled: bool = True, what: str = "the nonlinear plant") -> Stepping:
    """The ECU-period and output functions of ``model`` (:class:`.model.Model`): compiled C when
    ``compiled`` and a compiler works (:func:`.compiled.compile_functions`), else interpreted."""
    n = model.rhs.size1_in(0)
    step = rk4_step(model.rhs, n, output_step_s / internal, model.internal_limits)
    outputs = outputs_chunk(model.outputs)
    library = None
    if compiled:
        library = compile_functions([period_function(step, n, internal, substeps), outputs], what)
    if library is not None:
        return Stepping(library.functions[PERIOD_NAME], library.functions[OUTPUTS_NAME],
                        "compiled", library)
    return Stepping(interpreted_period(step, n, internal, substeps), outputs, "interpreted", None)
