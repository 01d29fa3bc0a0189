"""A user's plant function as the kernels call it: a small C callback built once per process.

A scenario's ``drift(x, params)`` is the user's Numba dispatcher (a new one in every process,
and its source may change between runs). A kernel that called it directly would close over
it, so Numba's cache key of the kernel would differ in every process and each one would
compile the whole kernel again. Instead the kernels take the plant as a first-class
function argument of the fixed type :data:`PLANT_SIGNATURE`,
``plant(x, n, params, k, f) -> status``: x (n,) in, the parameters as a float vector (k,) in,
f(x) (n,) out, all through pointers. The kernels are then cached like any other
(``cache=True``); only :func:`plant_callback`, the adapter of the user's function to that
signature, is compiled in each process (a fraction of a second).

The adapter rebuilds ``params`` as the user's function receives it (the float vector itself,
a plain tuple, or the named tuple of its class, e.g. ``params.rho``) and calls the user's
function as the kernels did before, so f(x) is the same to the last bit. An exception the
user's function raises cannot cross the C boundary: the callback returns 1 for it (0 when
f is written) and the kernels raise a ``ValueError`` saying so, as they raised the
function's own exception before.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numba import types
from numba.np.unsafe.ndarray import to_fixed_tuple

from resnet_mc.kernels._jit import callback, jit_per_process

#: ``plant(x, n, params, k, f)``: f[:n] = drift(x[:n], params built from params[:k]); returns
#: 0, or 1 where ``drift`` raised (f is then not written).
PLANT_SIGNATURE = types.intc(types.CPointer(types.float64), types.intp,
                             types.CPointer(types.float64), types.intp,
                             types.CPointer(types.float64))

_CALLBACKS: dict[tuple, Any] = {}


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
        _CALLBACKS[key] = _make_callback(drift, *kind)
    return _CALLBACKS[key]


def _make_callback(drift: Any, params_class: type, length: int) -> Any:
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

    @callback(PLANT_SIGNATURE)
    def plant(x, n, params, k, f):
        try:
            fx = drift(numba.carray(x, n), rebuild(numba.carray(params, k)))
        except Exception:  # noqa: BLE001 - whatever the user's function raises
            return 1
        for j in range(n):
            f[j] = fx[j]
        return 0

    return plant
