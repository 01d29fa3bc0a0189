"""A user's plant function as the kernels call it: a small C callback built once per process.

A scenario's ``drift(x, params)`` — or ``drift(x, t, params)`` for a time-varying plant,
told apart by its number of parameters (:func:`takes_time`) — is the user's Numba dispatcher
(a new one in every process, and its source may change between runs). A kernel that called
it directly would close over it, so Numba's cache key of the kernel would differ in every
process and each one would compile the whole kernel again. Instead the kernels take the
plant as a first-class function argument of the fixed type :data:`PLANT_SIGNATURE`,
``plant(x, n, t, params, k, f) -> status``: x (n,) and the step's time t = t_i = i·dt in,
the parameters as a float vector (k,) in, f(x, t) (n,) out, through pointers. The kernels
are then cached like any other (``cache=True``); only :func:`plant_callback`, the adapter of
the user's function to that signature, is compiled in each process (a fraction of a second).

The adapter rebuilds ``params`` as the user's function receives it (the float vector itself,
a plain tuple, or the named tuple of its class, e.g. ``params.rho``) and calls the user's
function as the kernels did before, so f(x) is the same to the last bit. An exception the
user's function raises cannot cross the C boundary (a ``cfunc`` cannot raise into its
caller): the callback returns 1 for it (0 when f is written), the kernels stop that run and
keep the x it was called with, and :func:`raised_at` calls the same compiled function
again at that x, from Python, where Numba raises the exception itself: its type and
message go into the :class:`PlantRaised` that ``simulate`` raises. Only a failing run pays
for it.
"""

from __future__ import annotations

import functools
from typing import Any

import numba
import numpy as np
from numba import types
from numba.np.unsafe.ndarray import to_fixed_tuple

from resnet_mc.kernels._jit import JIT_OPTIONS, callback, jit_per_process

#: ``plant(x, n, t, params, k, f)``: f[:n] = drift(x[:n], t, params built from params[:k])
#: (``drift(x, params)`` for a plant without t); returns 0, or 1 where ``drift`` raised (f
#: is then not written).
PLANT_SIGNATURE = types.intc(types.CPointer(types.float64), types.intp, types.float64,
                             types.CPointer(types.float64), types.intp,
                             types.CPointer(types.float64))

_CALLBACKS: dict[tuple, Any] = {}


@functools.cache
def no_function() -> Any:
    """The C callback of :data:`PLANT_SIGNATURE` that stands where a scenario has no plant
    (or no input gain) of the user's: the kernels take one argument type for every scenario
    (:func:`~resnet_mc.kernels.simulate.kernel_scenario`) and never call it. It returns 1
    (raised), so a call that should not happen stops its run. Cached by Numba like a kernel."""

    @numba.cfunc(PLANT_SIGNATURE, **JIT_OPTIONS)
    def none(x, n, t, params, k, f):
        return 1

    return none


class PlantRaised(ValueError):
    """A user's ``drift`` raised in run ``row`` of a batch, at time ``t`` and state ``x``.

    ``error`` is the exception it raises there (None where calling it again did not raise);
    ``str()`` is one line saying so.
    """

    def __init__(self, row: int, t: float, x: np.ndarray, error: BaseException | None) -> None:
        self.row, self.t, self.x, self.error = row, t, np.asarray(x, dtype=np.float64), error
        super().__init__(f"the plant's drift(x, params) raised {self.what} at "
                         f"t = {t:.6g} s, x = {format_state(self.x)} (row {row})")

    @property
    def what(self) -> str:
        """``ValueError('x1 must stay positive')``: the exception as Python writes it."""
        if self.error is None:
            return "an exception (calling it again at this x did not raise)"
        return repr(self.error)

    def __reduce__(self) -> tuple:
        return (type(self), (self.row, self.t, self.x, self.error))


def format_state(x: np.ndarray) -> str:
    """``[0.19986, -0.0123]``: a state for a message (6 significant digits)."""
    return "[" + ", ".join(f"{float(v):.6g}" for v in x) + "]"


def takes_time(function: Any) -> bool:
    """Whether a user's plant function takes ``(x, t, params)`` (three parameters), not
    ``(x, params)``: a time-varying plant, called with t = t_i = i·dt."""
    import inspect

    py_func = getattr(function, "py_func", function)
    return len(inspect.signature(py_func).parameters) == 3


def raised_at(drift: Any, params: np.ndarray | tuple | None, x: np.ndarray,
              t: float = 0.0) -> BaseException | None:
    """What ``drift(x, params)`` (``drift(x, t, params)``) raises, called from Python (the
    kernels' compiled function, Numba raising its exception here); None if it returns."""
    params = np.zeros(0) if params is None else params
    x = np.array(x, dtype=np.float64)
    try:
        if takes_time(drift):
            drift(x, float(t), params)
        else:
            drift(x, params)
    except Exception as exc:  # noqa: BLE001 - whatever the user's function raises
        return exc
    return None


def gain_callback(gain: Any, params: np.ndarray | tuple | None) -> Any:
    """The C callback of :data:`PLANT_SIGNATURE` that calls an input gain ``gain(x, params)``
    (or ``gain(x, t, params)``) and writes its n × n array row by row into f[:n·n] (NaN
    where it is not n × n, which the kernels then refuse as they refuse a non-finite g).
    Built once per (gain, kind of params) and process, as :func:`plant_callback`."""
    kind = (type(params), len(params)) if isinstance(params, tuple) else (np.ndarray, 0)
    key = (gain, *kind, "gain")
    if key not in _CALLBACKS:
        _CALLBACKS[key] = _make_callback(gain, *kind, takes_time(gain), matrix=True)
    return _CALLBACKS[key]


def plant_callback(drift: Any, params: np.ndarray | tuple | None) -> Any:
    """The C callback of :data:`PLANT_SIGNATURE` that calls ``drift(x, params)``.

    Parameters
    ----------
    drift : Numba dispatcher
        The user's ``drift(x, params) -> (n,)``.
    params : ndarray, tuple of floats or None
        An example of its parameters: their kind (a vector, or a tuple of this class and
        length) is compiled in, their values arrive per call as a float64 vector
        (:func:`~resnet_mc.kernels.scenario.scenario_arrays`).

    Returns
    -------
    numba.core.ccallback.CFunc
        Built once per (drift, kind of params) and process: a changed function is a new
        dispatcher, and gets a new callback.
    """
    kind = (type(params), len(params)) if isinstance(params, tuple) else (np.ndarray, 0)
    key = (drift, *kind)
    if key not in _CALLBACKS:
        _CALLBACKS[key] = _make_callback(drift, *kind, takes_time(drift))
    return _CALLBACKS[key]


def _make_callback(drift: Any, params_class: type, length: int, timed: bool,
                   matrix: bool = False) -> Any:
    if params_class is np.ndarray:
        def rebuild(p):
            return p
    elif params_class is tuple:
        def rebuild(p):
            return to_fixed_tuple(p, length)
    else:  # a named tuple class: params.rho as the user's function reads it
        def rebuild(p):
            return params_class(*to_fixed_tuple(p, length))
    rebuild = jit_per_process(rebuild)

    if timed:
        def call(x, t, p):
            return drift(x, t, p)
    else:
        def call(x, t, p):
            return drift(x, p)
    call = jit_per_process(call)

    if matrix:
        @callback(PLANT_SIGNATURE)
        def gain(x, n, t, params, k, g):
            try:
                gx = call(numba.carray(x, n), t, rebuild(numba.carray(params, k)))
            except Exception:  # noqa: BLE001 - whatever the user's function raises
                return 1
            square = gx.shape[0] == n and gx.shape[1] == n
            for i in range(n):
                for j in range(n):
                    g[i * n + j] = gx[i, j] if square else np.nan
            return 0

        return gain

    @callback(PLANT_SIGNATURE)
    def plant(x, n, t, params, k, f):
        try:
            fx = call(numba.carray(x, n), t, rebuild(numba.carray(params, k)))
        except Exception:  # noqa: BLE001 - whatever the user's function raises
            return 1
        for j in range(n):
            f[j] = fx[j]
        return 0

    return plant
